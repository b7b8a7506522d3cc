# Ex. 3 (Table 4.3): 1 master + 4 NON-sleeping slaves (alpha = 1/I), Toda chain
# (a 1.20, 1.50, 1.25; b 0.11, 0.13, 0.105), c=1, k=2. All theta0 > 0 (theta = 0 is a barrier).
# Source: Mylapilli 2015, Table 4.3; spec lattice_and_gyros.md §3.6, §4 #15, #20.
name: gyro_ex3_toda_nonsleeping
description: 'Ex. 3: 1 master + 4 non-sleeping slaves in a Toda chain, synchronised'
plant: gyros
gyros:
  form: non_sleeping
  master:
    params: [2.5, 1.5, 0.45, 0.045, 35.0, 3.0, 1.5, 2.5]
    initial: [1.0, -0.5, 0.0]
  slaves:
    params:
      - [1.35, 1.1, 0.44, 0.044, 36.1, 3.0, 1.9, 2.1]
      - [1.0, 1.0, 0.44, 0.044, 35.0, 2.5, 2.0, 2.2]
      - [1.04, 1.0, 0.45, 0.045, 36.0, 2.06, 1.5, 1.8]
      - [1.0, 1.1, 0.45, 0.045, 36.0, 2.05, 2.05, 2.15]
    initial:
      - [0.5, 1.0, 0.0]
      - [1.0, -0.5, 0.0]
      - [1.0, -1.0, 0.0]
      - [0.5, 0.5, 0.0]
  coupling:
    kind: chain
    types: [toda]
    params: [[1.20, 0.11], [1.50, 0.13], [1.25, 0.105]]
control: {law: sync, c: 1.0, k: 2.0}
integrator: {method: DOP853, rtol: 1.0e-9, atol: 1.0e-12}
run: {duration: 100.0, record_period: 0.01}

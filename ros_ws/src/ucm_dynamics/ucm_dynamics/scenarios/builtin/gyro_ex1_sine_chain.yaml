# Ex. 1 (Table 4.1): 1 master + 4 sleeping slaves, sine chain (kappa 2, 1.5, 2.5), c=1, k=2.
# Source: Mylapilli 2015, Table 4.1; spec lattice_and_gyros.md §3.6 (master IC [-1, 0.5, 0]
# is the reconstruction of §4 #14; the mirror [1, -0.5, 0] gives the same master exponents).
name: gyro_ex1_sine_chain
description: 'Ex. 1: 1 master + 4 sleeping slaves in a sine chain, synchronised (c=1, k=2)'
plant: gyros
gyros:
  form: sleeping
  master:
    params: [10.5, 1.0, 0.5, 0.02, 38.7, 2.2, 1.0]
    initial: [-1.0, 0.5, 0.0]
  slaves:
    params:
      - [10.0, 1.0, 0.5, 0.05, 35.5, 2.0, 1.0]
      - [10.5, 1.0, 0.5, 0.04, 38.5, 2.1, 2.0]
      - [10.0, 1.0, 0.5, 0.03, 35.8, 2.05, 1.5]
      - [10.5, 1.0, 0.45, 0.045, 36.0, 2.05, 1.7]
    initial:
      - [0.5, 1.0, 0.0]
      - [1.0, -0.5, 0.0]
      - [0.5, 1.0, 0.0]
      - [0.5, 0.5, 0.0]
  coupling:
    kind: chain
    types: [sine]
    params: [[2.0], [1.5], [2.5]]
control: {law: sync, c: 1.0, k: 2.0}
integrator: {method: DOP853, rtol: 1.0e-9, atol: 1.0e-12}
run: {duration: 200.0, record_period: 0.01}

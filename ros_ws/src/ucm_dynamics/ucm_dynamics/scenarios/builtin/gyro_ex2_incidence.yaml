# Ex. 2 (Table 4.2): chaotic master + 5 sleeping slaves, incidence coupling mixing four laws:
# (1,2) Toda a=1.5 b=0.05, (1,4) linear 0.5, (1,5) sine 2, (2,3) sine 1.2, (2,5) linear 0.3,
# (3,4) linear+cubic f=0.8 g=0.04. Entry k of the matrix selects law k of types/params.
# Source: Mylapilli 2015, Table 4.2; spec lattice_and_gyros.md §3.6 (slave 3 IC [-1, 0.5, 0]
# is the reconstruction of §4 #14-15).
name: gyro_ex2_incidence
description: 'Ex. 2: chaotic master + 5 sleeping slaves, incidence coupling of four laws, synchronised'
plant: gyros
gyros:
  form: sleeping
  master:
    params: [10.0, 1.0, 0.5, 0.03, 35.8, 2.05, 1.0]
    initial: [0.5, 1.0, 0.0]
  slaves:
    params:
      - [10.0, 1.0, 0.5, 0.05, 35.5, 2.0, 2.0]
      - [10.5, 1.0, 0.5, 0.04, 38.5, 2.1, 1.3]
      - [10.5, 1.0, 0.5, 0.02, 38.7, 2.2, 0.9]
      - [10.5, 1.0, 0.45, 0.045, 36.0, 2.05, 1.5]
      - [10.5, 1.0, 0.5, 0.05, 38.5, 2.0, 1.7]
    initial:
      - [0.5, 1.0, 0.0]
      - [1.0, -0.5, 0.0]
      - [-1.0, 0.5, 0.0]
      - [0.5, 0.5, 0.0]
      - [0.5, -1.0, 0.0]
  coupling:
    kind: incidence
    incidence:
      - [0, 1, 0, 2, 3]
      - [1, 0, 4, 0, 5]
      - [0, 4, 0, 6, 0]
      - [2, 0, 6, 0, 0]
      - [3, 5, 0, 0, 0]
    types: [toda, linear, sine, sine, linear, linear_cubic]
    params: [[1.5, 0.05], [0.5], [2.0], [1.2], [0.3], [0.8, 0.04]]
control: {law: sync, c: 1.0, k: 2.0}
integrator: {method: DOP853, rtol: 1.0e-9, atol: 1.0e-12}
run: {duration: 200.0, record_period: 0.01}

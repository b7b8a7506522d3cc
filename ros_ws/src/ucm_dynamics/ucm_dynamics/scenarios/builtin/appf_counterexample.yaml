# App. F: 3-mass Toda lattice actuated at m2 only, antisymmetric start: H never moves (insist: true)
# Source: Mylapilli 2015, Table 3.1; lattice spec §2.8 and §5.
name: appf_counterexample
description: 'App. F: 3-mass Toda lattice actuated at m2 only, antisymmetric start:
  H never moves (insist: true)'
plant: lattice
lattice: {n: 3, boundary: fixed-fixed, masses: 1.0, kinds: 6, a: 2.0, b: 1.0}
initial:
  q: [0.5, 0.0, -0.5]
  v: [0.3, 0.0, -0.3]
control:
  law: energy
  h_star: 2.22202
  alpha0: 1.0
  actuators: [2]
  insist: true
run: {duration: 50.0, record_period: 0.01}

# App. F: the same 3-mass start actuated at m1: H reaches H*
# Source: Mylapilli 2015, Table 3.1; lattice spec §2.8 and §5.
name: appf_valid
description: 'App. F: the same 3-mass start actuated at m1: H reaches H*'
plant: lattice
lattice: {n: 3, boundary: fixed-fixed, masses: 1.0, kinds: 6, a: 2.0, b: 1.0}
initial:
  q: [0.5, 0.0, -0.5]
  v: [0.3, 0.0, -0.3]
control:
  law: energy
  h_star: 2.22202
  alpha0: 1.0
  actuators: [1]
run: {duration: 50.0, record_period: 0.01}

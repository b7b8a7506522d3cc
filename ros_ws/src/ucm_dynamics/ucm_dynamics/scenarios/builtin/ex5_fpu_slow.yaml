# Ex. 5: as ex5_fpu with alpha0 = 0.005
# Source: Mylapilli 2015, Table 3.1; lattice spec §2.8 and §5.
name: ex5_fpu_slow
description: 'Ex. 5: as ex5_fpu with alpha0 = 0.005'
plant: lattice
lattice: {n: 101, boundary: fixed-fixed, masses: 1.0, kinds: 1, a: 1.0, b: 1.0}
initial:
  q: {51: 2.0}
control:
  law: energy
  h_star: 150.0
  alpha0: 0.005
  actuators: [75, 76]
run: {duration: 150.0, record_period: 0.01}

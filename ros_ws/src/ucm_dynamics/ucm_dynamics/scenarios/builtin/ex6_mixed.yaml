# Ex. 6: random spring family per spring (seed 12345), q51(0)=2, raise H to 150, alpha0 = 0.1
# Source: Mylapilli 2015, Table 3.1; lattice spec §2.8 and §5.
name: ex6_mixed
description: 'Ex. 6: random spring family per spring (seed 12345), q51(0)=2, raise
  H to 150, alpha0 = 0.1'
plant: lattice
lattice:
  n: 101
  boundary: fixed-fixed
  random:
    family: mixed
    seed: 12345
    mass_range: [0.5, 1.5]
initial:
  q: {51: 2.0}
control:
  law: energy
  h_star: 150.0
  alpha0: 0.1
  actuators: [75, 76]
run: {duration: 150.0, record_period: 0.01}

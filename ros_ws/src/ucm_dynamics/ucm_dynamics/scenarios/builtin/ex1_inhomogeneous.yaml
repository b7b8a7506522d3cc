# Ex. 1: random Toda lattice (seed 17711, H0 = 83.58 as the thesis), raise H to 150 with m75, m76
# Source: Mylapilli 2015, Table 3.1; lattice spec §2.8 and §5.
name: ex1_inhomogeneous
description: 'Ex. 1: random Toda lattice (seed 17711, H0 = 83.58 as the thesis), raise
  H to 150 with m75, m76'
plant: lattice
lattice:
  n: 101
  boundary: fixed-fixed
  random: {family: toda, seed: 17711}
initial:
  q: {51: 3.0}
control:
  law: energy
  h_star: 150.0
  alpha0: 0.1
  actuators: [75, 76]
run: {duration: 500.0, record_period: 0.01}

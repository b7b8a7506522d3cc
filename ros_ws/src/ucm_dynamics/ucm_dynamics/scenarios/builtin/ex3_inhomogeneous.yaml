# Ex. 3: random fixed-free Toda lattice (seed 17711), q51(0)=3.41, lower H to 100 with m75, m76
# Source: Mylapilli 2015, Table 3.1; lattice spec §2.8 and §5.
name: ex3_inhomogeneous
description: 'Ex. 3: random fixed-free Toda lattice (seed 17711), q51(0)=3.41, lower
  H to 100 with m75, m76'
plant: lattice
lattice:
  n: 101
  boundary: fixed-free
  random: {family: toda, seed: 17711}
initial:
  q: {51: 3.41}
control:
  law: energy
  h_star: 100.0
  alpha0: 0.1
  actuators: [75, 76]
run: {duration: 1000.0, record_period: 0.01}

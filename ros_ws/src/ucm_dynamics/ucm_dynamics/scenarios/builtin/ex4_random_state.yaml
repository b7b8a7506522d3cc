# Ex. 4: random fixed-free Toda lattice, every q, v ~ U(-2, 2) (seed 12345), lower H to 250 with m101 alone
# Source: Mylapilli 2015, Table 3.1; lattice spec §2.8 and §5.
name: ex4_random_state
description: 'Ex. 4: random fixed-free Toda lattice, every q, v ~ U(-2, 2) (seed 12345),
  lower H to 250 with m101 alone'
plant: lattice
lattice:
  n: 101
  boundary: fixed-free
  random: {family: toda, seed: 12345}
initial: {random_range: 2.0}
control:
  law: energy
  h_star: 250.0
  alpha0: 0.1
  actuators: [101]
run: {duration: 750.0, record_period: 0.01}

# Ex. 2: Ex. 1 random Toda lattice, alpha0 = 0.01, raise H to 150 with {m50, m51}
# Source: Mylapilli 2015, Table 3.1; lattice spec §2.8 and §5.
name: ex2c_m50_m51
description: 'Ex. 2: Ex. 1 random Toda lattice, alpha0 = 0.01, raise H to 150 with
  {m50, m51}'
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
  alpha0: 0.01
  actuators: [50, 51]
run: {duration: 400.0, record_period: 0.01}

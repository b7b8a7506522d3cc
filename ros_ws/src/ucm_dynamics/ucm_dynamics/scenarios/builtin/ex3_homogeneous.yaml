# Ex. 3: homogeneous fixed-free Toda lattice, q51(0)=4.34 (H0 = 149.44), lower H to 100 with m75, m76
# Source: Mylapilli 2015, Table 3.1; lattice spec §2.8 and §5.
name: ex3_homogeneous
description: 'Ex. 3: homogeneous fixed-free Toda lattice, q51(0)=4.34 (H0 = 149.44),
  lower H to 100 with m75, m76'
plant: lattice
lattice: {n: 101, boundary: fixed-free, masses: 1.0, kinds: 6, a: 2.0, b: 1.0}
initial:
  q: {51: 4.34}
control:
  law: energy
  h_star: 100.0
  alpha0: 0.1
  actuators: [75, 76]
run: {duration: 1000.0, record_period: 0.01}

# Sec. 3.5.1: single Toda oscillator (a0=2, b0=1, alpha0=1), every orbit converges to H* = 8
# Source: Mylapilli 2015, Table 3.1; lattice spec §2.8 and §5.
name: sdof_toda
description: 'Sec. 3.5.1: single Toda oscillator (a0=2, b0=1, alpha0=1), every orbit
  converges to H* = 8'
plant: lattice
lattice: {n: 1, boundary: fixed-free, masses: 1.0, kinds: 6, a: 2.0, b: 1.0}
initial:
  q: [1.0]
control:
  law: energy
  h_star: 8.0
  alpha0: 1.0
  actuators: [1]
run: {duration: 40.0, record_period: 0.01}

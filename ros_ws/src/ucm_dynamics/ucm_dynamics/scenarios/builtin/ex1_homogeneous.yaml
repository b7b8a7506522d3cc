# Ex. 1: homogeneous Toda lattice (a=2, b=1, m=1), q51(0)=3, raise H 36.27 -> 150 with m75, m76
# Source: Mylapilli 2015, Table 3.1; lattice spec §2.8 and §5.
# Duration 25 s: the span of the thesis's energy figure (spec §2.8 table), where all of the
# dynamics is (control onset 8.56 s, H within 0.1 % of H* from 9.45 s); the README's first
# command runs it as a ROS graph in well under a minute. The thesis ran to 500 s for the
# late-error plot: `--duration 500` (docs/reproduction.md).
name: ex1_homogeneous
description: 'Ex. 1: homogeneous Toda lattice (a=2, b=1, m=1), q51(0)=3, raise H 36.27
  -> 150 with m75, m76'
plant: lattice
lattice: {n: 101, boundary: fixed-fixed, masses: 1.0, kinds: 6, a: 2.0, b: 1.0}
initial:
  q: {51: 3.0}
control:
  law: energy
  h_star: 150.0
  alpha0: 0.1
  actuators: [75, 76]
run: {duration: 25.0, record_period: 0.01}

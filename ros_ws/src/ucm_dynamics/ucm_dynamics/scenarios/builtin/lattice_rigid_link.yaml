# A written objective on the Ex. 1 Toda lattice (docs/objectives.md): masses 40 and 60 held
# at the distance D by a rigid link, pushed at both masses only. The link starts at length 0
# and reaches D by phi'' + 4 phi' + 4 phi = 0; the lattice energy changes only by the
# control's work (H(t) - H(0) = integral of v . F_C), zero once the link is held.
name: lattice_rigid_link
description: 'Written objective: Ex. 1 lattice, q60 - q40 held at D = 0.5 (actuated m40, m60)'
plant: lattice
lattice: {n: 101, boundary: fixed-fixed, masses: 1.0, kinds: 6, a: 2.0, b: 1.0}
initial:
  q: {51: 3.0}
control:
  law: constraints
  actuated: [m40, m60]
  params: {D: 0.5}
  constraints:
    - {holonomic: 'q[m60] - q[m40] - D', c: 4.0, k: 4.0, label: link}
run: {duration: 25.0, record_period: 0.01}

# Beam spec §12 Ex. 2 (eq. 6.18-6.19, [R-19]): Ex. 1 plus node 21 pinned at its start position
# (2L/3, 0, 0): 15 constraints, b_f = 0. Verlet 2.6e-6 s; errors ~1e-8, forces on nodes 21
# and 31 in x and z only.
name: beam_ctrl_ex2_pin_two_nodes
description: 'Ch. 6 Ex. 2: tip clamped and node 21 pinned (15 constraints), Verlet 2.6e-6 s'
plant: beam
beam: {element: classical, n_elements: 30, clamp: full, integration: sri, material: neo_hookean}
integrator: {method: verlet, dt: 2.6e-6}
run: {duration: 0.5, record_period: 0.001}
control:
  law: tracking
  fix_nodes: [31]
  track: {nodes: [21]}

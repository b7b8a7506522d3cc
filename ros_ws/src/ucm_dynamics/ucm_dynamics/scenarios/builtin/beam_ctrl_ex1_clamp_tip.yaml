# Beam spec §12 Ex. 1 (thesis eq. 6.14-6.16): the 30-element SRI cantilever of ch. 6 with its
# tip (node 31) clamped as well: all 12 coordinates held at their start values, b_f = 0.
# Verlet at the thesis's 2.6e-6 s; constraint errors ~1e-10, control force in x and z only.
name: beam_ctrl_ex1_clamp_tip
description: 'Ch. 6 Ex. 1: tip node 31 clamped too (12 constraints), Verlet 2.6e-6 s'
plant: beam
beam: {element: classical, n_elements: 30, clamp: full, integration: sri, material: neo_hookean}
integrator: {method: verlet, dt: 2.6e-6}
run: {duration: 0.5, record_period: 0.001}
control:
  law: tracking
  fix_nodes: [31]

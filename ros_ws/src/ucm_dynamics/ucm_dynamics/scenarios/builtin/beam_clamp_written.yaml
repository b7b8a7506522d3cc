# The beam's Ex. 1 (beam_ctrl_ex1_clamp_tip) written as constraints (docs/objectives.md):
# each of the tip node's 12 coordinates held at its start value, phi'' = 0 (c = k = 0, as
# the thesis). The force equals the built-in `tracking` law of Ex. 1.
name: beam_clamp_written
description: 'Written objective: beam Ex. 1, the tip node 31 clamped by 12 rows'
plant: beam
beam: {element: classical, n_elements: 30, clamp: full, integration: sri, material: neo_hookean}
integrator: {method: verlet, dt: 2.6e-6}
run: {duration: 0.5, record_period: 0.001}
control:
  law: constraints
  params: {L: 0.35}
  constraints:
    - {holonomic: 'q[node31.r.x] - L', label: node31.r.x}
    - {holonomic: 'q[node31.r.y]', label: node31.r.y}
    - {holonomic: 'q[node31.r.z]', label: node31.r.z}
    - {holonomic: 'q[node31.rx.x] - 1', label: node31.rx.x}
    - {holonomic: 'q[node31.rx.y]', label: node31.rx.y}
    - {holonomic: 'q[node31.rx.z]', label: node31.rx.z}
    - {holonomic: 'q[node31.ry.x]', label: node31.ry.x}
    - {holonomic: 'q[node31.ry.y] - 1', label: node31.ry.y}
    - {holonomic: 'q[node31.ry.z]', label: node31.ry.z}
    - {holonomic: 'q[node31.rz.x]', label: node31.rz.x}
    - {holonomic: 'q[node31.rz.y]', label: node31.rz.y}
    - {holonomic: 'q[node31.rz.z] - 1', label: node31.rz.z}

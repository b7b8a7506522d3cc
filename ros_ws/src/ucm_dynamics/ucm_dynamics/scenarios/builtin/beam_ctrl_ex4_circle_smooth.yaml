# Beam spec §12 Ex. 4 (eq. 6.28-6.32): the tip spirals out onto the circle,
# y = R (1 - e^(-40 t)) sin(200 t), z = R (1 - e^(-40 t)) cos(200 t), x = L, no stabilisation.
# The start is on the manifold: tip velocity (0, 0, R alpha) = (0, 0, 2) m/s (eq. 6.31), all
# else at rest. RK4 2.5e-6 s; reaches the circle near 0.15 s, errors ~1e-14.
name: beam_ctrl_ex4_circle_smooth
description: 'Ch. 6 Ex. 4: tip spirals onto the circle (alpha = 40 1/s), no stabilisation, RK4 2.5e-6 s'
plant: beam
beam: {element: classical, n_elements: 30, clamp: full, integration: sri, material: neo_hookean}
integrator: {method: rk4, dt: 2.5e-6}
run: {duration: 0.5, record_period: 0.001}
control:
  law: tracking
  track:
    nodes: [31]
    center: [[0.35, 0.0, 0.0]]
    radius: 0.05
    omega: 200.0
    alpha: 40.0
    plane: [yz]
    match_velocity: true

# Beam spec §12 Ex. 3 (eq. 6.20-6.25, [R-10]-[R-12]): the tip (node 31) on the circle
# x = L, y = R sin(wt), z = R cos(wt), R = 0.05 m, w = 200 rad/s [R-11], from the rest start
# (off the circle) with phi'' + 160 phi' + 6400 phi = 0 (critically damped, (s + 80)^2).
# RK4 2.5e-6 s; the error follows (phi0 + (phi0' + 80 phi0) t) e^(-80 t) down to ~1e-14.
name: beam_ctrl_ex3_circle_stabilised
description: 'Ch. 6 Ex. 3: tip on a circle R = 0.05 m, w = 200 rad/s, c = 160, k = 6400, RK4 2.5e-6 s'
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
    plane: [yz]
    c: 160.0
    k: 6400.0

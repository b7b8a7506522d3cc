# Beam spec §13 "Solvers": 8 classical elements, SRI, fully clamped, Neo-Hookean, released
# from horizontal under gravity; Verlet at the thesis's step 3.3e-6 s for 0.5 s (MATLAB: 3 h 10 min).
name: beam_8_verlet
description: 'Ch. 5: 8-element Neo-Hookean ANCF cantilever falling under gravity, Verlet 3.3e-6 s, 0.5 s'
plant: beam
beam: {element: classical, n_elements: 8, clamp: full, integration: sri, material: neo_hookean}
integrator: {method: verlet, dt: 3.3e-6}
run: {duration: 0.5, record_period: 0.001}

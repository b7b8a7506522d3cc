# Beam spec §13: 30 classical elements, SRI, fully clamped (the plant of chapter 6), Verlet
# at the thesis's 2.6e-6 s; the beam falls and whips under the clamp.
name: beam_30_sri
description: 'Ch. 5/6: 30-element SRI cantilever (the plant of the control chapter), Verlet 2.6e-6 s'
plant: beam
beam: {element: classical, n_elements: 30, clamp: full, integration: sri, material: neo_hookean}
integrator: {method: verlet, dt: 2.6e-6}
run: {duration: 0.5, record_period: 0.001}

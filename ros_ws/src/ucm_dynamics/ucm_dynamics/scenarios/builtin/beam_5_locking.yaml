# Beam spec §13 locking study: 5 classical elements with full 5x3x3 integration lock
# (tip lowest about 0.04 m at 0.115 s); set beam.integration=sri to remove the locking.
name: beam_5_locking
description: 'Ch. 5: 5-element beam with full integration locks (tip about -0.04 m at 0.115 s)'
plant: beam
beam: {element: classical, n_elements: 5, clamp: full, integration: full, material: neo_hookean}
integrator: {method: verlet, dt: 3.0e-6}
run: {duration: 0.2, record_period: 0.001}

"""Hyperelastic ANCF cantilever beam (thesis ch. 5; spec/beam.md).

Modules: ``elements`` (shape functions), ``quadrature`` (Gauss rules, SRI), ``materials``
(Neo-Hookean, Mooney–Rivlin, Yeoh), ``elastic_compiled`` (the elastic kernels), ``mass`` (exact
mass and gravity), ``boundary`` (clamps, reduced coordinates), ``physics`` (`BeamPhysics`),
``model`` (`BeamModel`: the physics with its solver capabilities),
``diagnostics`` and ``stability`` (largest stable step). A beam runs as a scenario
(``ucm run beam_30_sri``).
"""

from ucm_dynamics.beam.materials import Material, mooney_rivlin, neo_hookean, yeoh
from ucm_dynamics.beam.model import BeamModel, BeamParams

__all__ = ['BeamModel', 'BeamParams', 'Material', 'mooney_rivlin', 'neo_hookean', 'yeoh']

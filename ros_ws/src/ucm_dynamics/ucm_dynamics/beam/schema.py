"""The beam's scenario fields (beam spec §1-§9); the common ones (``run.*``, ``integrator.*``)
come from `ucm_dynamics.scenarios.schema`, with the beam's own integrator fields
(`INTEGRATOR_FIELDS`): the implicit ``generalized_alpha`` and its parameters."""

from __future__ import annotations

from dataclasses import replace

from ucm_dynamics import generalized_alpha as galpha
from ucm_dynamics.scenarios.schema import COMMON_FIELDS, INF, Field

_METHOD = next(f for f in COMMON_FIELDS if f.name == 'integrator.method')

#: ``integrator.method`` with ``generalized_alpha`` (the beam is an implicit system,
#: `ucm_dynamics.beam.implicit`), and the parameters of that method
INTEGRATOR_FIELDS: tuple[Field, ...] = (
    replace(_METHOD, default='verlet', choices=(*_METHOD.choices, 'generalized_alpha')),
    Field(
        'integrator.rho_inf',
        'float',
        galpha.DEFAULT_RHO_INF,
        'generalized_alpha: spectral radius at infinite frequency (1 = trapezoidal rule)',
        '',
        0.0,
        1.0,
        strict=False,
    ),
    Field(
        'integrator.newton_tol',
        'float',
        galpha.DEFAULT_NEWTON_TOL,
        'generalized_alpha: a step is accepted when its last Newton correction is below this',
        'm, 1',
        0.0,
    ),
    Field(
        'integrator.max_iterations',
        'int',
        galpha.MAX_ITERATIONS,
        'generalized_alpha: Newton corrections per fresh Jacobian within a step',
        '',
        1,
        1000,
        strict=False,
    ),
)

FIELDS: tuple[Field, ...] = (
    Field(
        'beam.element',
        'str',
        'classical',
        'ANCF element (beam spec §2)',
        choices=('classical', 'lower', '3253'),
    ),
    Field('beam.n_elements', 'int', 8, 'number of equal elements', lo=1, hi=1000, strict=False),
    Field(
        'beam.clamp', 'str', 'full', 'clamp at the left end (spec §8)', choices=('full', 'partial')
    ),
    Field(
        'beam.integration',
        'str',
        'sri',
        'Gauss rule (spec §7): selective reduced, full, reduced',
        choices=('sri', 'full', 'reduced'),
    ),
    Field(
        'beam.material',
        'str',
        'neo_hookean',
        'hyperelastic law (spec §6)',
        choices=('neo_hookean', 'mooney_rivlin', 'yeoh'),
    ),
    Field('beam.mu', 'float', 1.906036e6, 'Neo-Hookean shear modulus', 'Pa', 0),
    Field('beam.mu10', 'float', 0.8e6, 'mu10 (Mooney-Rivlin, Yeoh)', 'Pa', 0),
    Field('beam.mu01', 'float', 0.2e6, 'mu01 (Mooney-Rivlin)', 'Pa', -INF),
    Field('beam.mu20', 'float', 0.0610498e6, 'mu20 (Yeoh)', 'Pa', -INF),
    Field('beam.mu30', 'float', -0.000802537e6, 'mu30 (Yeoh)', 'Pa', -INF),
    Field('beam.kappa', 'float', 1e9, 'volumetric penalty', 'Pa', 0),
    Field('beam.length', 'float', 0.35, 'length L', 'm', 0),
    Field('beam.width', 'float', 7e-3, 'width b (y)', 'm', 0),
    Field('beam.height', 'float', 5e-3, 'height h (z)', 'm', 0),
    Field('beam.density', 'float', 2150.0, 'density rho', 'kg/m^3', 0),
    Field('beam.gravity', 'float', 9.81, 'gravity along -z', 'm/s^2', 0, strict=False),
    Field('beam.backend', 'str', 'numba', 'elastic-force kernel', choices=('numba',)),
)

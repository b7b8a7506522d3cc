"""The lattice's scenario fields (lattice spec §2; thesis Table 3.1); the common ones
(``run.*``, ``integrator.*``) come from `ucm_dynamics.scenarios.schema`."""

from __future__ import annotations

from ucm_dynamics.scenarios.schema import INF, Field

FIELDS: tuple[Field, ...] = (
    Field('lattice.n', 'int', 101, 'number of moving masses', lo=1, hi=100000, strict=False),
    Field(
        'lattice.boundary',
        'str',
        'fixed-fixed',
        'fixed-fixed: walls at both ends (n+1 springs); fixed-free: last mass free (n springs)',
        choices=('fixed-fixed', 'fixed-free'),
    ),
    Field('lattice.masses', 'floats', 1.0, 'mass m_i, scalar or list of n', 'kg', 0, INF),
    Field(
        'lattice.kinds',
        'ints',
        6,
        'spring family per spring (0 x^4, 1 FPU-beta, 2 x^6, 3 x^4+x^6, 4 x^8, 5 x^6+x^8, '
        '6 Toda), scalar or list of springs',
        lo=0,
        hi=6,
        strict=False,
    ),
    Field('lattice.a', 'floats', 2.0, 'spring parameter a_i, scalar or list', 'N/m^k', 0, INF),
    Field('lattice.b', 'floats', 1.0, 'spring parameter b_i, scalar or list', '1/m or N/m^k', 0),
    Field(
        'lattice.random.family',
        'str',
        'none',
        'draw the lattice from a seed: toda (a~U(1.5,2.5), b~U(0.5,1.5), m~U(0.5,1.5)) or '
        'mixed (kind~U{0..6}, a,b~U(0.5,1.5), m~U(mass_range)); replaces masses/kinds/a/b',
        choices=('none', 'toda', 'mixed'),
    ),
    Field(
        'lattice.random.seed',
        'int',
        12345,
        'seed of numpy default_rng for the draws',
        lo=0,
        strict=False,
    ),
    Field(
        'lattice.random.mass_range',
        'floats',
        [0.5, 1.5],
        'mass interval of the mixed draw (thesis text: 0.5..1.0, caption: 0.5..1.5)',
        'kg',
        0,
    ),
    Field(
        'initial.q',
        'floats',
        {},
        'initial displacements: list of n, or a map {mass (1-based): value}',
        'm',
        sparse=True,
    ),
    Field(
        'initial.v', 'floats', {}, 'initial velocities: list of n, or a map', 'm/s', sparse=True
    ),
    Field(
        'initial.random_range',
        'float',
        0.0,
        "if > 0: every q_i(0), q_i'(0) ~ U(-r, r), drawn after the lattice (Example 4)",
        'm, m/s',
        0,
        strict=False,
    ),
    Field('control.law', 'str', 'energy', 'control law', choices=('energy', 'none')),
    Field('control.h_star', 'float', 150.0, 'target energy H*', 'J', 0, INF, read_only=False),
    Field(
        'control.alpha0',
        'float',
        0.1,
        'gain alpha0 of eq. 3.17',
        '1/(J s)',
        0,
        INF,
        read_only=False,
    ),
    Field('control.actuators', 'ints', [75, 76], 'actuated masses (1-based)', lo=1, strict=False),
    Field(
        'control.solver',
        'str',
        'closed_form',
        'closed_form (eq. 3.18) or uk (general fundamental equation with A, b of eq. 3.15)',
        choices=('closed_form', 'uk'),
    ),
    Field(
        'control.insist',
        'bool',
        False,
        'run an actuator set that fails the sufficient condition for convergence',
    ),
)

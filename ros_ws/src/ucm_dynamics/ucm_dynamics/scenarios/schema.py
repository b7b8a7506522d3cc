"""The scenario schema: every field, its type, default, unit, allowed range, meaning.

One table serves the YAML loader (validation, ``--set`` coercion), the ROS parameter
declarations of the nodes (descriptions and ranges) and ``docs/scenarios.md``.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any

INF = math.inf


@dataclass(frozen=True)
class Field:
    """One scenario field.

    ``kind`` is 'int', 'float', 'str', 'bool', 'floats' (scalar or list, or a
    ``{mass: value}`` map for initial states), 'ints' or 'optional_float'.
    """

    name: str
    kind: str
    default: Any
    description: str
    unit: str = ''
    lo: float = -INF
    hi: float = INF
    choices: tuple = ()
    read_only: bool = True
    #: the lower bound is exclusive (``value > lo``); False makes it inclusive
    strict: bool = True


LATTICE_FIELDS: tuple[Field, ...] = (
    Field('name', 'str', 'custom', 'scenario name'),
    Field('description', 'str', '', 'one line saying what the scenario shows'),
    Field('plant', 'str', 'lattice', 'plant model', choices=('lattice', 'beam')),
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
    ),
    Field('initial.v', 'floats', {}, 'initial velocities: list of n, or a map', 'm/s'),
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
    Field(
        'integrator.method',
        'str',
        'DOP853',
        'time integrator',
        choices=('DOP853', 'RK45', 'Radau', 'LSODA', 'rk4', 'verlet', 'modified_verlet'),
    ),
    Field('integrator.rtol', 'float', 1e-10, 'relative tolerance (adaptive methods)', '', 0, 1),
    Field('integrator.atol', 'float', 1e-13, 'absolute tolerance (adaptive methods)', '', 0),
    Field('integrator.dt', 'optional_float', None, 'fixed step (rk4, verlet)', 's', 0),
    Field('run.duration', 'float', 500.0, 'simulated time', 's', 0, INF),
    Field('run.record_period', 'float', 0.01, 'recording period of the state', 's', 0, INF),
    Field(
        'run.control_period',
        'optional_float',
        None,
        'sample-and-hold period of the control; null = continuous (embedded mode only)',
        's',
        0,
    ),
)

FIELDS = {'lattice': LATTICE_FIELDS}


def fields_for(plant: str) -> tuple[Field, ...]:
    """The schema of one plant's scenarios."""
    if plant not in FIELDS:
        raise ValueError(f'`plant` must be one of {tuple(FIELDS)}; got {plant!r}')
    return FIELDS[plant]


def _common(plant: str, method: str, dt, duration: float, record_period: float) -> tuple:
    """Name, integrator and run fields, with a plant's defaults."""
    by_name = {f.name: f for f in LATTICE_FIELDS}

    def like(name, **changes):
        field = by_name[name]
        return Field(**{**field.__dict__, **changes})

    return (
        like('name'),
        like('description'),
        like('plant', default=plant, choices=tuple(FIELDS_PLANTS)),
        like('integrator.method', default=method),
        like('integrator.rtol'),
        like('integrator.atol'),
        like('integrator.dt', default=dt),
        like('run.duration', default=duration),
        like('run.record_period', default=record_period),
    )


FIELDS_PLANTS = ('lattice', 'beam')

BEAM_FIELDS: tuple[Field, ...] = (
    *_common('beam', 'verlet', 3.3e-6, 0.5, 1e-3),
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
    Field('beam.backend', 'str', 'numba', 'elastic-force kernel', choices=('numba', 'numpy')),
    Field(
        'control.law', 'str', 'none', 'control law (beam tracking comes later)', choices=('none',)
    ),
)

FIELDS['beam'] = BEAM_FIELDS


def markdown_table(plant: str) -> str:
    """The schema of one plant as a Markdown table (docs/scenarios.md is built from it)."""
    rows = ['| field | type | default | unit | allowed | meaning |', '|---|---|---|---|---|---|']
    for f in fields_for(plant):
        if f.choices:
            allowed = ' / '.join(f.choices)
        elif f.kind in ('int', 'float', 'floats', 'ints', 'optional_float'):
            low = '-∞' if math.isinf(f.lo) else f.lo
            high = '∞' if math.isinf(f.hi) else f.hi
            allowed = f'{"(" if f.strict else "["}{low}, {high}]'
        else:
            allowed = ''
        default = 'null' if f.default is None else f.default
        rows.append(
            f'| `{f.name}` | {f.kind} | `{default}` | {f.unit} | {allowed} | {f.description} |'
        )
    return '\n'.join(rows)

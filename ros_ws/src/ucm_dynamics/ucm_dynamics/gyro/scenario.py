"""Scenario fields and builder of the gyroscope plant (spec lattice_and_gyros.md §3.6).

`FIELDS` lists only the plant-specific fields (the generic loader adds name, plant,
integrator and run fields). `build_parts` turns a resolved nested mapping into the pure
parts of a scenario. The defaults are Example 1 (Table 4.1, sleeping sine chain).

Initial conditions are the thesis's triples ``[θ0, θ0', x]`` [rad, rad/s, -]; the third
entry is an ignorable angle that does not enter the θ dynamics (pairs ``[θ0, θ0']`` are
accepted too).
"""

from __future__ import annotations

from collections.abc import Mapping
import math
from typing import Any

import numpy as np

from ucm_dynamics.gyro.control import NoControl, SyncLaw
from ucm_dynamics.gyro.coupling import TYPES, Coupling
from ucm_dynamics.gyro.model import FORMS, PARAMETER_NAMES, Gyros, GyroSystem
from ucm_dynamics.scenarios.schema import INF, Field

COUPLING_KINDS = ('chain', 'incidence', 'none')
#: largest magnitude of a parameter or initial value (SI): the thesis's are below 40; beyond
#: this the squares and cubes in the equations (alpha^2, e theta'^3) and the control
#: torques overflow or leave no significant digits
MAX_MAGNITUDE = 1e9
LAWS = ('sync', 'none')

# Example 1 (Table 4.1, spec §3.6): the defaults
_EX1_MASTER = [10.5, 1.0, 0.5, 0.02, 38.7, 2.2, 1.0]
_EX1_SLAVES = [
    [10.0, 1.0, 0.5, 0.05, 35.5, 2.0, 1.0],
    [10.5, 1.0, 0.5, 0.04, 38.5, 2.1, 2.0],
    [10.0, 1.0, 0.5, 0.03, 35.8, 2.05, 1.5],
    [10.5, 1.0, 0.45, 0.045, 36.0, 2.05, 1.7],
]
_EX1_SLAVE_INITIAL = [[0.5, 1.0, 0.0], [1.0, -0.5, 0.0], [0.5, 1.0, 0.0], [0.5, 0.5, 0.0]]

FIELDS: tuple[Field, ...] = (
    Field(
        'gyros.form',
        'str',
        'sleeping',
        'sleeping (P = {alpha=p/I, beta, c, e, f, omega, I}) or non_sleeping '
        '(P = {alpha=1/I, beta, c, e, f, omega, p_phi, p_psi}) gyroscopes (spec §3.1)',
        choices=FORMS,
    ),
    Field(
        'gyros.master.params',
        'floats',
        _EX1_MASTER,
        'parameter set P of the master (7 values sleeping, 8 non-sleeping)',
        'SI (see docs/gyros.md)',
        lo=-MAX_MAGNITUDE,
        hi=MAX_MAGNITUDE,
    ),
    Field(
        'gyros.master.initial',
        'floats',
        [-1.0, 0.5, 0.0],
        "master initial condition [theta0, theta0', x] (x ignorable)",
        'rad, rad/s',
        lo=-MAX_MAGNITUDE,
        hi=MAX_MAGNITUDE,
    ),
    Field(
        'gyros.slaves.params',
        'matrix',
        _EX1_SLAVES,
        'parameter set P of each slave, one row per slave',
        'SI (see docs/gyros.md)',
        lo=-MAX_MAGNITUDE,
        hi=MAX_MAGNITUDE,
    ),
    Field(
        'gyros.slaves.initial',
        'matrix',
        _EX1_SLAVE_INITIAL,
        "initial condition [theta0, theta0', x] of each slave, one row per slave",
        'rad, rad/s',
        lo=-MAX_MAGNITUDE,
        hi=MAX_MAGNITUDE,
    ),
    Field(
        'gyros.coupling.kind',
        'str',
        'chain',
        'slave coupling: chain (slave i to i+1), incidence (labelled symmetric matrix) or '
        'none; the master is never coupled',
        choices=COUPLING_KINDS,
    ),
    Field(
        'gyros.coupling.types',
        'strs',
        ['sine'],
        f'coupling laws ({", ".join(TYPES)}): chain, one for all bonds or one per bond; '
        'incidence, law k for matrix entries k',
    ),
    Field(
        'gyros.coupling.params',
        'matrix',
        [[2.0], [1.5], [2.5]],
        'parameters of each law: sine/linear [kappa], toda [a, b], linear_cubic [f, g]',
        'N m (b: 1/rad)',
        lo=-MAX_MAGNITUDE,
        hi=MAX_MAGNITUDE,
    ),
    Field(
        'gyros.coupling.incidence',
        'matrix',
        [],
        'incidence kind: symmetric n x n matrix over the slaves, zero diagonal; entry k > 0 '
        'couples the pair by law k (1-based)',
    ),
    Field('control.law', 'str', 'sync', 'control law', choices=LAWS),
    Field(
        'control.c',
        'float',
        1.0,
        "error damping gain c of e'' + c e' + k e = 0 (spec §3.4)",
        '1/s',
        0,
        INF,
        read_only=False,
    ),
    Field(
        'control.k',
        'float',
        2.0,
        "error stiffness gain k of e'' + c e' + k e = 0",
        '1/s^2',
        0,
        INF,
        read_only=False,
    ),
    Field(
        'control.solver',
        'str',
        'closed_form',
        'closed_form (eq. 4.15) or uk (general fundamental equation with A, b of eq. 4.12)',
        choices=('closed_form', 'uk'),
    ),
)


def _initial(value: Any, where: str) -> tuple[float, float]:
    """``(θ0, θ0')`` from a triple ``[θ0, θ0', x]`` or a pair."""
    if not isinstance(value, list | tuple) or len(value) not in (2, 3):
        raise ValueError(
            f"`{where}` must be [theta0, theta0', x] (or [theta0, theta0']); got {value!r}"
        )
    try:
        theta, rate = float(value[0]), float(value[1])
    except (TypeError, ValueError):
        raise ValueError(f'`{where}` entries must be numbers; got {value!r}') from None
    if not (math.isfinite(theta) and math.isfinite(rate)):
        raise ValueError(f'`{where}` must be finite; got {value!r}')
    return theta, rate


def _rows(value: Any, where: str) -> list:
    if not isinstance(value, list | tuple):
        raise ValueError(f'`{where}` must be a list of rows; got {value!r}')
    for index, row in enumerate(value):
        if not isinstance(row, list | tuple):
            raise ValueError(f'`{where}` row {index + 1} must be a list; got {row!r}')
    return list(value)


def _coupling(data: Mapping, n: int) -> Coupling:
    coupling = data['gyros']['coupling']
    kind = coupling['kind']
    if kind not in COUPLING_KINDS:
        raise ValueError(
            f'`gyros.coupling.kind` must be one of {", ".join(COUPLING_KINDS)}; got {kind!r}'
        )
    if kind == 'none':
        return Coupling.none(n)
    types = coupling['types']
    if isinstance(types, str):
        types = [types]
    if not isinstance(types, list | tuple) or not types:
        raise ValueError(f'`gyros.coupling.types` must be a non-empty list of {", ".join(TYPES)}')
    params = _rows(coupling['params'], 'gyros.coupling.params')
    if kind == 'chain':
        if coupling['incidence']:
            raise ValueError(
                '`gyros.coupling.incidence` is only used with `gyros.coupling.kind: incidence`'
            )
        return Coupling.chain(n, list(types), params, prefix='gyros.coupling')
    matrix = _rows(coupling['incidence'], 'gyros.coupling.incidence')
    return Coupling.from_incidence(matrix, list(types), params, n, prefix='gyros.coupling')


def build_parts(
    data: Mapping,
) -> tuple[GyroSystem, np.ndarray, np.ndarray, SyncLaw | NoControl, np.ndarray, tuple[str, ...]]:
    """The system, initial state and law of a resolved gyro scenario.

    Parameters
    ----------
    data : mapping
        The resolved nested scenario (every field of `FIELDS` present).

    Returns
    -------
    system : GyroSystem
    q0, v0 : ndarray, shape (n+1,)
        ``[θ_m, θ_1, ..., θ_n](0)`` [rad] and rates [rad/s].
    law : SyncLaw or NoControl
    actuated : ndarray of int
        0-based actuated coordinates: the slaves ``1..n``.
    names : tuple of str
        ``('master', 'slave1', ..., 'slaveN')``.

    Raises
    ------
    ValueError
        One line naming the field: a parameter set of the wrong length, an initial state
        at a singularity, across θ = 0 (non-sleeping) or so close to a singularity that the
        run would need more than `model.MAX_STEPS` steps, a bad coupling (unknown type,
        asymmetric matrix, nonzero diagonal, bond to the master), c or k <= 0.
    """
    gyros = data['gyros']
    form = gyros['form']
    if form not in FORMS:
        raise ValueError(f'`gyros.form` must be one of {", ".join(FORMS)}; got {form!r}')
    master_params = gyros['master']['params']
    if not isinstance(master_params, list | tuple):
        raise ValueError(
            f'`gyros.master.params` must be a list of {len(PARAMETER_NAMES[form])} numbers '
            f'{{{", ".join(PARAMETER_NAMES[form])}}}'
        )
    master = Gyros.from_sets(form, [master_params], name='gyros.master.params', labels=['master'])
    slave_rows = _rows(gyros['slaves']['params'], 'gyros.slaves.params')
    n = len(slave_rows)
    if n == 0:
        raise ValueError('`gyros.slaves.params` must hold at least one slave')
    names = ('master', *(f'slave{i + 1}' for i in range(n)))
    slaves = Gyros.from_sets(form, slave_rows, name='gyros.slaves.params', labels=names[1:])
    initial_rows = _rows(gyros['slaves']['initial'], 'gyros.slaves.initial')
    if len(initial_rows) != n:
        raise ValueError(
            f'`gyros.slaves.initial` must hold one row per slave ({n}); got {len(initial_rows)}'
        )
    states = [_initial(gyros['master']['initial'], 'gyros.master.initial')]
    states += [_initial(row, f'gyros.slaves.initial[{i}]') for i, row in enumerate(initial_rows)]
    q0 = np.array([s[0] for s in states])
    v0 = np.array([s[1] for s in states])
    system = GyroSystem(master, slaves, _coupling(data, n))

    def field_of(i: int) -> str:
        return 'gyros.master.initial' if i == 0 else f'gyros.slaves.initial[{i - 1}]'

    system.check_initial(q0, v0, field_of)
    system.check_time_scale(q0, v0, data['run']['duration'], field_of)
    control = data['control']
    if control['law'] == 'sync':
        law: SyncLaw | NoControl = SyncLaw(system, control['c'], control['k'], control['solver'])
    elif control['law'] == 'none':
        law = NoControl(system.n)
    else:
        raise ValueError(f'`control.law` must be one of {", ".join(LAWS)}; got {control["law"]!r}')
    return system, q0, v0, law, system.actuated, names

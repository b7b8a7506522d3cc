"""Scenario fields of beam tracking control and the builder of the law (thesis ch. 6).

`FIELDS` are the ``control.*`` fields of a beam scenario (only these; the plant, integrator and
run fields stay in `ucm_dynamics.scenarios.schema`). `build_control(model, data)` turns the
resolved ``control`` mapping into a `BeamTrackingLaw` and the initial state. Two kinds of
rows, any number of each:

- fixed coordinates, held at their start values: whole nodes (``control.fix_nodes``) and
  single coordinates by name (``control.fix_coordinates``, e.g. ``node31.rx.z``), with the
  common gains ``control.fix_c``, ``control.fix_k`` (0: the thesis's ``phi'' = 0``);
- tracked nodes (``control.track.*``, one entry per node in ``control.track.nodes``): the
  position r held at a point (radius 0) or moved on a circle (spec §12 Ex. 3, and Ex. 4 with
  ``alpha > 0``), each with its gains c, k. Per-node entries are a scalar (all nodes) or a
  list with one value per node.

Example (Ex. 3)::

    control:
      law: tracking
      track: {nodes: [31], center: [[0.35, 0, 0]], radius: 0.05, omega: 200, c: 160, k: 6400}
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
import math
from typing import Any

import numpy as np
import yaml

from ucm_dynamics.beam.constraints import (
    CircleTrajectory,
    fixed_coordinates,
    fixed_nodes,
    prescribed_position,
)
from ucm_dynamics.beam.control import BeamTrackingLaw
from ucm_dynamics.beam.model import BeamModel
from ucm_dynamics.scenarios.schema import Field

__all__ = ['EXAMPLES', 'FIELDS', 'LAWS', 'PLANES', 'Example', 'build_control', 'load_example']

LAWS = ('none', 'tracking')
PLANES = ('yz', 'zy', 'xy', 'yx', 'xz', 'zx')

FIELDS: tuple[Field, ...] = (
    Field(
        'control.law',
        'str',
        'none',
        'none (free beam) or tracking (UK force of the constraints below, spec §12)',
        choices=LAWS,
    ),
    Field(
        'control.fix_nodes',
        'ints',
        [],
        'nodes (1-based: 1 root, n_e+1 tip) whose every coordinate is held at its start value '
        '(Ex. 1: [31])',
        lo=1,
        strict=False,
    ),
    Field(
        'control.fix_coordinates',
        'strs',
        [],
        'single coordinates held at their start value, named node<k>.<r|rx|ry|rz|ryz>.<x|y|z>',
    ),
    Field(
        'control.fix_c',
        'float',
        0.0,
        "gain c of the fixed rows (phi'' + c phi' + k phi = 0)",
        '1/s',
        0,
        strict=False,
        read_only=False,
    ),
    Field(
        'control.fix_k',
        'float',
        0.0,
        'gain k of the fixed rows',
        '1/s^2',
        0,
        strict=False,
        read_only=False,
    ),
    Field(
        'control.track.nodes',
        'ints',
        [],
        'nodes (1-based) whose position r is prescribed (Ex. 2: [21]; Ex. 3, 4: [31])',
        lo=1,
        strict=False,
    ),
    Field(
        'control.track.center',
        'matrix',
        [],
        'per tracked node [x, y, z]: the constant position (radius 0) or the circle centre '
        '(a flat list of 3 per node is accepted too); [] = each node at its start position',
        'm',
    ),
    Field(
        'control.track.radius',
        'floats',
        0.0,
        'circle radius R per tracked node (0: constant position)',
        'm',
        0,
        strict=False,
    ),
    Field('control.track.omega', 'floats', 0.0, 'circle angular rate', 'rad/s'),
    Field(
        'control.track.alpha',
        'floats',
        0.0,
        'rate of the smooth start R (1 - exp(-alpha t)) (0: the circle from t = 0, Ex. 3; '
        'Ex. 4: 40)',
        '1/s',
        0,
        strict=False,
    ),
    Field('control.track.phase', 'floats', 0.0, 'phase of the circle', 'rad'),
    Field(
        'control.track.plane',
        'strs',
        ['yz'],
        'circle plane per node: the axis of R sin, then of R cos (yz: y = R sin, z = R cos)',
        choices=PLANES,
    ),
    Field(
        'control.track.c',
        'floats',
        0.0,
        'gain c of the tracked rows (Ex. 3: 160)',
        '1/s',
        0,
        strict=False,
        read_only=False,
    ),
    Field(
        'control.track.k',
        'floats',
        0.0,
        'gain k of the tracked rows (Ex. 3: 6400)',
        '1/s^2',
        0,
        strict=False,
        read_only=False,
    ),
    Field(
        'control.track.match_velocity',
        'bool',
        False,
        'start each tracked node with its target velocity at t = 0 (Ex. 4, eq. 6.31: '
        '(0, 0, R alpha)); every other velocity is 0',
    ),
)

_DEFAULTS = {f.name: f.default for f in FIELDS}


def _lookup(data: Mapping, dotted: str) -> Any:
    """``data['control']['track'][...]`` with the field default when absent."""
    node: Any = data
    for part in dotted.split('.'):
        if not isinstance(node, Mapping) or part not in node:
            return _DEFAULTS[dotted]
        node = node[part]
    return node


def _as_list(value: Any) -> list:
    if value is None:
        return []
    if isinstance(value, list | tuple | np.ndarray):
        return list(value)
    return [value]


def _per_node(name: str, value: Any, count: int) -> list:
    """A scalar or one-per-node list, broadcast to `count` entries."""
    values = _as_list(value)
    if len(values) == 1:
        return values * count
    if len(values) != count:
        raise ValueError(
            f'`{name}` must be a scalar or a list of {count} (one per tracked node); got '
            f'{len(values)}'
        )
    return values


def _ints(name: str, value: Any) -> list[int]:
    values = _as_list(value)
    for entry in values:
        if isinstance(entry, bool) or not isinstance(entry, int | np.integer):
            raise ValueError(f'`{name}` must be a list of integers; got {value!r}')
    return [int(v) for v in values]


def _number(name: str, value: Any, non_negative: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating):
        raise ValueError(f'`{name}` must be a number; got {value!r}')
    value = float(value)
    if not math.isfinite(value) or (non_negative and value < 0):
        raise ValueError(
            f'`{name}` must be finite{" and >= 0" if non_negative else ""}; got {value}'
        )
    return value


def _centres(value: Any, count: int) -> list[np.ndarray | None]:
    rows = _as_list(value)
    if not rows:
        return [None] * count
    if all(isinstance(r, int | float) and not isinstance(r, bool) for r in rows):
        if len(rows) % 3:
            raise ValueError(
                f'`control.track.center` given flat must hold 3 numbers per node; got {len(rows)}'
            )
        rows = [rows[i : i + 3] for i in range(0, len(rows), 3)]  # flat [x1, y1, z1, x2, ...]
    if len(rows) == 1:
        rows = rows * count
    if len(rows) != count:
        raise ValueError(
            f'`control.track.center` must have one [x, y, z] per tracked node ({count}); got '
            f'{len(rows)}'
        )
    out = []
    for row in rows:
        row = _as_list(row)
        if len(row) != 3:
            raise ValueError(f'`control.track.center` rows must be [x, y, z] [m]; got {row!r}')
        out.append(np.array([_number('control.track.center', x) for x in row]))
    return out


def build_control(
    model: BeamModel, data: Mapping
) -> tuple[BeamTrackingLaw | None, np.ndarray, np.ndarray]:
    """The tracking law and the initial state of a beam scenario's ``control`` fields.

    Parameters
    ----------
    model : BeamModel
        The plant (its clamp decides which coordinates may be constrained).
    data : mapping
        The resolved scenario (``data['control']`` nested as in the YAML); missing control
        fields take their `FIELDS` defaults.

    Returns
    -------
    law : BeamTrackingLaw or None
        None for ``control.law: none``.
    q0, v0 : ndarray, shape (n_f,)
        The horizontal rest start of spec §9; with ``control.track.match_velocity`` the
        tracked nodes' position velocities are their targets' at t = 0 (Ex. 4, eq. 6.31).

    Raises
    ------
    ValueError
        One line naming the field: an unknown law, a node outside the beam, a coordinate the
        clamp removes, a circle out of reach, inconsistent rows, a per-node list of the wrong
        length, tracking without any constraint.
    """
    q0, v0 = model.initial_state()
    law_name = _lookup(data, 'control.law')
    if law_name not in LAWS:
        raise ValueError(f'`control.law` must be one of {", ".join(LAWS)}; got {law_name!r}')
    if law_name == 'none':
        return None, q0, v0
    fix_c = _number('control.fix_c', _lookup(data, 'control.fix_c'), True)
    fix_k = _number('control.fix_k', _lookup(data, 'control.fix_k'), True)
    groups = []
    nodes = _ints('control.fix_nodes', _lookup(data, 'control.fix_nodes'))
    if nodes:
        groups.append(fixed_nodes(model, nodes, c=fix_c, k=fix_k, field='control.fix_nodes'))
    names = _as_list(_lookup(data, 'control.fix_coordinates'))
    if names:
        groups.append(
            fixed_coordinates(model, names, c=fix_c, k=fix_k, field='control.fix_coordinates')
        )
    tracked = _ints('control.track.nodes', _lookup(data, 'control.track.nodes'))
    count = len(tracked)
    per = {
        key: _per_node(f'control.track.{key}', _lookup(data, f'control.track.{key}'), count)
        for key in ('radius', 'omega', 'alpha', 'phase', 'plane', 'c', 'k')
    }
    centres = _centres(_lookup(data, 'control.track.center'), count)
    match_velocity = _lookup(data, 'control.track.match_velocity')
    if not isinstance(match_velocity, bool):
        raise ValueError('`control.track.match_velocity` must be true or false')
    for i, node in enumerate(tracked):
        radius = _number('control.track.radius', per['radius'][i], True)
        plane = per['plane'][i]
        if plane not in PLANES:
            raise ValueError(f'`control.track.plane` must be one of {", ".join(PLANES)}')
        gains = {g: _number(f'control.track.{g}', per[g][i], True) for g in ('c', 'k')}
        centre = centres[i]
        if radius == 0.0:
            target = centre
        else:
            if centre is None:
                centre = model.nodes(q0)[node - 1, 0] if 1 <= node <= model.n_nodes else None
            target = CircleTrajectory(
                np.zeros(3) if centre is None else centre,
                radius,
                _number('control.track.omega', per['omega'][i]),
                _number('control.track.alpha', per['alpha'][i], True),
                _number('control.track.phase', per['phase'][i]),
                (plane[0], plane[1]),
            )
        group = prescribed_position(model, node, target, field='control.track', **gains)
        groups.append(group)
        if match_velocity and group.trajectory is not None:
            index = [model.free_index(node - 1, '1', axis) for axis in range(3)]
            v0[index] = group.trajectory.velocity(0.0)
    if not groups:
        raise ValueError(
            '`control.law` tracking needs constraints: set `control.fix_nodes`, '
            '`control.fix_coordinates` or `control.track.nodes`'
        )
    return BeamTrackingLaw(model, groups), q0, v0


#: the four built-in scenarios of spec §12 (ros_ws/.../scenarios/builtin/<name>.yaml)
EXAMPLES = (
    'beam_ctrl_ex1_clamp_tip',
    'beam_ctrl_ex2_pin_two_nodes',
    'beam_ctrl_ex3_circle_stabilised',
    'beam_ctrl_ex4_circle_smooth',
)


@dataclass(frozen=True)
class Example:
    """A built-in control example ready to run (`load_example`)."""

    name: str
    model: BeamModel
    law: BeamTrackingLaw | None
    q0: np.ndarray
    v0: np.ndarray
    method: str
    dt: float
    duration: float
    record_period: float


def _merge(base: dict, changes: Mapping) -> dict:
    out = dict(base)
    for key, value in changes.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def load_example(
    name: str, *, backend: str = 'numba', control: Mapping | None = None, **beam: Any
) -> Example:
    """Build a built-in control scenario from its YAML directly (model, law, state, run).

    For scripts and tests until the scenario loader knows the control fields. `beam`
    overrides the ``beam:`` section (e.g. ``n_elements=6``) and `control` is merged into the
    ``control:`` section (e.g. ``{'fix_nodes': [7]}`` for the tip of 6 elements).
    """
    if name not in EXAMPLES:
        raise ValueError(f'`name` must be one of {", ".join(EXAMPLES)}; got {name!r}')
    text = resources.files('ucm_dynamics.scenarios').joinpath('builtin', f'{name}.yaml')
    raw = yaml.safe_load(text.read_text(encoding='utf-8'))
    raw = _merge(raw, {'control': control or {}})
    params = {'backend': backend, **raw['beam'], **beam}
    model = BeamModel.from_params(**params)
    law, q0, v0 = build_control(model, raw)
    integ, run = raw['integrator'], raw['run']
    return Example(
        name,
        model,
        law,
        q0,
        v0,
        integ['method'],
        float(integ['dt']),
        float(run['duration']),
        float(run['record_period']),
    )

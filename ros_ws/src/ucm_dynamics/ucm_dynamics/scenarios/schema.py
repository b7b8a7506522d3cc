"""The scenario schema: every field, its type, default, unit, allowed range, meaning.

The fields every plant shares (name, plant, ``control.law``, ``integrator.*``, ``run.*``) are
defined once here (`COMMON_FIELDS`); each plant's registry entry (`ucm_dynamics.plants`)
extends them with its own fields and its own defaults (`plant_schema`). One table per plant
serves the YAML loader (validation, ``--set`` coercion), the ROS parameter declarations of
the nodes (descriptions and ranges) and ``docs/scenarios.md``.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, replace
import math
from typing import Any

INF = math.inf

#: Field kinds: scalars, lists (a scalar broadcasts), lists of strings, matrices (a list of
#: lists of numbers; rows may differ in length), a mapping of names to numbers, and a list
#: of mappings (the written objective's constraints, checked by `ucm_dynamics.objectives`).
KINDS = (
    'int',
    'float',
    'str',
    'bool',
    'floats',
    'ints',
    'optional_float',
    'strs',
    'matrix',
    'mapping',
    'mappings',
)
#: the kinds whose mapping is one value (never flattened into dotted names)
LEAF_KINDS = ('mapping', 'mappings')
#: the ``control.law`` of a written objective, offered by every plant (docs/objectives.md)
OBJECTIVE_LAW = 'constraints'


@dataclass(frozen=True)
class Field:
    """One scenario field.

    ``kind`` is one of `KINDS`: 'floats'/'ints' take a scalar or a list (and, with
    ``sparse``, a ``{index (1-based): value}`` map); 'strs' a list of strings; 'matrix' a
    list of lists of numbers.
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
    #: 'floats'/'ints' only: also accept a sparse ``{index: value}`` map (zeros elsewhere)
    sparse: bool = False

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(
                f'field `{self.name}`: kind must be one of {KINDS}, got {self.kind!r}'
            )


COMMON_FIELDS: tuple[Field, ...] = (
    Field('name', 'str', 'custom', 'scenario name'),
    Field('description', 'str', '', 'one line saying what the scenario shows'),
    Field('plant', 'str', '', 'plant model (required)'),
    Field('control.law', 'str', 'none', 'control law (none = the uncontrolled plant)'),
    Field(
        'control.actuated',
        'strs',
        [],
        f'law {OBJECTIVE_LAW}: the coordinates the control may push (empty = all)',
    ),
    Field('control.params', 'mapping', {}, f'law {OBJECTIVE_LAW}: names -> numbers'),
    Field(
        'control.constraints',
        'mappings',
        [],
        f'law {OBJECTIVE_LAW}: the objective, a list of holonomic or nonholonomic rows '
        '(docs/objectives.md)',
    ),
    Field(
        'integrator.method',
        'str',
        'DOP853',
        'time integrator',
        choices=('DOP853', 'RK45', 'Radau', 'LSODA', 'rk4', 'verlet', 'modified_verlet'),
    ),
    Field('integrator.rtol', 'float', 1e-10, 'relative tolerance (adaptive methods)', '', 0, 1.0),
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
    Field(
        'run.marker_rate',
        'float',
        30.0,
        '3-D frames (/<plant>/markers) per simulated second; 0 = none',
        '1/s',
        0,
        strict=False,
    ),
)


def plant_schema(
    plant: str,
    fields: Iterable[Field],
    *,
    plants: tuple[str, ...] = (),
    **defaults: Any,
) -> tuple[Field, ...]:
    """The full schema of one plant: `COMMON_FIELDS` (with its defaults) + its own fields.

    Parameters
    ----------
    plant : str
        The plant's registry name (the default and only accepted value of ``plant``).
    fields : iterable of Field
        The plant's own fields. A field named like a common one replaces it (e.g. the
        plant's ``control.law`` with its choices).
    plants : tuple of str
        Every registered plant (the documented choices of ``plant``).
    **defaults
        New defaults of common fields, keyed by the dotted name with ``.`` -> ``__``
        (``integrator__method='verlet'``).
    """
    own = {f.name: f for f in fields}
    out = []
    for field in COMMON_FIELDS:
        key = field.name.replace('.', '__')
        if field.name == 'plant':
            field = replace(field, default=plant, choices=plants or (plant,))
        elif key in defaults:
            field = replace(field, default=defaults.pop(key))
        field = own.pop(field.name, field)
        if field.name == 'control.law' and field.choices and OBJECTIVE_LAW not in field.choices:
            field = replace(field, choices=(*field.choices, OBJECTIVE_LAW))
        out.append(field)
    if defaults:
        raise ValueError(f'plant {plant!r}: defaults for unknown common fields {sorted(defaults)}')
    return (*out, *own.values())


def markdown_table(fields: Iterable[Field]) -> str:
    """A schema as a Markdown table (docs/scenarios.md is built from it)."""
    rows = ['| field | type | default | unit | allowed | meaning |', '|---|---|---|---|---|---|']
    for f in fields:
        if f.choices:
            allowed = ' / '.join(f.choices)
        elif f.kind in ('int', 'float', 'floats', 'ints', 'optional_float') or (
            f.kind == 'matrix' and not (math.isinf(f.lo) and math.isinf(f.hi))
        ):
            low = '-∞' if math.isinf(f.lo) else bound_text(f.lo)
            high = '∞' if math.isinf(f.hi) else bound_text(f.hi)
            allowed = f'{"(" if f.strict else "["}{low}, {high}]'
        else:
            allowed = ''
        default = 'null' if f.default is None else f.default
        rows.append(
            f'| `{f.name}` | {f.kind} | `{default}` | {f.unit} | {allowed} | {f.description} |'
        )
    return '\n'.join(rows)


def bound_text(x: float) -> str:
    """A range bound as messages and the table write it: exponent form from 10^6 on."""
    return f'{x:g}' if math.isfinite(x) and abs(x) >= 1e6 else str(x)

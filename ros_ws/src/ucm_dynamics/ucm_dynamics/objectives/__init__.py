"""Control objectives you write: constraints as text, A and b derived, the UK force.

A scenario (or a Python user) writes each objective as a constraint on the plant's named
coordinates, ``q[m51] - A*sin(w*t)`` (holonomic) or ``v[m60] - v[m40]`` (nonholonomic);
`expressions` parses it by a whitelist, `derivation` derives A and b symbolically and
compiles them, and `control` turns them into the Udwadia-Kalaba force of any plant given
its mass operator and applied force (spec §1.2-1.3; docs/objectives.md).

    from ucm_dynamics import objectives
    row = objectives.holonomic('q[m51] - A*sin(w*t)', names, params={'A': 0.5, 'w': 2.0},
                               c=4.0, k=4.0)      # a constraints.HolonomicConstraint
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from ucm_dynamics.constraints import HolonomicConstraint, NonholonomicConstraint
    from ucm_dynamics.objectives.derivation import Objective, ObjectiveError, RowSource

__all__ = [
    'RESIDUAL',
    'Objective',
    'ObjectiveError',
    'RowSource',
    'holonomic',
    'nonholonomic',
    'objective',
    'row_sources',
]

#: the name of the fundamental equation's residual beside the rows in ``constraint_error``
RESIDUAL = 'uk_residual'

#: the names of `derivation` this package hands out, imported on first use: sympy loads only
#: for an objective, not for a summary (`ucm_dynamics.objectives.analysis`)
_DERIVED = ('Objective', 'ObjectiveError', 'RowSource')


def __getattr__(name: str):
    if name in _DERIVED:
        from ucm_dynamics.objectives import derivation

        return getattr(derivation, name)
    raise AttributeError(f'module {__name__!r} has no attribute {name!r}')


#: the keys a constraint mapping of a scenario may have
ROW_KEYS = {'holonomic': ('c', 'k', 'label'), 'nonholonomic': ('gamma', 'label')}


def _names(system) -> tuple[str, ...]:
    """Coordinate names of a system (its ``names``) or a sequence of names."""
    names = getattr(system, 'names', system)
    if isinstance(names, str) or not all(isinstance(n, str) for n in names):
        raise ValueError('`system` must have `names` or be a sequence of coordinate names')
    return tuple(names)


def _single(source: RowSource, system, params, at) -> HolonomicConstraint | NonholonomicConstraint:
    from ucm_dynamics.objectives.compiled import TapedObjective, check_objective
    from ucm_dynamics.objectives.derivation import as_constraint, derive, symbol_table

    names = _names(system)
    table = symbol_table(names, params, 'params')
    row = derive(source, table)
    if at is not None:
        t, q, v = at
        check_objective(TapedObjective((row,), len(names)), float(t), np.asarray(q), np.asarray(v))
    return as_constraint(row, len(names))


def holonomic(
    text: str,
    system,
    params: Mapping[str, float] | None = None,
    *,
    c: float = 0.0,
    k: float = 0.0,
    at: tuple | None = None,
) -> HolonomicConstraint:
    """``phi(q, t) = 0`` from text, stabilised as ``phi'' + c phi' + k phi = 0``.

    Parameters
    ----------
    text : str
        phi in the grammar of `ucm_dynamics.objectives.expressions` (``q[NAME]``, t, params).
    system : object with ``names``, or sequence of str
        The plant's coordinate names (those of ``/<plant>/state``).
    params : mapping, optional
        Names usable in `text` -> finite numbers.
    c, k : float
        Gains [1/s], [1/s^2], >= 0.
    at : (t, q, v), optional
        A state at which the row must be finite; A and b are checked there against
        finite differences.

    Raises
    ------
    ObjectiveError
        One line naming the field and what is wrong.
    """
    from ucm_dynamics.objectives.derivation import RowSource

    return _single(RowSource('holonomic', text, c=c, k=k), system, params, at)


def nonholonomic(
    text: str,
    system,
    params: Mapping[str, float] | None = None,
    *,
    gamma: float = 0.0,
    at: tuple | None = None,
) -> NonholonomicConstraint:
    """``psi(q, v, t) = 0`` from text, stabilised as ``psi' + gamma psi = 0`` (as `holonomic`)."""
    from ucm_dynamics.objectives.derivation import RowSource

    source = RowSource('nonholonomic', text, gamma=gamma)
    return _single(source, system, params, at)


def row_sources(rows: object, where: str = 'control.constraints') -> list[RowSource]:
    """The scenario's ``control.constraints`` list of mappings as `RowSource` objects."""
    from ucm_dynamics.objectives.derivation import KINDS, ObjectiveError, RowSource

    if not isinstance(rows, Sequence) or isinstance(rows, str):
        raise ObjectiveError(f'`{where}` must be a list of constraints (mappings)')
    if not rows:
        raise ObjectiveError(
            f'`{where}` is empty: give at least one constraint, e.g. '
            "{holonomic: 'q[m51] - 0.5*sin(t)', c: 4, k: 4}"
        )
    sources = []
    for index, row in enumerate(rows):
        here = f'{where}[{index}]'
        if not isinstance(row, Mapping):
            raise ObjectiveError(f'`{here}` must be a mapping with holonomic or nonholonomic')
        kinds = [kind for kind in KINDS if kind in row]
        if len(kinds) != 1:
            raise ObjectiveError(f'`{here}` must have exactly one of holonomic, nonholonomic')
        kind = kinds[0]
        allowed = (kind, *ROW_KEYS[kind])
        for key in row:
            if key not in allowed:
                raise ObjectiveError(
                    f'`{here}.{key}` is not a field of a {kind} row (allowed: '
                    f'{", ".join(allowed)})'
                )
        label = row.get('label', f'constraint{index}')
        if not (isinstance(label, str) and label and label.isprintable()) or label == RESIDUAL:
            raise ObjectiveError(
                f'`{here}.label` must be a non-empty string other than {RESIDUAL!r}, got {label!r}'
            )
        gains = {name: row[name] for name in ROW_KEYS[kind] if name != 'label' and name in row}
        sources.append(RowSource(kind, row[kind], label=label, where=here, **gains))
    labels = [s.label for s in sources]
    twice = sorted({label for label in labels if labels.count(label) > 1})
    if twice:
        raise ObjectiveError(f'`{where}`: the label {twice[0]!r} names two rows')
    return sources


def objective(
    rows: object,
    names: Sequence[str],
    params: Mapping[str, float] | None = None,
    *,
    initial: tuple | None = None,
    where: str = 'control',
) -> Objective:
    """The compiled objective of a scenario's ``control.constraints`` and ``control.params``.

    `initial` = (t0, q0, v0): every row is checked there (finite; A and b against finite
    differences). Errors name ``<where>.constraints[i].<field>``.
    """
    from ucm_dynamics.objectives.compiled import TapedObjective, check_objective
    from ucm_dynamics.objectives.derivation import derive, symbol_table

    table = symbol_table(names, params, f'{where}.params')
    derived = tuple(derive(s, table) for s in row_sources(rows, f'{where}.constraints'))
    built = TapedObjective(derived, len(names))
    if initial is not None:
        t, q, v = initial
        check_objective(built, float(t), np.asarray(q, dtype=float), np.asarray(v, dtype=float))
    return built

"""A row's value and status, from the outcomes of its examples.

Statuses: ``pass`` (the check holds), ``differs`` (it does not), ``not reproducible`` (the
thesis's number cannot be had, the row says why; ucm's value is still shown), ``failed``
(an example of the row raised: its error), ``skipped`` (a ``--full`` number in a ``--quick``
report). `FAILING` are the statuses that fail the command and CI.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import re

import numpy as np

from ucm_bringup.reproduce.runner import Outcome
from ucm_bringup.reproduce.table import EXAMPLES, Row

FAILING = ('differs', 'failed')
_BY_NAME = {e.name: e for e in EXAMPLES}


@dataclass(frozen=True)
class Result:
    """A row as reported: ucm's value (None when there is none), status, note, command."""

    row: Row
    value: object
    status: str
    note: str
    command: str


def lookup(numbers: dict, key: str):
    """`numbers[key]`, or element i of a list for ``key[i]``; KeyError when missing."""
    match = re.fullmatch(r'(.*)\[(\d+)\]', key)
    if match is None:
        return numbers[key]
    values = numbers[match.group(1)]
    return None if values is None else values[int(match.group(2))]


def tip_difference(a: Outcome, b: Outcome) -> float:
    """max |tip_a − tip_b| [m] over the record instants both runs have."""
    ta, *xa = (np.asarray(c) for c in a.series['tip'])
    tb, *xb = (np.asarray(c) for c in b.series['tip'])
    common, ia, ib = np.intersect1d(np.round(ta * 1e9), np.round(tb * 1e9), return_indices=True)
    if not common.size:
        raise ValueError('the two runs share no record instant')
    pa, pb = np.stack(xa, axis=1)[ia], np.stack(xb, axis=1)[ib]
    return float(np.max(np.linalg.norm(pa - pb, axis=1)))


def value_of(row: Row, outcomes: dict[str, Outcome]):
    """ucm's number for `row` (its example's, or combined with `row.other`'s)."""
    mine = outcomes[row.example]
    if row.combine == 'tip_difference':
        return tip_difference(mine, outcomes[row.other])
    value = lookup(mine.numbers, row.value)
    if row.combine == 'ratio':
        other = lookup(outcomes[row.other].numbers, row.value)
        return None if value is None or other is None else value / other
    return value


def holds(check: tuple, value, reference) -> bool:
    """Whether `value` passes `check` against `reference` (`table.Row`)."""
    kind = check[0]
    if kind == 'never':
        return value is None
    if value is None or not math.isfinite(value):
        return False
    if kind == 'abs':
        return abs(value - reference) <= check[1]
    if kind == 'rel':
        return abs(value - reference) <= check[1] * abs(reference)
    if kind == 'below':
        return value <= check[1]
    if kind == 'above':
        return value >= check[1]
    raise ValueError(f'unknown check {kind!r}')


def command_of(row: Row, quick: bool) -> str:
    names = [row.example, *([row.other] if row.other else [])]
    commands = [_BY_NAME[n].command(_BY_NAME[n].duration(quick)) for n in names]
    return ' ; '.join(commands) + f'  → {row.value}'


def evaluate(row: Row, outcomes: dict[str, Outcome], quick: bool) -> Result:
    """The row's value and status (never raises: a missing number is a failed row)."""
    command = command_of(row, quick)
    names = [row.example, *([row.other] if row.other else [])]
    if (quick and row.full_only) or any(n not in outcomes for n in names):
        return Result(row, None, 'skipped', "a --full number (the thesis's horizon)", command)
    errors = [f'{n}: {outcomes[n].error}' for n in names if outcomes[n].error]
    if errors:
        return Result(row, None, 'failed', '; '.join(errors), command)
    try:
        value = value_of(row, outcomes)
    except (KeyError, IndexError, ValueError) as exc:
        return Result(row, None, 'failed', f'no number {row.value!r} ({exc})', command)
    if row.not_reproducible:
        return Result(row, value, 'not reproducible', row.not_reproducible, command)
    status = 'pass' if holds(row.check, value, row.reference) else 'differs'
    return Result(row, value, status, '', command)

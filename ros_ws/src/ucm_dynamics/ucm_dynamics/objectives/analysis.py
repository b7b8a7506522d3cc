"""The summary of a written objective's run (``ucm run``, ``ucm analyze``): its rows' errors.

A run of ``control.law: constraints`` is judged by its own rows, not by the plant's laws
(no H*, no synchronisation of the built-in ``sync``). From ``/objective/constraint_error``
(phi or psi of each row, named by label, and the fundamental equation's residual) and the
recorded control:

- per row: when ``|error|`` fell below `SETTLED` for good [s] (None: never), the largest
  ``|error|`` from then on (or over the last 10 % of the run if it never settled), and the
  final ``|error|`` (units of the row: m, rad, m/s...);
- ``max_uk_residual``: the largest ``||A q'' - b||`` (round-off unless rows contradict);
- ``control_effort``: ``∫ |F_C|^2 dt`` over the recorded control (trapezoid rule) [N^2 s,
  generalised].
"""

from __future__ import annotations

import numpy as np

from ucm_dynamics.objectives import RESIDUAL
from ucm_dynamics.recording import Recording

__all__ = ['SETTLED', 'is_objective_run', 'metrics', 'summary_labels']

#: a row's |error| below this [its units] counts as settled (the gyros' sync uses 1e-6 too)
SETTLED = 1e-6
#: fraction of the run at its end over which an unsettled row's error is taken
TAIL = 0.1
#: the summary key of the law, and its value for a written objective
LAW_KEY, LAW = 'law', 'constraints'


def is_objective_run(rec: Recording) -> bool:
    """Whether the recording is of a written objective (its constraint_error ends with the
    `RESIDUAL` row, which no row label may take)."""
    error = rec.diagnostics.get('constraint_error')
    return error is not None and bool(error.names) and error.names[-1] == RESIDUAL


def _settled_at(t: np.ndarray, size: np.ndarray) -> float | None:
    """First time after which ``size <= SETTLED`` for good (None if the last one is not)."""
    outside = ~(size <= SETTLED)
    if outside[-1]:
        return None
    beyond = np.flatnonzero(outside)
    return float(t[0]) if beyond.size == 0 else float(t[beyond[-1] + 1])


def metrics(rec: Recording) -> dict:
    """The objective's numbers of a recording (module docstring); empty if it has none."""
    if not is_objective_run(rec):
        return {}
    error = rec.diagnostics['constraint_error']
    t = error.t
    out: dict = {LAW_KEY: LAW}
    if not t.size:
        return out
    rows = error.names[:-1]
    out['constraint_rows'] = ', '.join(rows)
    tail = t >= t[0] + (1.0 - TAIL) * (t[-1] - t[0])
    for i, row in enumerate(rows):
        size = np.abs(error.position[:, i])
        settled = _settled_at(t, size)
        after = t >= settled if settled is not None else tail
        out[f'settled[{row}]'] = settled
        out[f'max_error_after_settling[{row}]'] = float(size[after].max())
        out[f'final_error[{row}]'] = float(size[-1])
    out['max_uk_residual'] = float(np.max(error.position[:, -1]))
    if rec.control.size and rec.control_t.size > 1:
        power = np.sum(rec.control * rec.control, axis=1)
        dt = np.diff(rec.control_t)
        out['control_effort'] = float(np.sum(0.5 * (power[1:] + power[:-1]) * dt))
    return out


def summary_labels(summary: dict) -> list[tuple[str, str]]:
    """``(key, label)`` of the objective's lines of `summary`, row by row."""
    rows = [r for r in summary.get('constraint_rows', '').split(', ') if r]
    labels = [('constraint_rows', 'objective rows')]
    for row in rows:
        labels += [
            (f'settled[{row}]', f'{row}: |error| < {SETTLED:g} for good from [s]'),
            (
                f'max_error_after_settling[{row}]',
                f'{row}: max |error| once settled (else last 10%)',
            ),
            (f'final_error[{row}]', f'{row}: final |error|'),
        ]
    labels += [
        ('max_uk_residual', "max ||A q'' - b|| (uk_residual)"),
        ('control_effort', 'control effort, integral of |F_C|^2 dt'),
    ]
    return labels

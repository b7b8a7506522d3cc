"""A plant's analysis: what ``ucm analyze`` and ``ucm lyapunov`` add for it, in one object.

Everything here reads a finished run, a `ucm_dynamics.recording.Recording` (plain arrays),
or the scenario; the generic summary, CSV files and plots (``ucm_bringup.analysis``) come
first and the plant's own are appended.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Analysis:
    """The analysis of one plant (every part optional).

    Attributes
    ----------
    metrics : callable, optional
        ``metrics(recording) -> dict`` of the plant's own numbers for ``ucm analyze``.
    summary_labels : tuple of (key, label)
        How `metrics` keys read in the summary, in order.
    json_keys : mapping
        ``metrics`` key (and ``peak_control``) -> its ``ucm analyze --json`` key, the unit
        as a suffix (``_s``, ``_J``, ``_m``, ``_rad``, ``_Nm``, ``_N``; ``_si``: the SI
        unit of each generalised coordinate or row). Names, counts and ratios keep theirs.
    coordinate_units : callable, optional
        ``coordinate_units(name) -> (q unit, q' unit, effort unit)`` of the generalised
        coordinate `name` (``('m', 'm/s', 'N')``), for the CSV headers and plot axes; None:
        ``SI`` for each.
    summary_fields : tuple of str
        The state arrays (``'position'``, ``'velocity'``, ``'effort'``) that `metrics`
        reads: the summary after a run loads only these (memory).
    plots : callable, optional
        ``plots(recording, directory) -> [Path]``: the plant's own PNG plots.
    exports : callable, optional
        ``exports(recording, stem) -> [Path]``: extra CSV files next to ``--csv``.
    outline : callable, optional
        ``outline(recording) -> (x label, y label, X (k, m), Y (k, m))``: the curve per
        sample that ``ucm analyze --animate`` draws (a displacement profile, a shape).
    lyapunov_systems : callable, optional
        ``lyapunov_systems(scenario) -> [(label, model, q0, v0, variational)]``: the
        (sub)systems whose Lyapunov spectra ``ucm lyapunov`` computes; each model has
        ``accel`` and ``jacobian``, `variational` is its compiled variational system or None
        (`ucm_dynamics.lyapunov.spectrum`). None: the plant has no spectra.
    """

    metrics: Callable[[Any], dict] | None = None
    summary_labels: tuple[tuple[str, str], ...] = ()
    json_keys: Mapping[str, str] = field(default_factory=dict)
    coordinate_units: Callable[[str], tuple[str, str, str]] | None = None
    summary_fields: tuple[str, ...] = ('position', 'velocity', 'effort')
    plots: Callable[[Any, Path], list[Path]] | None = None
    exports: Callable[[Any, Path], list[Path]] | None = None
    outline: Callable[[Any], tuple] | None = None
    lyapunov_systems: Callable[[Any], list] | None = None


def log_rows(ax, t: np.ndarray, values: np.ndarray, names: list[str], **style) -> list:
    """Each column j of `values` (k, m) as |values[:, j]| over `t` [s] on the log axis `ax`,
    labelled ``names[j]``; `style` goes to ``semilogy``.

    A log axis has no 0: exact zeros are gaps in a line, and a row that is 0 at every sample
    has no line at all; it is named in a note at the foot of the axes (why it is missing)
    instead of in the legend. Returns the line of each row (None for a row not drawn).
    """
    ax.set_yscale('log')
    lines, zero = [], []
    for j, name in enumerate(names):
        size = np.abs(values[:, j])
        if not np.any(size > 0):
            zero.append(name)
            lines.append(None)
            continue
        lines.append(ax.semilogy(t, np.where(size > 0, size, np.nan), label=name, **style)[0])
    if zero:
        ax.text(
            0.01, 0.01, f'exactly 0 at every sample, no point on a log axis: {", ".join(zero)}',
            transform=ax.transAxes, fontsize=7, va='bottom', color='0.3',
        )  # fmt: skip
    return lines

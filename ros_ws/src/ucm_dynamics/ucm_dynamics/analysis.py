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
    summary_fields: tuple[str, ...] = ('position', 'velocity', 'effort')
    plots: Callable[[Any, Path], list[Path]] | None = None
    exports: Callable[[Any, Path], list[Path]] | None = None
    outline: Callable[[Any], tuple] | None = None
    lyapunov_systems: Callable[[Any], list] | None = None

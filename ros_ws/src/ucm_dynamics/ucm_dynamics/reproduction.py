"""A plant's part of ``ucm reproduce``: its examples, its rows, its probes and figures.

A plant with thesis (or spec) numbers to re-run declares a `Reproduction` in its folder and
hangs it on its `PlantSpec` (``reproduction=``); ``ucm_bringup.reproduce`` collects them in
registry order (its table is their concatenation) and runs, checks and reports them without
naming a plant.

An `Example` is one run (a built-in scenario with ``--set`` overrides, a duration for
``--quick`` and for ``--full``) or one Lyapunov computation. A `Row` is one number: which
example and which of its numbers (a ``ucm analyze --json`` key, a probe's key, an index into
a list), the reference value and where it is (the thesis's table, figure or section, or the
spec's target where the thesis is wrong, random or unreadable: ``source`` says which), the
check and why it is that, and, where the thesis's number cannot be had, the reason.

Everything a probe or an overlay reads is an `Outcome` (plain data, from a worker process):
its numbers, the plant's plots and the short series that its `Reproduction.series` kept.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
import shlex
from typing import Any

import numpy as np

#: samples kept per series for the overlay figures (the plots of the plants are whole)
SERIES_POINTS = 2000


@dataclass(frozen=True)
class Example:
    """One run of a scenario (``kind='run'``) or one ``ucm lyapunov`` (``'lyapunov'``).

    ``group`` is the plant's registry name: ``ucm_bringup.reproduce.table`` fills it in.
    """

    name: str
    title: str
    scenario: str
    full: float  # duration of --full [s] (the thesis's)
    quick: float | None  # duration of --quick [s]; None: --full only
    overrides: tuple = ()  # (key, value) pairs, as --set
    kind: str = 'run'
    probes: tuple = ()  # (probe, *arguments), `Reproduction.probes`
    plots: tuple = ()  # the plant's plot files shown (`Analysis.plots` names)
    cost: float = 1.0  # rough wall time of --full [s], to start the long ones first
    group: str = ''

    def duration(self, quick: bool) -> float:
        return self.quick if quick and self.quick is not None else self.full

    def runs_in(self, quick: bool) -> bool:
        return not quick or self.quick is not None

    def cost_of(self, quick: bool) -> float:
        return self.cost * self.duration(quick) / self.full

    def command(self, duration: float) -> str:
        """The command that gives this example's numbers."""
        sets = [part for key, value in self.overrides for part in ('--set', f'{key}={value}')]
        if self.kind == 'lyapunov':
            return shlex.join(
                [
                    'scripts/ucm',
                    'lyapunov',
                    self.scenario,
                    '--duration',
                    f'{duration:g}',
                    *sets,
                    '--json',
                ]
            )
        out = f'runs/{self.name}.mcap'
        run = [
            'scripts/ucm',
            'run',
            self.scenario,
            '--mode',
            'embedded',
            '--duration',
            f'{duration:g}',
            *sets,
            '--out',
            out,
        ]
        return f'{shlex.join(run)} && scripts/ucm analyze {out} --json'

    def command_in(self, quick: bool) -> str:
        """The command of this example in ``--quick`` (True) or ``--full`` mode."""
        return self.command(self.duration(quick))


@dataclass(frozen=True)
class Row:
    """One number of the report.

    ``value``: the key of the example's numbers, ``key[i]`` for an element of a list; for a
    row over two examples (``other``), ``ratio`` divides this example's value by the other's
    and ``tip_difference`` is max |tip − other's tip| over the common record instants.
    ``check``: ``('abs', tol)`` |ucm − ref| ≤ tol; ``('rel', tol)`` relative; ``('below',
    bound)`` / ``('above', bound)``; ``('never',)`` the time is never reached (None).
    """

    example: str
    quantity: str
    unit: str
    value: str
    reference: float | str
    where: str
    source: str  # 'thesis' or 'spec'
    check: tuple
    why: str
    not_reproducible: str = ''
    full_only: bool = False
    other: str = ''
    combine: str = ''  # '', 'ratio' or 'tip_difference'


@dataclass
class Outcome:
    """What one example gave: its numbers (``ucm analyze --json`` keys and probes), the
    plant's plots (file name -> PNG bytes), series for the overlay figures, or its error."""

    name: str
    duration: float
    numbers: dict = field(default_factory=dict)
    plots: dict = field(default_factory=dict)
    series: dict = field(default_factory=dict)
    error: str = ''
    wall_s: float = 0.0


@dataclass(frozen=True)
class Overlay:
    """A figure over several runs: its file name in the report's figures/, the matplotlib
    figure (the report turns it into a PNG) and its caption (scenarios and commands)."""

    name: str
    figure: Any
    caption: str


@dataclass(frozen=True)
class Reproduction:
    """A plant's part of ``ucm reproduce``.

    Attributes
    ----------
    title : str
        The heading of the plant's section of the report.
    examples : tuple of Example
        Its runs, in report order.
    rows : tuple of Row
        Its numbers, in report order (data: one row per number).
    probes : mapping
        Probe name -> ``probe(recording, *arguments) -> {key: value}``: numbers of a
        recording that ``ucm analyze`` does not print (`Example.probes`), each key with
        its unit as the ``ucm analyze --json`` keys have.
    series : callable, optional
        ``series(recording) -> {name: [t, column, ...]}``: the short series (lists of
        floats, `thin`) the overlays draw.
    plot_figures : mapping
        Plot file of `Analysis.plots` -> the thesis figures it corresponds to (captions).
    overlays : tuple of callables
        ``draw(outcomes, quick) -> Overlay | None`` from ``{example: Outcome}`` (None: none
        of its runs ran), in report order.
    """

    title: str
    examples: tuple[Example, ...]
    rows: tuple[Row, ...]
    probes: Mapping[str, Callable[..., dict]] = field(default_factory=dict)
    series: Callable[[Any], dict] | None = None
    plot_figures: Mapping[str, str] = field(default_factory=dict)
    overlays: tuple[Callable[[dict, bool], Overlay | None], ...] = ()


def thin(t: np.ndarray, *columns: np.ndarray) -> list[list[float]]:
    """``[t, *columns]`` with at most `SERIES_POINTS` samples each, as lists of floats
    (picklable, plain)."""
    stride = max(1, -(-t.size // SERIES_POINTS))
    return [t[::stride].tolist(), *(c[::stride].tolist() for c in columns)]


def sample_at(t: np.ndarray, when: float) -> int | None:
    """Index of the sample nearest `when` [s]; None when the run ended before it."""
    if when > t[-1] + 1e-9 * max(1.0, abs(when)):
        return None
    return int(np.argmin(np.abs(t - when)))


def constraint_error(rec):
    """The recording's ``constraint_error`` diagnostic (ValueError when it has none)."""
    error = rec.diagnostics.get('constraint_error')
    if error is None or not error.t.size:
        raise ValueError('the recording has no constraint_error diagnostic')
    return error


def series_of(outcomes: Mapping[str, Outcome], name: str) -> dict:
    """The series of example `name` ({} when it did not run or failed)."""
    outcome = outcomes.get(name)
    return outcome.series if outcome is not None else {}


def thesis_reference(rows: tuple[Row, ...], example: str, value: str):
    """The thesis's numeric reference of a row of `rows` (None when the thesis has no
    number)."""
    for row in rows:
        numeric = isinstance(row.reference, float | int) and not row.combine
        if row.example == example and row.value == value and row.source == 'thesis' and numeric:
            return row.reference
    return None


def pyplot():
    """matplotlib's pyplot on the Agg backend (no display: the report's PNGs)."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    return plt

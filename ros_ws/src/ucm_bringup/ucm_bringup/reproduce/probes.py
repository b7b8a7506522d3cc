"""A run's numbers that ``ucm analyze`` does not print, and the short series the overlay
figures draw: each plant's own (`ucm_dynamics.reproduction.Reproduction.probes` and
``series``), looked up here by the example's plant or the recording's.

A probe of `Example.probes` is a tuple: the probe's name, then its arguments. Probes read the
same `ucm_dynamics.recording.Recording` that ``ucm analyze`` reads; none simulates anything.
"""

from __future__ import annotations

from ucm_bringup.reproduce.table import REPRODUCTIONS, Example
from ucm_dynamics.recording import Recording


def measure(example: Example, probe: tuple, rec: Recording) -> dict:
    """The numbers of `probe` = ``(name, *arguments)`` of `example`'s plant."""
    name, *arguments = probe
    return REPRODUCTIONS[example.group].probes[name](rec, *arguments)


def series(rec: Recording) -> dict:
    """The recording's plant's short series for the overlays ({} when it keeps none)."""
    part = REPRODUCTIONS.get(rec.plant)
    return {} if part is None or part.series is None else part.series(rec)

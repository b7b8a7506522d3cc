"""Shared pieces of the sample-and-hold studies (``gyro_sampled.py``, ``beam_control_periods.py``).

A study runs a scenario at a control period P two ways and compares them: in-process
(`ucm_dynamics.simulate.simulate_scenario` with ``control_period=P``: the law every P, the
plant's integrator with the force held in between) and as the lockstep ROS graph (clock,
plant, controller, recorder; `ucm_bringup.launch.run_graph`), which equals the in-process run
bit for bit at the stamps both keep.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TextIO

import numpy as np

from ucm_bringup import analysis
from ucm_bringup.launch import RunSummary, run_graph
from ucm_dynamics.recording import Recording
from ucm_dynamics.simulate import simulate_scenario


def record_sampled(
    scenario, period: float, quantity: Callable, duration: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """In-process sample-and-hold run: ``(t (k,), quantity(t, q, v, u) stacked (k, ...))`` at
    the recorded ticks (every ``run.record_period``); ``period=None`` runs the scenario as it
    is (continuous if it has no ``run.control_period``). An exception raised by `quantity`
    (or the plant's monitor) stops the run and propagates."""
    times, values = [], []

    def record(t, q, v, u):
        values.append(quantity(t, q, v, u))
        times.append(t)

    simulate_scenario(scenario, duration=duration, control_period=period, recorder=record)
    return np.array(times), np.array(values)


def run_lockstep(
    scenario,
    period: float,
    out: Path,
    record_period: float | None = None,
    log: TextIO | None = None,
) -> tuple[RunSummary, Recording | None]:
    """The lockstep ROS graph of `scenario` at control period `period` [s], recorded to `out`
    (one sample per `record_period` [s] of every topic; the nodes' output to `log`, default
    stderr). Returns the summary and, when the run reached its duration, the recording."""
    summary = run_graph(
        scenario,
        mode='lockstep',
        out=out,
        control_period=period,
        record_period=record_period,
        show_progress=False,
        participant_timeout=30.0,
        log=log,
    )
    return summary, analysis.load_recording(summary.out) if summary.ok else None


def common_stamps(t: np.ndarray, kept: np.ndarray) -> np.ndarray:
    """Boolean mask of the entries of `t` [s] whose stamp (to the ns) is also in `kept`."""
    return np.isin(np.round(np.asarray(t) * 1e9), np.round(np.asarray(kept) * 1e9))


def pyplot():
    """matplotlib.pyplot on the Agg backend (files only, no display)."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    return plt

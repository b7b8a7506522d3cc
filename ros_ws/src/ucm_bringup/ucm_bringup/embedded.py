"""The ``embedded`` mode: simulate a scenario in this process and record it to MCAP.

No ROS graph: the control law runs inside the integrator (continuous) or at every tick
of a sample-and-hold period, via `ucm_dynamics.simulate`. The recording holds the topics
a ROS run records (``/clock``, ``/<plant>/state``, ``/<plant>/control``,
``/<plant>/wrench``, ``/<plant>/energy``), at the record period, stamped in sim time.
"""

from __future__ import annotations

from collections.abc import Callable
import os
from pathlib import Path

import numpy as np

from ucm_bringup.mcap_io import RunWriter
from ucm_bringup.run_metadata import run_metadata
from ucm_dynamics.simulate import simulate_continuous, simulate_sampled
from ucm_msgs_py import codecs, topics


def plant_views(scenario, q: np.ndarray, v: np.ndarray, u: np.ndarray):
    """Wrench frames/forces and energy values of one sample (the plant node's views).

    Lattice: force.x on each actuated mass; energies kinetic, potential, total (H), target
    (H*). Beam: no actuators yet; energies kinetic, elastic, gravitational, total.
    """
    model = scenario.model
    if scenario.plant == 'beam':
        from ucm_dynamics.beam.diagnostics import energies

        return [], np.zeros((0, 3)), energies(model, q, v)
    forces = np.zeros((scenario.actuated.size, 3))
    forces[:, 0] = u[scenario.actuated]
    frames = [f'm{i + 1}' for i in scenario.actuated]
    energy = {**model.energies(q, v), 'target': float(getattr(scenario.law, 'h_star', 0.0))}
    return frames, forces, energy


def run_embedded(
    scenario,
    out: str | os.PathLike,
    *,
    duration: float | None = None,
    control_period: float | None = None,
    command: str = '',
    progress: Callable[[float], None] | None = None,
) -> Path:
    """Simulate ``scenario`` in-process and write ``out`` (finalised even on Ctrl-C).

    Parameters
    ----------
    duration : float, optional
        Sim time [s]; default the scenario's ``run.duration``.
    control_period : float, optional
        Sample-and-hold period [s]; default the scenario's (None = continuous law).
    """
    duration = scenario.duration if duration is None else duration
    if control_period is None:
        control_period = scenario.control_period
    plant = scenario.plant
    names = scenario.coordinate_names
    act_names = [names[i] for i in scenario.actuated]
    state_t, control_t = topics.state_topic(plant), topics.control_topic(plant)
    wrench_t, energy_t = topics.wrench_topic(plant), topics.energy_topic(plant)
    meta = run_metadata(scenario, 'embedded', control_period, command)
    with RunWriter(out, meta) as writer:
        writer.finalise_on_signals()

        def record(t: float, q: np.ndarray, v: np.ndarray, u: np.ndarray) -> None:
            ns = round(t * 1e9)
            writer.write(topics.CLOCK, codecs.clock_msg(ns), ns)
            writer.write(state_t, codecs.state_msg(names, q, v, u, ns), ns)
            if act_names:
                # the control answering this state (u_k), as a controller node publishes
                # it; `u` is the force applied over the interval ending here (u_{k-1})
                answer = scenario.law(t, q, v)[scenario.actuated]
                writer.write(control_t, codecs.control_msg(act_names, answer, ns), ns)
            frames, forces, energies = plant_views(scenario, q, v, u)
            for msg in codecs.wrench_msgs(frames, forces, np.zeros_like(forces), ns):
                writer.write(wrench_t, msg, ns)
            writer.write(energy_t, codecs.energy_msg(ns, energies), ns)

        args = (scenario.model, scenario.law, scenario.q0, scenario.v0, duration)
        if control_period is None:
            simulate_continuous(
                *args, scenario.integrator, scenario.record_period, record, progress
            )
        else:
            simulate_sampled(
                *args,
                control_period,
                scenario.integrator,
                scenario.record_period,
                record,
                progress,
            )
    return Path(out)

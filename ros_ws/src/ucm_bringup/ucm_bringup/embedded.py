"""The ``embedded`` mode: simulate a scenario in this process and record it to MCAP.

No ROS graph: the control law runs inside the integrator (continuous) or at every tick
of a sample-and-hold period, via `ucm_dynamics.simulate.simulate_scenario`. The recording
holds the topics a ROS run records, written from the same view functions the nodes call
(the plant's registry entry), at the record period, stamped in sim time:
``/clock``, ``/<plant>/state`` and ``/<plant>/energy`` (the plant's), and with a controller
``/<plant>/control``, ``/<plant>/wrench`` and ``/<controller>/<diagnostic>`` (its).
"""

from __future__ import annotations

from collections.abc import Callable
import os
from pathlib import Path

import numpy as np

from ucm_bringup.mcap_io import RunWriter
from ucm_bringup.run_metadata import run_metadata
from ucm_dynamics import plants
from ucm_dynamics.simulate import simulate_scenario
from ucm_msgs_py import codecs, markers, topics


def sample_messages(
    scenario, t: float, q: np.ndarray, v: np.ndarray, u: np.ndarray, with_markers: bool = False
):
    """``[(topic, message)]`` of one sample, as the graph's nodes publish them.

    ``u`` is the force applied over the interval that ends at ``t`` (the state's effort);
    the controller's messages carry its answer to this state, ``u_k = law(t, q, v)``;
    ``with_markers`` adds the plant's 3-D picture (the caller keeps the frame rate).
    """
    spec, plant, ns = scenario.spec, scenario.plant, round(t * 1e9)
    effort = spec.state_effort(scenario, u)
    out = [
        (topics.CLOCK, codecs.clock_msg(ns)),
        (topics.state_topic(plant), codecs.state_msg(scenario.names, q, v, effort, ns)),
    ]
    controller = scenario.controller
    if controller is not None:
        answer = np.asarray(scenario.law(t, q, v), dtype=float)
        control = codecs.control_msg(scenario.actuated_names, answer[scenario.actuated], ns)
        out.append((topics.control_topic(plant), control))
        frames, forces, torques = spec.wrenches(scenario, answer)
        out += [
            (topics.wrench_topic(plant), m)
            for m in codecs.wrench_msgs(frames, forces, torques, ns)
        ]
        for suffix, (names, pos, vel) in spec.diagnostics(scenario, t, q, v).items():
            topic = topics.diagnostic_topic(controller.node, suffix)
            out.append((topic, codecs.named_values_msg(ns, names, pos, vel)))
    energy = codecs.energy_msg(ns, spec.energies(scenario, t, q, v))
    out.append((topics.energy_topic(plant), energy))
    if with_markers and spec.markers is not None:
        shapes = spec.markers(scenario, t, q, v, u)
        out.append((topics.markers_topic(plant), markers.marker_array(shapes, ns)))
    return out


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
    if control_period is None:
        control_period = scenario.control_period
    meta = run_metadata(scenario, 'embedded', control_period, command)
    with RunWriter(out, meta) as writer:
        writer.finalise_on_signals()

        rate = scenario.data['run']['marker_rate']
        last_frame = [-1]

        def record(t: float, q: np.ndarray, v: np.ndarray, u: np.ndarray) -> None:
            ns = round(t * 1e9)
            frame = plants.marker_frame(t, rate)
            drawn = frame is not None and frame > last_frame[0]
            if drawn:
                last_frame[0] = frame
            for topic, message in sample_messages(scenario, t, q, v, u, drawn):
                writer.write(topic, message, ns)

        simulate_scenario(scenario, duration, control_period, record, progress)
    return Path(out)

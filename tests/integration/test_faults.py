"""Faults of a ROS run: a controller that dies, Ctrl-C, a plant with a bad parameter.

Issue 3 "Faults": the run ends non-zero and says which node and why; the MCAP is finalised
and holds what was received up to that point; no node process is left behind.
"""

from __future__ import annotations

import os
import signal

from graph_helpers import PERIOD, SMALL_SET, recorded_states, run_python, small_scenario
import numpy as np
import pytest
import yaml

from ucm_bringup.launch import EXIT_NODE_FAILED, EXIT_WATCHDOG, run_graph
from ucm_bringup.mcap_reader import read_channels
from ucm_bringup.testing import alive

pytestmark = pytest.mark.ros

WATCHDOG = 10.0  # a starved node on a slow host is not silent this long; a dead one is


def _check_prefix_of_run(path):
    """The recording is finalised and its states are a gapless prefix of the tick grid."""
    channels = read_channels(path)  # raises if the file has no summary
    assert channels['/lattice/state'].count > 0
    rec = recorded_states(path)
    ticks = np.arange(rec['stamp'].size) * round(PERIOD * 1e9)
    assert np.array_equal(rec['stamp'], ticks)
    return rec


def _small_graph(ucm_graph, timeout: float):
    """The small scenario's graph, paused at tick 20 (the barrier has been cycling)."""
    graph = ucm_graph('ex1_homogeneous', set=SMALL_SET, duration=600.0, control_period=PERIOD,
                      timeout=timeout)  # fmt: skip
    graph.step(20)
    return graph


def test_controller_killed_mid_run(ucm_graph):
    graph = _small_graph(ucm_graph, WATCHDOG)
    kids = {pid: cmd for pid, cmd in graph.processes().items() if pid != graph.launcher.pid}
    controllers = [pid for pid, cmd in kids.items() if 'ucm_controllers.energy' in cmd]
    assert len(controllers) == 1, kids
    os.kill(controllers[0], signal.SIGKILL)  # no chance to clean up
    with pytest.raises(AssertionError, match='the run ended'):
        graph.step(5)  # the plant waits for the dead node's control: the watchdog ends it
    text = graph.output()
    assert graph.launcher.returncode == EXIT_WATCHDOG, text[-2000:]
    verdict = [line for line in text.splitlines() if line.startswith('ucm run: FAILED')]
    assert verdict, text[-2000:]
    # the dead node is named first by the launcher; the clock's verdict follows it
    assert 'controller (ucm_controllers.energy) was killed' in verdict[0] or (
        "participant 'energy'" in verdict[0]
    )
    assert 'at sim time t = ' in verdict[0]
    assert not any(alive(pid) for pid in kids)
    rec = _check_prefix_of_run(graph.recording)
    # Killed while paused at tick 20, every report of it in: the plant publishes state 21
    # and waits for its control, which never comes; the clock names the tick owed.
    t_fail = float(verdict[0].split('at sim time t = ')[1].split()[0])
    last = rec['stamp'][-1] * 1e-9
    assert t_fail - PERIOD - 1e-12 <= last <= t_fail + 1e-12, (last, verdict[0])


def test_sigint_stops_every_child_and_finalises(ucm_graph):
    graph = _small_graph(ucm_graph, 5.0)
    kids = [pid for pid in graph.pids() if pid != graph.launcher.pid]
    assert len(kids) == 4, graph.processes()  # recorder, plant, controller, clock
    assert graph.stop() == 130
    err = graph.output()
    assert 'interrupted (SIGINT)' in err
    assert not any(alive(pid) for pid in kids)
    out = graph.recording
    assert out.exists() and not out.with_name(out.name + '.part').exists()
    rec = _check_prefix_of_run(out)
    assert rec['stamp'].size == 21


def test_plant_with_invalid_parameter_exits_with_one_line(tmp_path):
    scenario = small_scenario()
    flat = scenario.to_ros_params()
    flat['integrator.rtol'] = 5.0  # allowed range 0..1
    params = tmp_path / 'bad.yaml'
    tree: dict = {}
    for key, value in flat.items():
        node = tree
        *head, last = key.split('.')
        for part in head:
            node = node.setdefault(part, {})
        node[last] = value
    params.write_text(yaml.safe_dump({'lattice': {'ros__parameters': tree}}))
    result = run_python(
        ['-m', 'ucm_plants.lattice', '--ros-args', '--params-file', str(params)], timeout=60
    )
    assert result.returncode == 2
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith('lattice: `integrator.rtol`')
    assert 'Traceback' not in result.stderr


def test_run_reports_which_node_failed_and_why(tmp_path):
    summary = run_graph(
        small_scenario(),
        mode='lockstep',
        out=tmp_path / 'bad.mcap',
        duration=1.0,
        control_period=PERIOD,
        node_overrides={'lattice': {'lattice.n': 0}},
        show_progress=False,
    )
    assert summary.exit_code == EXIT_NODE_FAILED
    assert summary.failed == 'plant'
    assert 'lattice.n' in summary.reason and 'exited with code 2' in summary.reason
    assert summary.out is None or read_channels(summary.out) is not None

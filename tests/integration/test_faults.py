"""Faults of a ROS run: a controller that dies, Ctrl-C, a plant with a bad parameter.

Issue 3 "Faults": the run ends non-zero and says which node and why; the MCAP is finalised
and holds what was received up to that point; no node process is left behind.
"""

from __future__ import annotations

import os
import signal

from graph_helpers import (
    PERIOD,
    alive,
    children_of,
    finish,
    recorded_states,
    run_python,
    small_scenario,
    start_launcher,
    wait_for_tick,
)
import numpy as np
import pytest
import yaml

from ucm_bringup.launch import EXIT_NODE_FAILED, EXIT_WATCHDOG, run_graph
from ucm_bringup.mcap_reader import read_channels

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


def test_controller_killed_mid_run(tmp_path):
    out = tmp_path / 'killed.mcap'
    proc = start_launcher(out, duration=600.0, timeout=WATCHDOG)
    try:
        wait_for_tick(proc, 20)
        controllers = [
            pid for pid, cmd in children_of(proc.pid).items() if 'ucm_controllers.energy' in cmd
        ]
        assert len(controllers) == 1, children_of(proc.pid)
        others = list(children_of(proc.pid))
        os.kill(controllers[0], signal.SIGKILL)  # no chance to clean up
        text = finish(proc, WATCHDOG + 60.0)  # the watchdog ends it (the limit: a safety net)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == EXIT_WATCHDOG, text[-2000:]
    verdict = [line for line in text.splitlines() if line.startswith('ucm run: FAILED')]
    assert verdict, text[-2000:]
    # the dead node is named first by the launcher; the clock's verdict follows it
    assert 'controller (ucm_controllers.energy) was killed' in verdict[0] or (
        "participant 'energy'" in verdict[0]
    )
    assert 'at sim time t = ' in verdict[0]
    assert not any(alive(pid) for pid in others)
    rec = _check_prefix_of_run(out)
    # The last recorded state is the tick the clock waited on, or the one before it: the
    # clock sends tick k+1 once state k is in (the controls trail by a tick), and when the
    # recorder holds control k but the plant does not (the controller died between the
    # deliveries of one control), the clock names the plant, owing tick k+1.
    t_fail = float(verdict[0].split('at sim time t = ')[1].split()[0])
    last = rec['stamp'][-1] * 1e-9
    assert t_fail - PERIOD - 1e-12 <= last <= t_fail + 1e-12, (last, verdict[0])


def test_sigint_stops_every_child_and_finalises(tmp_path):
    out = tmp_path / 'sigint.mcap'
    proc = start_launcher(out, duration=600.0, timeout=5.0)
    try:
        wait_for_tick(proc, 20)
        kids = children_of(proc.pid)
        assert len(kids) == 4, kids  # recorder, plant, controller, clock
        proc.send_signal(signal.SIGINT)
        err = finish(proc, 60.0)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err[-2000:]
    assert 'interrupted (SIGINT)' in err
    assert not any(alive(pid) for pid in kids)
    assert out.exists() and not out.with_name(out.name + '.part').exists()
    rec = _check_prefix_of_run(out)
    assert rec['stamp'].size > 1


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

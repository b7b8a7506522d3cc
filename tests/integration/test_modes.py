"""Realtime mode and the clock's services (pause, step, run-until) on live runs."""

from __future__ import annotations

import time

from graph_helpers import PERIOD, SMALL_SET, recorded_states, run_python, small_scenario
import numpy as np
import pytest

from ucm_bringup.launch import run_graph

pytestmark = pytest.mark.ros


def test_realtime_run_follows_wall_time_and_raises_energy(tmp_path):
    scenario = small_scenario()
    duration, rtf = 4.0, 2.0
    summary = run_graph(
        scenario, mode='realtime', out=tmp_path / 'rt.mcap', duration=duration,
        control_period=PERIOD, real_time_factor=rtf, show_progress=False,
    )  # fmt: skip
    assert summary.ok, (summary.failed, summary.reason)
    rec = recorded_states(summary.out)
    period_ns = round(PERIOD * 1e9)
    stamps = rec['stamp']
    assert stamps[0] == 0 and stamps[-1] == round(duration * 1e9)
    assert np.all(np.diff(stamps) > 0) and np.all(stamps % period_ns == 0)
    # sim time advanced at rtf x wall time: not faster (the run took >= duration / rtf)
    assert summary.wall_s >= duration / rtf
    # every applied effort is a control the controller sent for an earlier state
    sent = {int(s): c for s, c in zip(rec['control_stamp'], rec['control'], strict=True)}
    actuated = scenario.actuated
    for k in range(1, stamps.size):
        applied = rec['effort'][k, actuated]
        if np.any(applied):
            assert any(s < stamps[k] and np.array_equal(c, applied) for s, c in sent.items())
    # the energy controller pumps energy in (H0 = 36.27 J < H* = 50 J); it approaches H*
    # from below, but in realtime a late answer is held for more than one period, and a held
    # force can carry H past H* by the work of the periods it is held (4e-6 J for one, as
    # measured; a loaded host holds it for more): 1e-3 relative allows hundreds of periods
    h = [scenario.model.energy(q, v) for q, v in zip(rec['q'], rec['v'], strict=True)]
    assert h[-1] > h[0] + 1.0 and h[-1] < 50.0 * (1 + 1e-3)


def _ctl(graph, *args) -> str:
    """``python -m ucm_plants.clock_ctl ARGS`` on the graph's domain."""
    result = run_python(['-m', 'ucm_plants.clock_ctl', *args], timeout=60, env=graph.env)
    assert result.returncode == 0, result.stderr
    return result.stdout.strip()


def _paused_at(graph, tick: int, limit: float = 300.0) -> dict:
    """Poll the clock's state until it is paused at `tick` and the plant has published it
    (``done``: a step is granted only from a complete tick; the ticks, not a time, decide;
    `limit` is a safety net)."""
    deadline = time.monotonic() + limit
    while True:
        state = graph.clock_state()
        if state['state'] == 2 and state['tick'] == tick and state['done'] == tick:
            return state
        assert state['tick'] <= tick and time.monotonic() < deadline, (state, tick)
        time.sleep(0.2)


_SET_H_STAR = """
import sys
import rclpy
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
rclpy.init()
node = rclpy.create_node('set_h_star')
value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(sys.argv[1]))
request = SetParameters.Request(parameters=[Parameter(name='control.h_star', value=value)])
for target in ('/energy', '/lattice'):
    client = node.create_client(SetParameters, target + '/set_parameters')
    assert client.wait_for_service(timeout_sec=10)
    future = client.call_async(request)
    rclpy.spin_until_future_complete(node, future, timeout_sec=10)
    assert future.result().results[0].successful, future.result().results[0].reason
print('ok')
"""


def test_pause_step_live_gain_and_run_until(ucm_graph):
    graph = ucm_graph('ex1_homogeneous', set=SMALL_SET, duration=600.0, control_period=PERIOD,
                      timeout=30.0)  # fmt: skip
    graph.step(20)
    _ctl(graph, 'resume')
    paused = _ctl(graph, 'pause')  # a running run pauses where its grant ends
    tick = int(paused.split()[-1])
    _paused_at(graph, tick)
    assert _ctl(graph, 'step').endswith(f'tick {tick + 1}')
    assert _ctl(graph, 'step').endswith(f'tick {tick + 2}')
    # StepSimulation-like: N ticks, then paused again (GetSimulationState: 2 = paused)
    _ctl(graph, 'step', '5')
    _paused_at(graph, tick + 7)
    tick += 5
    # a live gain while paused: H* 50 -> 55 J on the controller (and the plant's target)
    result = run_python(['-c', _SET_H_STAR, '55.0'], timeout=60, env=graph.env)
    assert result.returncode == 0, result.stderr
    changed_at = (tick + 2) * round(PERIOD * 1e9)
    target = round((tick + 2) * PERIOD + 4.0, 2)  # four more seconds of sim time
    _ctl(graph, 'until', str(target))
    _paused_at(graph, round(target / PERIOD))
    assert graph.stop() == 130
    out = graph.recording
    rec = recorded_states(out)
    assert rec['stamp'][-1] == round(target * 1e9)
    assert np.array_equal(rec['stamp'], np.arange(rec['stamp'].size) * round(PERIOD * 1e9))
    scenario = small_scenario()
    h_end = scenario.model.energy(rec['q'][-1], rec['v'][-1])
    assert abs(h_end - 55.0) < 1e-3 * 55.0  # the new target is reached
    # (energy is a best-effort diagnostic: compare what was recorded, not every tick)
    before = [v['target'] for stamp, v in rec['energy'] if stamp <= changed_at]
    after = [v['target'] for stamp, v in rec['energy'] if stamp > changed_at + 10**9]
    assert before and set(before) == {50.0}
    assert after and set(after) == {55.0}

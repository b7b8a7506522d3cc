"""Realtime mode and the clock's services (pause, step, run-until) on live runs."""

from __future__ import annotations

import signal
import time

from graph_helpers import (
    PERIOD,
    recorded_states,
    run_python,
    small_scenario,
    start_launcher,
    wait_for_line,
)
import numpy as np
import pytest

from ucm_bringup.launch import run_graph

pytestmark = pytest.mark.ros


def test_realtime_run_follows_wall_time_and_raises_energy(tmp_path):
    scenario = small_scenario()
    duration, rtf = 2.0, 2.0
    summary = run_graph(
        scenario, 'realtime', out=tmp_path / 'rt.mcap', duration=duration,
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
    # the energy controller pumps energy in (H0 = 36.27 J < H* = 50 J)
    h = [scenario.model.energy(q, v) for q, v in zip(rec['q'], rec['v'], strict=True)]
    assert h[-1] > h[0] + 1.0 and h[-1] < 50.0 + 1e-6


def _ctl(*args) -> str:
    result = run_python(['-m', 'ucm_plants.clock_ctl', *args], timeout=30)
    assert result.returncode == 0, result.stderr
    return result.stdout.strip()


def test_pause_step_and_run_until(tmp_path):
    out = tmp_path / 'ctl.mcap'
    proc = start_launcher(out, duration=600.0, timeout=30.0)
    seen: list[str] = []
    try:
        wait_for_line(proc, '[ucm] t = ', 90.0, seen)
        paused = _ctl('pause')
        tick = int(paused.split()[-1])
        time.sleep(0.5)
        assert _ctl('step').endswith(f'tick {tick + 1}')
        assert _ctl('step').endswith(f'tick {tick + 2}')
        target = round((tick + 2) * PERIOD + 1.0, 2)  # one more second of sim time
        _ctl('until', str(target))
        time.sleep(6.0)  # 100 ticks take well under that; then it stays paused
        proc.send_signal(signal.SIGINT)
        proc.communicate(timeout=40)
    finally:
        if proc.poll() is None:
            proc.kill()
    rec = recorded_states(out)
    assert rec['stamp'][-1] == round(target * 1e9)
    assert np.array_equal(rec['stamp'], np.arange(rec['stamp'].size) * round(PERIOD * 1e9))

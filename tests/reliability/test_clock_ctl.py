"""Issue 23, item 13: ``clock_ctl`` after a reset says where the run is and steps it.

The issue's probe: after ``clock_ctl reset`` the clock answered ``paused at tick -1`` (and
``resumed``/``stepped`` likewise), and ``clock_ctl step 5`` did nothing: the clock, stopped
at t = 0, started only on ``resume`` or a single ``step``. Now the answers say ``before
tick 0`` and ``step N`` publishes tick 0 and then N ticks, as it does from a pause; a
clock stopped by a reset for longer than ``--timeout`` is alive (the launcher watches its
lines) and no participant is blamed.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest
from reliability_helpers import PERIOD, cli_env, finish, small_run_args, start_ucm
from run_watch import ClockWatch

pytestmark = [pytest.mark.reliability, pytest.mark.ros]


def clock_ctl(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'ucm_plants.clock_ctl', *args],
                          capture_output=True, text=True, timeout=120, env=cli_env())  # fmt: skip


def wait_for_state(watch: ClockWatch, state: int, tick: int, limit: float = 120.0) -> dict:
    """Poll the clock's ``~/get_state`` until it reports `state` at `tick` (a safety net
    `limit` [s], not a speed)."""
    deadline = time.monotonic() + limit
    while True:
        answer = watch.state()
        if answer['state'] == state and answer['tick'] == tick:
            return answer
        assert time.monotonic() < deadline, answer
        time.sleep(0.05)


def test_after_a_reset_the_answers_name_no_tick_minus_1_and_step_n_steps(tmp_path):
    proc = start_ucm(*small_run_args(tmp_path / 'run.mcap', 300.0, '--timeout', '1'))
    try:
        with ClockWatch(PERIOD) as watch:
            watch.wait_for_tick(5, proc)
            watch.hold_at(50)
            reset = clock_ctl('reset')
            assert reset.returncode == 0, reset.stderr
            wait_for_state(watch, 0, 0)  # stopped at t = 0
            time.sleep(2.0)  # the stimulus: stopped for twice --timeout, the run goes on
            paused = clock_ctl('pause')
            stepping = clock_ctl('step', '5')
            stepped = wait_for_state(watch, 2, 5)  # tick 0, then 5 ticks, paused
            resumed = clock_ctl('resume')
        proc.send_signal(signal.SIGINT)  # the run is over for this test
        err = finish(proc, 120, [])
    finally:
        if proc.poll() is None:
            proc.kill()
    assert (paused.returncode, paused.stdout.strip()) == (0, 'paused before tick 0')
    assert (stepping.returncode, stepping.stdout.strip()) == (0, 'stepping 5 ticks')
    assert (resumed.returncode, resumed.stdout.strip()) == (0, 'resumed at tick 5')
    assert stepped['t'] == pytest.approx(5 * PERIOD)
    assert proc.returncode == 130, err[-2000:]

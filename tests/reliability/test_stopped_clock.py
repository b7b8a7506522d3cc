"""Issue 23, item 9: a stopped sim clock ends the run, naming the clock.

The issue's probe: SIGSTOP of the sim clock hung a lockstep run for as long as the clock
stayed stopped (the clock is the watchdog of the others, nobody watched it); after SIGCONT
the clock blamed the recorder for the time it had itself been stopped (``participant
'recorder' (/ucm/record/latest) silent for 102.2 s``). Now the launcher watches the clock's
lines (at least one per quarter of ``--timeout``, paused too) and the clock does not count
time in which it did not run.
"""

from __future__ import annotations

import math
import os
import re
import signal
import time

import pytest
from reliability_helpers import (
    PERIOD,
    assert_same_run,
    child_pids,
    every_tick,
    finish,
    reference,
    small_run_args,
    start_ucm,
)
from run_watch import ClockWatch

from ucm_bringup import analysis

pytestmark = [pytest.mark.reliability, pytest.mark.ros]

HELD = 50  # the tick a run is held at before its clock is stopped
#: ticks a run must go on after a stop of twice its timeout, to show it was not ended
GOES_ON = 300


def _reference_for(rec, tmp_path):
    """The solo run at least as long as `rec` (whole seconds)."""
    return reference(float(math.ceil(rec.t[-1]) + 1), tmp_path)


def test_a_stopped_clock_ends_the_run_naming_the_clock(tmp_path):
    """Held at tick 50, then SIGSTOP of the clock: exit 3 with the clock's pid in one line;
    the recording is finalised and equals the solo run up to tick 50; no process left."""
    out = tmp_path / 'run.mcap'
    proc = start_ucm(*small_run_args(out, 300.0, '--timeout', '2', '--start-paused'))
    try:
        with ClockWatch(PERIOD, proc=proc) as watch:
            watch.run_until(HELD)
        (clock,) = child_pids(proc.pid, 'ucm_plants.sim_clock')
        os.kill(clock, signal.SIGSTOP)
        err = finish(proc, 120, [])  # the watchdog's verdict ends it (a safety net only)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 3, err[-2000:]
    verdict = [line for line in err.splitlines() if line.startswith('ucm: ')]
    assert len(verdict) == 1, err[-2000:]
    assert re.fullmatch(
        rf'ucm: run failed \(clock\): the sim clock \(pid {clock}\) made no progress for '
        r'[0-9.]+ s \(stopped\?\)',
        verdict[0],
    ), verdict
    assert 'Traceback' not in err and 'silent for' not in err
    with pytest.raises(ProcessLookupError):  # stopped, then ended by the launcher
        os.kill(clock, 0)
    rec = analysis.load_recording(out)
    assert rec.t[-1] == pytest.approx(HELD * PERIOD)
    assert_same_run(rec, _reference_for(rec, tmp_path), prefix=True)
    every_tick(rec)


def _stop_and_continue(proc, pid: int, timeout: float) -> str:
    """SIGSTOP `pid` once the run is at tick 20, SIGCONT after twice `timeout`, wait until
    the run went `GOES_ON` ticks further, then SIGINT; everything `proc` wrote."""
    try:
        with ClockWatch(PERIOD, proc=proc) as watch:
            seen = watch.wait_for_tick(20, proc)
            os.kill(pid, signal.SIGSTOP)
            time.sleep(2 * timeout)  # the stimulus: a stop of twice the timeout (not a speed)
            os.kill(pid, signal.SIGCONT)
            watch.wait_for_tick(seen + GOES_ON, proc)  # AssertionError if the run ended
        proc.send_signal(signal.SIGINT)
        return finish(proc, 120, [])
    finally:
        if proc.poll() is None:
            os.kill(pid, signal.SIGCONT)
            proc.kill()


def test_a_clock_stopped_longer_than_the_timeout_blames_nobody_once_continued(tmp_path):
    """``--single-process`` (the clock watches itself) with the whole process stopped for
    twice ``--timeout`` (Ctrl-Z, then fg): the run goes on, and equals the solo run; the
    clock blamed the recorder for its own stop before."""
    out = tmp_path / 'run.mcap'
    proc = start_ucm(*small_run_args(out, 300.0, '--timeout', '1', '--single-process'))
    err = _stop_and_continue(proc, proc.pid, 1.0)
    assert proc.returncode == 130, err[-2000:]
    assert 'silent for' not in err and 'FAILED' not in err
    rec = analysis.load_recording(out)
    assert_same_run(rec, _reference_for(rec, tmp_path), prefix=True)
    every_tick(rec, interrupted=True)


def test_a_launcher_stopped_longer_than_the_timeout_goes_on(tmp_path):
    """Ctrl-Z of ``ucm run`` stops the launcher only (its nodes have process groups of their
    own and keep ticking): after fg it finds the clock's lines waiting in the pipe, and the
    time it was stopped itself is no silence of the clock."""
    out = tmp_path / 'run.mcap'
    proc = start_ucm(*small_run_args(out, 300.0, '--timeout', '1'))
    err = _stop_and_continue(proc, proc.pid, 1.0)
    assert proc.returncode == 130, err[-2000:]
    assert 'made no progress' not in err and 'FAILED' not in err
    rec = analysis.load_recording(out)
    assert_same_run(rec, _reference_for(rec, tmp_path), prefix=True)
    every_tick(rec, interrupted=True)

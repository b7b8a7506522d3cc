"""Issue 23, items 10 and 13: SIGINT and SIGTERM stop every command at once, in one line.

The issue's probes: ``ucm replay F --wait-for-subscribers`` with no subscriber ignored SIGINT
and SIGTERM (it waited its 30 s, then replayed everything) and an interrupted replay exited
0; ``ucm run --single-process`` ran on to the end of the run after Ctrl-C (37 s, to t = 285 s
of 300) and SIGTERM killed it with a 0-byte ``.part``; a Ctrl-C of a beam run printed
``[FATAL] ... Exception in 'subscriptions' callback`` and a stack from the plant and the
clock. Exit code 130 for both signals, as docs/ros_graph.md gives for ``ucm run``.
"""

from __future__ import annotations

import re
import signal

import pytest
from reliability_helpers import (
    PERIOD,
    SMALL,
    assert_same_run,
    every_tick,
    finish,
    reference,
    small_run_args,
    start_ucm,
)
from run_watch import ClockWatch, lines_of

from ucm_bringup import analysis
from ucm_bringup.embedded import run_embedded
from ucm_bringup.mcap_reader import read_channels
from ucm_dynamics import scenarios

pytestmark = [pytest.mark.reliability, pytest.mark.ros]

STACK = ('[FATAL]', 'Error occurred at', 'Traceback', 'File "')
#: ticks a run may go on after a signal: the grant already out (a window, 50) and the ticks
#: the test's /clock subscriber had not seen yet; the run went on to its end before
AFTER_SIGNAL = 500


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_a_single_process_run_stops_on_a_signal_and_finalises(tmp_path, sig):
    """Signalled at a tick of a 300 s run: exit 130 and one line naming the signal and the
    last recorded tick; the recording is finalised, ends within a window of that tick and
    equals the solo run up to there."""
    out = tmp_path / 'run.mcap'
    proc = start_ucm(*small_run_args(out, 300.0, '--single-process'))
    try:
        with ClockWatch(PERIOD) as watch:
            seen = watch.wait_for_tick(50, proc)
            proc.send_signal(sig)
        err = finish(proc, 120, [])
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err[-2000:]
    assert not any(s in err for s in STACK), err[-3000:]
    verdict = [line for line in err.splitlines() if line.startswith('ucm: ')]
    name = signal.Signals(sig).name
    assert len(verdict) == 1, err[-2000:]
    found = re.fullmatch(
        rf'ucm: run failed: interrupted \({name}\), last recorded tick at sim time t = (\S+) s',
        verdict[0],
    )
    assert found, verdict
    rec = analysis.load_recording(out)
    assert float(found.group(1)) == pytest.approx(rec.t[-1], abs=PERIOD / 2)
    assert seen * PERIOD <= rec.t[-1] + PERIOD / 2
    assert rec.t[-1] < (seen + AFTER_SIGNAL) * PERIOD, (seen, rec.t[-1])
    assert sorted(p.name for p in tmp_path.iterdir()) == ['run.mcap']
    assert_same_run(rec, reference(rec.t[-1] + PERIOD, tmp_path), prefix=True)
    every_tick(rec, interrupted=True)


def test_ctrl_c_of_a_beam_run_says_one_line_and_no_stack(tmp_path):
    """The beam integrates for most of a tick, so the signal lands inside the plant's
    callback (and the clock's): no ``[FATAL]`` line, no stack, exit 130, file finalised."""
    out = tmp_path / 'beam.mcap'
    period = 0.0005
    proc = start_ucm('run', 'beam_ctrl_ex3_circle_stabilised', '--out', out, '--duration',
                     '0.05', '--control-period', period)  # fmt: skip
    try:
        with ClockWatch(period) as watch:
            watch.wait_for_tick(3, proc)
        proc.send_signal(signal.SIGINT)
        err = finish(proc, 120, [])
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err[-2000:]
    assert not any(s in err for s in STACK), err[-3000:]
    verdict = [line for line in err.splitlines() if line.startswith('ucm: ')]
    assert len(verdict) == 1 and verdict[0].startswith(
        'ucm: run failed: interrupted (SIGINT), last recorded tick at sim time t = '
    ), err[-2000:]
    rec = analysis.load_recording(out)
    assert rec.t[0] == 0.0  # finalised (the grant runs ahead of the ticks done: 50 ticks)


@pytest.fixture(scope='module')
def recording(tmp_path_factory):
    """A 2 s embedded recording of the small scenario and its number of messages to replay
    (all but /tf: no replay can publish it, `ucm_bringup.replay`)."""
    sc = scenarios.load('ex1_homogeneous', {**SMALL, 'run.duration': 2.0})
    path = run_embedded(sc, tmp_path_factory.mktemp('replay') / 'run.mcap')
    channels = read_channels(path)
    return path, sum(info.count for topic, info in channels.items() if topic != '/tf')


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_replay_waiting_for_subscribers_stops_on_a_signal(recording, sig):
    """No subscriber, so the replay waits (up to 30 s): the signal ends it there, exit 130,
    nothing published."""
    recording, total = recording
    proc = start_ucm('replay', recording, '--wait-for-subscribers')
    try:
        lines_of(proc, 'stdout').wait_for(r'waiting for a subscriber of every topic', 60)
        proc.send_signal(sig)
        err = finish(proc, 60, [])
    finally:
        if proc.poll() is None:
            proc.kill()
    out = lines_of(proc, 'stdout').text()
    name = signal.Signals(sig).name
    assert proc.returncode == 130, (out, err)
    assert err.strip().splitlines() == [
        f'ucm replay: interrupted ({name}) after 0 of {total} messages of {recording}'
    ], err
    assert 'published' not in out and 'replaying anyway' not in out


def test_an_interrupted_replay_exits_130_saying_how_far_it_got(recording):
    """Paced at 0.01 (200 s of wall time for 2 s): SIGINT once ``/clock`` reached tick 2."""
    recording, total = recording
    proc = start_ucm('replay', recording, '--rate', '0.01')
    try:
        with ClockWatch(PERIOD) as watch:
            watch.wait_for_tick(2, proc)
        proc.send_signal(signal.SIGINT)
        err = finish(proc, 60, [])
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err
    (line,) = err.strip().splitlines()
    found = re.fullmatch(
        rf'ucm replay: interrupted \(SIGINT\) after (\d+) of {total} messages of {recording}',
        line,
    )
    assert found and 0 < int(found.group(1)) < total, line

"""Issue 11, item 1: runs that cannot corrupt each other.

Probe of the issue: two ``ucm run`` started 2 s apart on one domain both exited 0 with mixed
recordings (2 213 states for 2 001 ticks), and a stranger publishing well-formed efforts on
/lattice/control steered the plant. Now each run takes a free domain, a run on a domain in
use is refused before it starts, and every node refuses messages of another run.
"""

from __future__ import annotations

import contextlib
import math
import re
import time

import numpy as np
import pytest
from reliability_helpers import (
    PERIOD,
    assert_same_run,
    cli_env,
    every_tick,
    finish,
    read_until,
    reference,
    rogue_node,
    small_run_args,
    start_ucm,
    wait_for_tick,
    wait_matched,
)
from rosgraph_msgs.msg import Clock
from run_watch import ClockWatch
from sensor_msgs.msg import JointState

from ucm_bringup import analysis
from ucm_msgs_py import codecs, qos, topics

pytestmark = [pytest.mark.reliability, pytest.mark.ros]

DOMAIN = r'ROS_DOMAIN_ID=(\d+) \(([^;]*);'


def test_two_default_runs_at_once_equal_the_embedded_run_bit_for_bit(tmp_path, ros_domain_id):
    """No ROS_DOMAIN_ID set: each run takes its own free domain, so two at once (both
    started paused, resumed together once both are up) both equal the solo reference,
    every topic every tick."""
    duration = 3.0
    env = cli_env(domain=False)
    outs = [tmp_path / 'a.mcap', tmp_path / 'b.mcap']
    procs, seen, domains, watches = [], [[], []], [], []
    with contextlib.ExitStack() as stack:
        for k, out in enumerate(outs):
            procs.append(start_ucm(*small_run_args(out, duration, '--start-paused'), env=env))
            found = read_until(procs[k], DOMAIN, 60, seen[k])
            domains.append(int(found.group(1)))
            assert 'free, chosen' in found.group(2)
            watches.append(stack.enter_context(ClockWatch(PERIOD, domain=domains[k])))
            watches[k].wait_until_paused()
        for watch in watches:
            watch.resume()
    errs = [finish(p, 240, s) for p, s in zip(procs, seen, strict=True)]
    for proc, err in zip(procs, errs, strict=True):
        assert proc.returncode == 0, err[-2000:]
    assert domains[0] != domains[1] and ros_domain_id not in domains, domains
    ref = reference(duration, tmp_path)
    run_ids = set()
    for out in outs:
        rec = analysis.load_recording(out)
        assert_same_run(rec, ref)
        every_tick(rec)
        run_ids.add(rec.metadata['ucm_run']['run_id'])
    assert len(run_ids) == 2


def test_a_run_on_a_domain_in_use_is_refused_before_it_starts(tmp_path, ros_domain_id):
    """ROS_DOMAIN_ID forced to one that a run is using: the second run says so in one line
    and exits 2 without starting a node or writing a file; the first equals the reference."""
    duration = 10.0
    first = start_ucm(*small_run_args(tmp_path / 'first.mcap', duration, '--start-paused'))
    seen: list[str] = []
    found = read_until(first, DOMAIN, 60, seen)
    assert int(found.group(1)) == ros_domain_id and 'from ROS_DOMAIN_ID' in found.group(2)
    with ClockWatch(PERIOD) as watch:
        watch.wait_until_paused()  # the first run waits (started paused) while the second tries
        second_out = tmp_path / 'second.mcap'
        second = start_ucm(*small_run_args(second_out, duration))
        err2 = finish(second, 60, [])
        watch.resume()
    assert second.returncode == 2, err2
    lines = err2.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('ucm: error:'), err2
    assert f'`ROS_DOMAIN_ID`={ros_domain_id} is in use by another ucm run' in lines[0]
    assert not any(tmp_path.glob('second*'))
    err1 = finish(first, 240, seen)
    assert first.returncode == 0, err1[-2000:]
    rec = analysis.load_recording(tmp_path / 'first.mcap')
    assert_same_run(rec, reference(duration, tmp_path))


def _stranger_run(tmp_path, publish) -> tuple[int, str]:
    """A long lockstep run on the session's domain; `publish(node, run)` acts as a stranger
    once the run (its process) is cycling; returns the run's exit code and stderr."""
    # the stranger, not the watchdog, must end the run: 10 s, since a loaded host (the CI's
    # two workers beside the run's five processes) can hold a node for seconds
    proc = start_ucm(*small_run_args(tmp_path / 'run.mcap', 3000.0, '--timeout', '10'))
    seen: list[str] = []
    try:
        wait_for_tick(proc, 20, 120, seen)
        with rogue_node() as node:
            try:
                publish(node, proc)
            except AssertionError as exc:  # say whether the run was still there to match
                state = 'running' if proc.poll() is None else f'exited {proc.returncode}'
                raise AssertionError(f'{exc}; the run: {state}; {seen[-5:]}') from None
            err = finish(proc, 60, seen)
    finally:
        if proc.poll() is None:
            proc.kill()
    return proc.returncode, err


def _verdict(err: str) -> str:
    lines = [line for line in err.splitlines() if line.startswith('ucm: run failed')]
    assert lines, err[-3000:]
    return lines[0]


def test_a_stranger_on_the_control_topic_stops_the_run_and_is_never_applied(tmp_path):
    """Well-formed efforts from a node of no run: refused by name, never integrated."""

    def publish(node, run):
        pub = node.create_publisher(
            JointState, topics.control_topic('lattice'), qos.LOCKSTEP_CONTROL_QOS
        )
        wait_matched(pub, 2)  # the plant and the recorder
        for k in range(20):
            pub.publish(codecs.control_msg(['m8', 'm9'], [400.0, -400.0], k * 10_000_000))
            time.sleep(0.05)

    code, err = _stranger_run(tmp_path, publish)
    verdict = _verdict(err)
    assert code == 1, err[-2000:]
    assert '/lattice/control' in verdict and 'a message of another run' in verdict, verdict
    assert "`header.frame_id` is ''" in verdict
    rec = analysis.load_recording(tmp_path / 'run.mcap')
    assert_same_run(rec, reference(rec.t[-1] + PERIOD, tmp_path), prefix=True)
    assert np.max(np.abs(rec.control)) < 400.0  # the stranger's effort is nowhere
    assert '"/lattice/control"' in rec.metadata['ucm_recorder_counts']['foreign']


def test_a_second_clock_is_detected_by_the_plant(tmp_path):
    """A second /clock publisher (another run's clock, a replay): the plant names it."""

    def publish(node, run):
        pub = node.create_publisher(Clock, topics.CLOCK, qos.LOCKSTEP_CLOCK_QOS)
        # the plant counts /clock publishers in the graph at every grant: it may end the run
        # on seeing this one before the match completes here (the CI failure of two rounds)
        wait_matched(pub, 1, over=lambda: run.poll() is not None)
        for k in range(20):
            pub.publish(codecs.clock_msg(123_456_789 + k))
            time.sleep(0.05)

    code, err = _stranger_run(tmp_path, publish)
    verdict = _verdict(err)
    assert code == 1, err[-2000:]
    # the stranger's tick (off the grid) refused, or, lockstep, the run's next grant once
    # the plant sees the second publisher (it counts them at every grant)
    assert '(plant)' in verdict and '/clock: ' in verdict, verdict
    assert re.search(r'[2-9] publishers of /clock', verdict), verdict
    rec = analysis.load_recording(tmp_path / 'run.mcap')
    assert_same_run(rec, reference(rec.t[-1] + PERIOD, tmp_path), prefix=True)
    assert not math.isnan(rec.q[-1, 0])

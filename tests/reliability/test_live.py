"""Issue 26, item 4: watch a run live (``--live [PORT]``, docs/live.md).

A lockstep run started paused serves its topics over the Foxglove WebSocket protocol; three
viewers connect before tick 0: one stays to the end, one leaves at tick 100, one subscribes
and then never reads (a slow viewer). What the first receives is the recording, message for
message, and the recording equals, bit for bit (run ids aside), a run without ``--live``.
A port already taken is refused in one line before anything starts; ``ucm replay --live``
serves what it replays. Ports are picked free by the test.
"""

from __future__ import annotations

import socket
import time

from live_viewer import Viewer, free_port
import numpy as np
import pytest
from rclpy.serialization import deserialize_message
from reliability_helpers import (
    PERIOD,
    SMALL,
    finish,
    one_line_error,
    read_until,
    small_run_args,
    start_ucm,
    ucm,
)
from run_watch import ClockWatch
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

from ucm_bringup import analysis, replay
from ucm_bringup.embedded import run_embedded
from ucm_bringup.mcap_reader import iter_raw, read_channels, read_metadata
from ucm_dynamics import scenarios

pytestmark = [pytest.mark.reliability, pytest.mark.ros]

DURATION = 3.0
STATE, MARKERS = '/lattice/state', '/lattice/markers'
DOMAIN = r'ROS_DOMAIN_ID=(\d+) '
LEAVE_AT = 100  # the tick at which the second viewer disconnects


def payloads(path) -> dict[str, list[tuple[int, bytes]]]:
    """Every message of a recording by topic, in the file's order: (log time, CDR bytes
    with the run id masked). The order across topics is the order of arrival at the
    recorder, which no run fixes; within a topic, lockstep fixes everything."""
    run_id = read_metadata(path)['ucm_run']['run_id'].encode()
    out: dict[str, list[tuple[int, bytes]]] = {}
    for topic, _type, log, _pub, data in iter_raw(path):
        out.setdefault(topic, []).append((log, data.replace(run_id, b'ucm-' + b'x' * 12)))
    return out


@pytest.fixture(scope='module')
def live_run(tmp_path_factory):
    """(recording, viewers) of a lockstep run with ``--live``, and a run without it."""
    tmp = tmp_path_factory.mktemp('live')
    port = free_port()
    out = tmp / 'live.mcap'
    proc = start_ucm(*small_run_args(out, DURATION, '--start-paused', '--live', str(port)))
    seen: list[str] = []
    domain = int(read_until(proc, DOMAIN, 120, seen).group(1))
    stays = Viewer(port, [STATE, MARKERS], proc)
    leaves = Viewer(port, [STATE, MARKERS], proc)
    slow = Viewer(port, [STATE, '/lattice/control', '/clock'], proc, reads=False)
    with ClockWatch(PERIOD, domain=domain, proc=proc) as watch:
        watch.wait_until_paused()
        # a channel is advertised at its first message: the run goes on tick by tick until
        # both viewers have received a state (they are subscribed), then to LEAVE_AT
        tick = 0
        while not (stays.received(STATE) and leaves.received(STATE)):
            tick += 1
            assert tick < LEAVE_AT, (
                'the viewers received no state',
                [(v.error, v._thread.is_alive(), v._topic_of, v.ops[1:],
                  {t: len(m) for t, m in v.messages.items()}, v.closed)
                 for v in (stays, leaves)],
            )  # fmt: skip
            watch.run_until(tick)
        watch.run_until(LEAVE_AT)
        leaves.close()
        watch.resume()
    err = finish(proc, 600, seen)
    assert proc.returncode == 0, err[-3000:]
    stays.wait_closed()
    plain = tmp / 'plain.mcap'
    done = ucm(*small_run_args(plain, DURATION))
    assert done.returncode == 0, done.stderr[-3000:]
    return out, plain, {'stays': stays, 'leaves': leaves, 'slow': slow}, err


def test_the_viewer_receives_the_recorded_states_and_markers(live_run):
    """Every state and marker array the viewer decodes equals the recording's at its log
    time; it receives the states without a gap from its subscription to the end."""
    out, _, viewers, err = live_run
    assert '[ucm] live: Foxglove, Open connection, ws://127.0.0.1:' in err
    viewer = viewers['stays']
    assert viewer.server_info['name'].startswith('ucm ucm-')
    assert viewer.advertised[STATE]['encoding'] == 'cdr'
    assert viewer.advertised[STATE]['schemaEncoding'] == 'ros2msg'
    assert viewer.advertised[STATE]['schemaName'] == 'sensor_msgs/msg/JointState'
    recorded = {topic: {} for topic in (STATE, MARKERS)}
    for topic, _type, log, _pub, data in iter_raw(out, [STATE, MARKERS]):
        recorded[topic][log] = data
    rec = analysis.load_recording(out)
    period_ns = round(PERIOD * 1e9)
    states = viewer.messages[STATE]
    ticks = [log // period_ns for log, _ in states]
    assert ticks == list(range(ticks[0], rec.t.size)), 'states missing or out of order'
    assert ticks[0] < LEAVE_AT
    for log, data in states:
        msg = deserialize_message(data, JointState)
        k = log // period_ns
        assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == log
        assert np.array_equal(msg.position, rec.q[k]) and np.array_equal(msg.velocity, rec.v[k])
        assert np.array_equal(msg.effort, rec.effort[k])
        assert data == recorded[STATE][log]
    markers = viewer.messages[MARKERS]
    assert markers, ('no marker array reached the viewer', viewer.ops, err[-3000:])
    for log, data in markers:
        got = deserialize_message(data, MarkerArray)
        assert got == deserialize_message(recorded[MARKERS][log], MarkerArray)
        assert len(got.markers) > 0


def test_a_live_run_with_viewers_that_leave_or_lag_records_what_a_plain_run_does(live_run):
    """With a viewer that stayed, one that left at tick 100 and one that never read, the
    recording holds the same messages, bit for bit, as the run without ``--live``."""
    out, plain, viewers, _ = live_run
    left = viewers['leaves'].messages[STATE]
    assert left and left[-1][0] < DURATION * 1e9  # it left mid-run
    # it stopped reading once subscribed (its topics come from tick 0 on)
    assert len(viewers['slow'].messages[STATE]) < LEAVE_AT
    live, reference = payloads(out), payloads(plain)
    assert {t: len(m) for t, m in live.items()} == {t: len(m) for t, m in reference.items()}
    assert live == reference


def test_a_taken_port_is_refused_in_one_line_before_anything_starts(tmp_path):
    out = tmp_path / 'taken.mcap'
    with socket.socket() as holder:
        holder.bind(('127.0.0.1', 0))
        holder.listen()
        port = holder.getsockname()[1]
        for mode in ('lockstep', 'embedded'):
            done = ucm(*small_run_args(out, 1.0, '--mode', mode, '--live', str(port)))
            one_line_error(done, f'`--live` 127.0.0.1:{port} cannot be served')
            assert not out.exists() and not list(tmp_path.iterdir())
        recording = run_embedded(scenarios.load('ex1_homogeneous', SMALL), tmp_path / 'r.mcap')
        done = ucm('replay', recording, '--live', str(port))
        assert done.returncode == 2, done.stderr
        assert done.stderr.strip() == (
            f'ucm replay: `--live` 127.0.0.1:{port} cannot be served (Address already in '
            'use): choose another port (`--live PORT`)'
        )
    done = ucm(*small_run_args(out, 1.0, '--live', 'http'))
    one_line_error(done, "`--live` must be PORT or HOST:PORT with PORT 1 .. 65535, got 'http'")


def test_an_embedded_run_with_live_records_what_one_without_does(tmp_path):
    sc = scenarios.load('ex1_homogeneous', {**SMALL, 'run.duration': 1.0})
    with_live = run_embedded(sc, tmp_path / 'live.mcap', live=str(free_port()))
    without = run_embedded(sc, tmp_path / 'plain.mcap')
    assert payloads(with_live) == payloads(without)


def test_replay_serves_what_it_publishes(tmp_path):
    """`replay.replay` with a `LiveTee` a viewer subscribed to before the first message:
    the viewer receives every replayed state and marker array, as recorded."""
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    sc = scenarios.load('ex1_homogeneous', {**SMALL, 'run.duration': 1.0})
    path = run_embedded(sc, tmp_path / 'run.mcap')
    channels = read_channels(path)
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)  # the Replayer's context
    node = replay.Replayer(channels, None)
    port = free_port()
    try:
        with replay.serve_live(str(port), node, channels) as live:
            viewer = Viewer(port, [STATE, MARKERS])
            deadline = time.monotonic() + 60  # a safety net: subscribing takes ms
            while not all(live._channels[t].has_sinks() for t in (STATE, MARKERS)):
                assert time.monotonic() < deadline, 'the viewer did not subscribe'
                time.sleep(0.02)
            count = replay.replay(node, str(path), 0.0, [], live)
            replayed = node.publishers_by_topic  # the recording's /tf is not replayed
            assert count == sum(info.count for t, info in channels.items() if t in replayed)
            expected = {STATE: [], MARKERS: []}
            for topic, _type, log, _pub, data in iter_raw(path, [STATE, MARKERS]):
                expected[topic].append((log, data))
            viewer.wait_for(STATE, len(expected[STATE]))
            viewer.wait_for(MARKERS, len(expected[MARKERS]))
        assert viewer.messages == expected
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def test_a_port_taken_after_the_check_fails_the_run_at_the_recorder_with_no_file(tmp_path):
    """The CLI checks the port, the recorder binds it: a program that takes it in between
    fails the run in one line naming the recorder and the port, and no recording exists."""
    from ucm_bringup.launch import RECORDER_NODE, run_graph

    sc = scenarios.load('ex1_homogeneous', {**SMALL, 'run.duration': 0.5})
    out = tmp_path / 'run.mcap'
    with socket.socket() as holder:
        holder.bind(('127.0.0.1', 0))
        holder.listen()
        port = holder.getsockname()[1]
        address = f'127.0.0.1:{port}'
        summary = run_graph(sc, mode='lockstep', out=out, show_progress=False,
                            node_overrides={RECORDER_NODE: {'live': address}})  # fmt: skip
    assert not summary.ok and summary.failed == 'recorder', (summary.failed, summary.reason)
    assert f'`--live` {address} cannot be served (Address already in use)' in summary.reason
    assert summary.out is None and summary.partial is None
    assert list(tmp_path.iterdir()) == []

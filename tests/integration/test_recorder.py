"""Recorder node against a real publisher node, in separate processes, on an isolated domain.

The publisher plays a lockstep plant: per tick k it publishes /clock, /lattice/state,
/lattice/control and /gyros/state stamped t_k = k dt, with values that are a known function
of k. The recorder must write every message of the reliable topics exactly once, decimate
/gyros/state to the first message of each record period, and finalise the file on the stop
service and on SIGTERM.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from ucm_bringup.mcap_reader import read_channels, read_metadata, read_run
from ucm_bringup.mcap_writer import RunWriter
from ucm_msgs_py import codecs

pytestmark = pytest.mark.ros

PY = sys.executable
DT_NS = 1_000_000  # tick period of the publisher [ns]
PERIOD_S = 0.01  # record period of /gyros/state [s]

PUBLISHER = textwrap.dedent(
    """
    import sys, time
    import numpy as np
    import rclpy
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_srvs.srv import Trigger
    from ucm_msgs_py import codecs, qos, topics

    ticks, dt_ns, window, stop = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
    rclpy.init()
    node = rclpy.create_node('fake_plant')
    pubs = [
        node.create_publisher(Clock, topics.CLOCK, qos.CLOCK_QOS),
        node.create_publisher(JointState, topics.state_topic('lattice'), qos.STATE_QOS),
        node.create_publisher(JointState, topics.control_topic('lattice'), qos.CONTROL_QOS),
        node.create_publisher(JointState, topics.state_topic('gyros'), qos.STATE_QOS),
    ]
    progress = [-1]
    node.create_subscription(
        Clock, topics.RECORD_PROGRESS,
        lambda m: progress.__setitem__(0, codecs.clock_from_msg(m)), qos.BARRIER_QOS)
    deadline = time.monotonic() + 30
    while any(p.get_subscription_count() < 1 for p in pubs):
        rclpy.spin_once(node, timeout_sec=0.01)
        if time.monotonic() > deadline:
            sys.exit('recorder never subscribed')
    names = [f'q{i}' for i in range(101)]
    base = np.linspace(-1.0, 1.0, 101)
    t0 = time.perf_counter()
    for k in range(ticks):
        t = k * dt_ns
        # Flow control: never more than `window` ticks ahead of what the recorder confirmed.
        while window and (t - progress[0]) > window * dt_ns:
            rclpy.spin_once(node, timeout_sec=0.001)
        q = base * k
        pubs[0].publish(codecs.clock_msg(t))
        pubs[1].publish(codecs.state_msg(names, q, q + 0.5, None, t))
        pubs[2].publish(codecs.control_msg(['q0', 'q100'], [k * 0.25, -k * 0.25], t))
        pubs[3].publish(codecs.state_msg(['a', 'b'], [k, 1.0], [0.0, 2.0], None, t))
    elapsed = time.perf_counter() - t0
    print(f'published {ticks} ticks in {elapsed:.3f} s', flush=True)
    last = (ticks - 1) * dt_ns
    deadline = time.monotonic() + 300  # a safety net: the recorder's confirmation decides
    while progress[0] < last and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.01)
    print(f'recorder confirmed {progress[0]}', flush=True)
    if stop == 'service':
        client = node.create_client(Trigger, topics.RECORD_STOP_SERVICE)
        assert client.wait_for_service(timeout_sec=10)
        future = client.call_async(Trigger.Request())
        rclpy.spin_until_future_complete(node, future, timeout_sec=10)
        print('stop answered', future.result().success, flush=True)
    else:
        print('ready for signal', flush=True)
        deadline = time.monotonic() + 30
        while rclpy.ok() and time.monotonic() < deadline:  # until the test terminates us
            time.sleep(0.05)
    node.destroy_node()
    rclpy.try_shutdown()
    """
)


def start_recorder(out: Path, extra: list[str] = ()) -> subprocess.Popen:
    args = [
        PY,
        '-m',
        'ucm_bringup.record',
        '--ros-args',
        '-p',
        f'output:={out}',
        '-p',
        'use_sim_time:=true',
        '-p',
        "topics:=['/clock', '/lattice/state', '/lattice/control', '/gyros/state']",
        '-p',
        f"record_periods:=['gyros/state:{PERIOD_S}']",
        '-p',
        "progress_topics:=['/lattice/state', '/lattice/control']",
        *extra,
    ]
    return subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def run_pair(tmp_path: Path, ticks: int, window: int, stop: str):
    out = tmp_path / 'run.mcap'
    recorder = start_recorder(out)
    publisher = subprocess.Popen(
        [PY, '-c', PUBLISHER, str(ticks), str(DT_NS), str(window), stop],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        if stop == 'signal':
            for line in publisher.stdout:
                if 'ready for signal' in line:
                    break
            recorder.send_signal(signal.SIGTERM)
        rec_out, _ = recorder.communicate(timeout=460)
        if stop == 'signal':
            publisher.terminate()  # it only waits to be told to go
        pub_out, _ = publisher.communicate(timeout=400)
    finally:
        for proc in (recorder, publisher):
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert recorder.returncode == 0, rec_out
    return out, rec_out, pub_out


def expected_kept(ticks: int) -> int:
    period_ns = round(PERIOD_S * 1e9)
    return len({(k * DT_NS) // period_ns for k in range(ticks)})


def check_recording(out: Path, ticks: int, rec_out: str) -> None:
    assert out.exists() and not out.with_name(out.name + '.part').exists()
    counts = {t: c.count for t, c in read_channels(out).items()}
    kept = expected_kept(ticks)
    assert counts == {
        '/clock': ticks,
        '/lattice/state': ticks,
        '/lattice/control': ticks,
        '/gyros/state': kept,
    }
    total = 3 * ticks + kept
    assert re.search(rf'wrote {total} messages', rec_out), rec_out
    run = read_run(out, topics=['/lattice/state', '/lattice/control', '/gyros/state'])
    base = np.linspace(-1.0, 1.0, 101)
    for k, (log_ns, msg) in enumerate(run.topics['/lattice/state']):
        stamp, q, v, _ = codecs.state_from_msg(msg)
        assert log_ns == stamp == k * DT_NS
        np.testing.assert_array_equal(q, base * k)
        np.testing.assert_array_equal(v, base * k + 0.5)
    for k, (_, msg) in enumerate(run.topics['/lattice/control']):
        assert codecs.control_from_msg(msg)[2].tolist() == [k * 0.25, -k * 0.25]
    # Decimation keeps the state at t = j * period exactly (the tick divides the period).
    gyro_stamps = [codecs.state_from_msg(m)[0] for _, m in run.topics['/gyros/state']]
    period_ns = round(PERIOD_S * 1e9)
    assert gyro_stamps == [j * period_ns for j in range(kept)]
    meta = read_metadata(out)
    decimation = json.loads(meta['ucm_decimation']['/gyros/state'])
    assert decimation['period_ns'] == period_ns
    assert (decimation['kept'], decimation['dropped']) == (kept, ticks - kept)
    received = json.loads(meta['ucm_recorder_counts']['received'])
    assert received == {'/clock': ticks, '/lattice/state': ticks, '/lattice/control': ticks,
                        '/gyros/state': ticks}  # fmt: skip


def test_recorder_loses_nothing_and_decimates_by_stamp(tmp_path):
    ticks = 4000
    out, rec_out, pub_out = run_pair(tmp_path, ticks, window=0, stop='service')
    assert 'stop answered True' in pub_out, pub_out
    elapsed = float(re.search(r'in ([\d.]+) s', pub_out).group(1))
    print(f'\n{4 * ticks} messages published in {elapsed:.2f} s '
          f'({4 * ticks / elapsed:.0f} msg/s), all recorded')  # fmt: skip
    check_recording(out, ticks, rec_out)
    assert read_metadata(out)['ucm_recorder_counts']['stop_reason'] == 'service'


def test_recorder_finalises_on_sigterm_with_flow_control(tmp_path):
    ticks = 1500
    out, rec_out, _ = run_pair(tmp_path, ticks, window=200, stop='signal')
    check_recording(out, ticks, rec_out)
    assert read_metadata(out)['ucm_recorder_counts']['stop_reason'] == 'SIGTERM'


def test_recorder_rejects_a_bad_record_period(tmp_path):
    out = tmp_path / 'bad.mcap'
    proc = subprocess.run(
        [PY, '-m', 'ucm_bringup.record', '--ros-args', '-p', f'output:={out}',
         '-p', "record_periods:=['lattice/state:-1']"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        'ucm_recorder: `record_periods` entries must be "topic:period_s" with period_s > 0, '
        "got 'lattice/state:-1'"
    ]
    assert not out.exists() and not os.path.exists(str(out) + '.part')


def test_replay_into_the_recorder_reproduces_the_recording(tmp_path):
    source = tmp_path / 'source.mcap'
    rng = np.random.default_rng(3)
    names = [f'q{i}' for i in range(5)]
    states = []
    with RunWriter(source) as w:
        for k in range(300):
            t = k * DT_NS
            q, v = rng.standard_normal(5), rng.standard_normal(5)
            states.append((t, q, v))
            w.write('/clock', codecs.clock_msg(t), t)
            w.write('/lattice/state', codecs.state_msg(names, q, v, None, t), t)
    copy = tmp_path / 'copy.mcap'
    recorder = start_recorder(copy)
    try:
        replay = subprocess.run(
            [PY, '-m', 'ucm_bringup.replay', str(source), '--rate', '0', '--wait-for-subscribers'],
            capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        assert replay.returncode == 0, replay.stderr
        assert 'published 600 messages' in replay.stdout
        recorder.send_signal(signal.SIGINT)
        rec_out, _ = recorder.communicate(timeout=60)
    finally:
        if recorder.poll() is None:
            recorder.kill()
            recorder.wait()
    assert recorder.returncode == 0, rec_out
    run = read_run(copy)
    assert len(run.topics['/clock']) == 300
    replayed = [codecs.state_from_msg(m) for _, m in run.topics['/lattice/state']]
    assert len(replayed) == 300
    for (t, q, v), (t2, q2, v2, _) in zip(states, replayed, strict=True):
        assert t2 == t and q2.tobytes() == q.tobytes() and v2.tobytes() == v.tobytes()
    # log_time is the header stamp (default `log_time:=stamp`), as in the source recording.
    assert [log for log, _ in run.topics['/lattice/state']] == [t for t, _, _ in states]

"""Issue 23, part 2: what a recording holds is this run's, true, and in sim time.

Probes of the issue: a stranger on the run's domain publishing ``/lattice/wrench`` (torque
1e6) and ``/lattice/markers`` had them recorded with ``foreign`` counts ``{}``; a realtime
recording logged ``/lattice/markers`` at wall-clock time (~1.8e9 s), and the file's end and
the Ctrl-C line followed it; a gain changed live (pause, ``/energy control.h_star``, resume)
was nowhere in the recording, the energy's target kept the old value and the summary judged
the run against it.
"""

from __future__ import annotations

import json
import re
import time

from geometry_msgs.msg import WrenchStamped
import numpy as np
import pytest
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.duration import Duration
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from reliability_helpers import (
    PERIOD,
    finish,
    rogue_node,
    small_run_args,
    start_ucm,
    stop,
    wait_matched,
)
from run_watch import ClockWatch, lines_of
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

from ucm_bringup import analysis
from ucm_bringup.mcap_reader import iter_raw, read_metadata
from ucm_dynamics.scene import Shape
from ucm_msgs_py import cdr, codecs, markers, qos, topics

pytestmark = [pytest.mark.reliability, pytest.mark.ros]

NS = 1_000_000_000
N = 40  # foreign messages per topic
TICK = round(PERIOD * NS)
RED = np.array([1.0, 0.0, 0.0, 1.0])


def wait_for_sim_time(node, proc, stamp_ns: int, limit: float = 120.0) -> int:
    """Spin `node` until it has seen a ``/lattice/state`` of the run stamped at least
    `stamp_ns` (the run is cycling); the stamp seen."""
    seen = []
    best_effort = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
    sub = node.create_subscription(
        JointState,
        topics.state_topic('lattice'),
        lambda data: seen.append(codecs.stamp_from_cdr(data)),
        best_effort,
        raw=True,
    )
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    deadline = time.monotonic() + limit
    try:
        while not seen or max(seen) < stamp_ns:
            assert proc.poll() is None, f'the run ended ({proc.returncode}) before t = {stamp_ns}'
            assert time.monotonic() < deadline, f'no state stamped {stamp_ns} ns within {limit} s'
            executor.spin_once(timeout_sec=0.1)
    finally:
        executor.remove_node(node)
        node.destroy_subscription(sub)
    return max(seen)


def publish_all(pub, messages) -> None:
    """Publish every message and wait until every matched reader acknowledged them."""
    for message in messages:
        pub.publish(message)
    assert pub.wait_for_all_acked(Duration(seconds=30)), f'{pub.topic_name}: not acked'


def test_a_strangers_wrenches_and_markers_are_dropped_and_counted(tmp_path):
    """A node of no run publishes well-formed wrenches (torque 1e6) and marker arrays (frame
    ``world``) on the run's topics: the recording holds only the run's own (frame ids and
    namespaces carry its run id), and ``foreign`` counts every one of the stranger's."""
    out = tmp_path / 'run.mcap'
    proc = start_ucm(*small_run_args(out, 300.0))
    try:
        with rogue_node() as node:
            wrench_pub = node.create_publisher(
                WrenchStamped, topics.wrench_topic('lattice'), qos.WRENCH_QOS
            )
            marker_pub = node.create_publisher(
                MarkerArray, topics.markers_topic('lattice'), qos.MARKERS_QOS
            )
            wait_for_sim_time(node, proc, round(0.5 * NS))
            wait_matched(wrench_pub, 1)  # the recorder
            wait_matched(marker_pub, 1)
            torque = np.full((1, 3), 1e6)
            wrenches = [codecs.wrench_msgs(['m8'], None, torque, k * TICK)[0] for k in range(N)]
            publish_all(wrench_pub, wrenches)
            frame = [Shape('spheres', 'masses', np.zeros((3, 3)), colors=RED, scale=0.1)]
            publish_all(marker_pub, [markers.marker_array(frame, k * TICK) for k in range(N)])
        stop(proc)
        err = finish(proc, 120, [])
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err[-2000:]
    run_id = read_metadata(out)['ucm_run']['run_id']
    wrenches = markers_seen = 0
    for topic, _, _, _, data in iter_raw(out, [topics.wrench_topic('lattice'),
                                               topics.markers_topic('lattice')]):  # fmt: skip
        if topic.endswith('/wrench'):
            wrenches += 1
            sample = cdr.decode_wrench(data)
            assert sample.frame_id in (f'{run_id}/m8', f'{run_id}/m9'), sample.frame_id
            assert np.all(np.abs(sample.torque) < 1e6)
        else:
            markers_seen += 1
            namespaces = {m.ns for m in deserialize_message(data, MarkerArray).markers}
            assert namespaces and all(ns.startswith(f'{run_id}/') for ns in namespaces)
    assert wrenches > 0 and markers_seen > 0
    foreign = json.loads(read_metadata(out)['ucm_recorder_counts']['foreign'])
    assert foreign == {topics.wrench_topic('lattice'): N, topics.markers_topic('lattice'): N}


def test_a_realtime_recording_logs_markers_in_sim_time(tmp_path):
    """Realtime, interrupted once the run is past t = 1 s: every marker frame is logged at
    its own sim-time stamp, every record's publish time is sim time, and the Ctrl-C line
    names the last tick of the file, not a wall-clock time."""
    out = tmp_path / 'rt.mcap'
    proc = start_ucm(*small_run_args(out, 300.0, '--mode', 'realtime'))
    try:
        with rogue_node() as node:
            wait_for_sim_time(node, proc, round(1.2 * NS))
        stop(proc)
        err = finish(proc, 120, [])
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err[-2000:]
    end = {}
    frames = []
    for topic, _, log_ns, publish_ns, data in iter_raw(out):
        end[topic] = max(end.get(topic, 0), log_ns)
        assert 0 <= publish_ns < 300 * NS, (topic, publish_ns)
        if topic == topics.markers_topic('lattice'):
            array = deserialize_message(data, MarkerArray)
            frames.append((log_ns, {codecs.time_to_ns(m.header.stamp) for m in array.markers}))
    assert len(frames) >= 2  # 2 frames per simulated second (run.marker_rate)
    assert all({log_ns} == stamps for log_ns, stamps in frames), frames
    last_state = end[topics.state_topic('lattice')]
    assert max(end.values()) == last_state < 300 * NS
    found = re.search(r'last recorded tick at sim time t = (\S+) s', err)
    assert found and round(float(found.group(1)) * NS) == last_state, err[-2000:]


def call(node, srv_type, name: str, request, limit: float = 60.0):
    """Call service `name` from `node` (its own context) and return the answer."""
    client = node.create_client(srv_type, name)
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    try:
        assert client.wait_for_service(timeout_sec=limit), f'{name}: no service'
        future = client.call_async(request)
        executor.spin_until_future_complete(future, timeout_sec=limit)
        assert future.done(), f'{name}: no answer within {limit} s'
        return future.result()
    finally:
        executor.remove_node(node)
        node.destroy_client(client)


def set_parameter(node, target: str, name: str, value: float) -> None:
    value = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
    request = SetParameters.Request(parameters=[Parameter(name=name, value=value)])
    result = call(node, SetParameters, f'{target}/set_parameters', request)
    assert result.results[0].successful, result.results[0].reason


def wait_for_control(node, stamp_ns: int, limit: float = 60.0) -> None:
    """Spin `node` until the run's controller has answered the state stamped `stamp_ns`."""
    seen = []
    sub = node.create_subscription(
        JointState,
        topics.control_topic('lattice'),
        lambda data: seen.append(codecs.stamp_from_cdr(data)),
        qos.LOCKSTEP_CONTROL_QOS,  # transient local: the controls sent before it matched
        raw=True,
    )
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    deadline = time.monotonic() + limit
    try:
        while stamp_ns not in seen:
            assert time.monotonic() < deadline, f'no control stamped {stamp_ns} ns'
            executor.spin_once(timeout_sec=0.1)
    finally:
        executor.remove_node(node)
        node.destroy_subscription(sub)


def test_a_live_gain_change_is_recorded_and_the_summary_uses_the_target_in_force(tmp_path):
    """Pause, ``/energy control.h_star = 40`` (from 50), resume: the recording holds the
    change of the controller and the plant's view following it, stamped with the first
    tick it governs, the energy's target follows from that tick, and the summary reports
    H* 40 and the settling time against the target in force."""
    out = tmp_path / 'gain.mcap'
    proc = start_ucm(*small_run_args(out, 8.0, '--start-paused'))
    try:
        with ClockWatch(PERIOD, proc=proc) as watch:
            watch.run_until(100)  # held at t = 1 s exactly
            paused_ns = 100 * TICK
            with rogue_node() as node:
                wait_for_control(node, paused_ns)  # the tick is answered: the change is after
                set_parameter(node, '/energy', 'control.h_star', 40.0)
            watch.resume()
        err = finish(proc, 240, [])
        shown = lines_of(proc, 'stdout').text()  # the summary is on stdout
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err[-2000:]
    since = paused_ns + TICK
    run_id = read_metadata(out)['ucm_run']['run_id']
    changes = {}
    for topic, _, log_ns, _, data in iter_raw(out):
        if topic.endswith('/parameter_changes'):
            sample = cdr.decode_joint_state(data)
            changes[topic] = (log_ns, sample.frame_id, sample.names, list(sample.position))
    expected = (since, run_id, ('control.h_star',), [40.0])
    assert changes == {'/energy/parameter_changes': expected,
                       '/lattice/parameter_changes': expected}  # fmt: skip
    rec = analysis.load_recording(out)
    target = rec.energy['target']
    governs = np.round(rec.energy_t * NS) >= since
    assert np.all(target[~governs] == 50.0) and np.all(target[governs] == 40.0)
    summary = analysis.summarize(rec)
    assert summary['H_star'] == 40.0 and summary['H_star_changed'] == [since / NS]
    assert summary['time_to_1pct'] is not None and summary['time_to_1pct'] > since / NS
    assert abs(summary['H_end'] - 40.0) < 0.4
    assert re.search(r'H\* \[J\]\s+40\n', shown), shown
    assert re.search(rf'H\* changed at \[s\]\s+{since / NS:.6g}\n', shown), shown

"""ucm_msgs_py: codecs round trips (bit-exact), topic names, QoS rendering, schema text."""

from __future__ import annotations

import re

import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.rosbag2.metadata import parse_qos

from ucm_msgs_py import codecs, qos, schemas, topics

# Values that a lossy conversion (through text, float32 or Python arithmetic) would change.
SPECIAL = np.array(
    [0.0, -0.0, np.inf, -np.inf, 5e-324, -2.2250738585072014e-308, 1.7976931348623157e308,
     0.1, 1 / 3, np.pi]
)  # fmt: skip
NAN_PAYLOAD = np.frombuffer(np.uint64(0x7FF8_DEAD_BEEF_0001).tobytes(), dtype=np.float64)
MAX_STAMP = (2**31 - 1) * 1_000_000_000 + 999_999_999


def bits(a) -> bytes:
    return np.ascontiguousarray(a, dtype=np.float64).tobytes()


def random_vector(rng, n):
    x = rng.standard_normal(n) * 10.0 ** rng.integers(-300, 300, n)
    x[: min(n, len(SPECIAL))] = SPECIAL[: min(n, len(SPECIAL))]
    if n > len(SPECIAL):
        x[len(SPECIAL)] = NAN_PAYLOAD[0]
    return rng.permutation(x)


def through_cdr(msg):
    return deserialize_message(serialize_message(msg), type(msg))


@pytest.fixture
def rng():
    return np.random.default_rng(20150)


@pytest.mark.parametrize('n', [0, 1, 3, 101, 372])
def test_state_round_trip_is_bit_exact(rng, n):
    names = [f'q{i}' for i in range(n)]
    q, v, u = (random_vector(rng, n) for _ in range(3))
    stamp = int(rng.integers(0, MAX_STAMP))
    for msg in (codecs.state_msg(names, q, v, u, stamp), None):
        msg = msg if msg is not None else through_cdr(codecs.state_msg(names, q, v, u, stamp))
        t, q2, v2, u2 = codecs.state_from_msg(msg)
        assert t == stamp
        assert list(msg.name) == names
        assert (bits(q2), bits(v2), bits(u2)) == (bits(q), bits(v), bits(u))


def test_state_without_effort_and_decoded_arrays_are_independent(rng):
    q = rng.standard_normal(4)
    msg = codecs.state_msg(['a', 'b', 'c', 'd'], q, q, None, 7)
    _, q2, _, u2 = codecs.state_from_msg(msg)
    assert bits(u2) == bits(np.zeros(4))  # no control applied: zeros, never an empty array
    q2[0] = 123.0  # writing the decoded copy must not alter the message
    assert msg.position[0] == q[0]
    q[1] = -5.0  # nor writing the input after encoding
    assert msg.position[1] != -5.0


def test_control_round_trip(rng):
    names = ['m0', 'm75']
    u = random_vector(rng, 2)
    stamp, names2, u2 = codecs.control_from_msg(through_cdr(codecs.control_msg(names, u, 9)))
    assert (stamp, names2, bits(u2)) == (9, names, bits(u))


def test_wrench_round_trip(rng):
    frames = ['m75', 'slave3', 'node31']
    f, t = rng.standard_normal((3, 3)), rng.standard_normal((3, 3))
    msgs = codecs.wrench_msgs(frames, f, t, 1_500_000_000)
    assert len(msgs) == 3
    for k, msg in enumerate(msgs):
        stamp, frame, f2, t2 = codecs.wrench_from_msg(through_cdr(msg))
        assert (stamp, frame) == (1_500_000_000, frames[k])
        assert bits(f2) == bits(f[k]) and bits(t2) == bits(t[k])
    zero = codecs.wrench_msgs(['m1'], [[2.0, 0.0, 0.0]], None, 0)[0]
    assert zero.wrench.force.x == 2.0 and zero.wrench.torque.z == 0.0


def test_energy_and_constraint_error_round_trip(rng):
    values = dict(zip(codecs.ENERGY_NAMES, random_vector(rng, 4), strict=True))
    stamp, decoded = codecs.energy_from_msg(through_cdr(codecs.energy_msg(11, values)))
    assert stamp == 11 and list(decoded) == list(codecs.ENERGY_NAMES)
    assert bits(list(decoded.values())) == bits(list(values.values()))
    phi, dphi = random_vector(rng, 2), random_vector(rng, 2)
    msg = through_cdr(codecs.constraint_error_msg(3, ['energy', 'sync'], phi, dphi))
    stamp, names, phi2, dphi2 = codecs.constraint_error_from_msg(msg)
    assert (stamp, names, bits(phi2), bits(dphi2)) == (
        3,
        ['energy', 'sync'],
        bits(phi),
        bits(dphi),
    )


def test_every_joint_state_is_accepted_by_rosbags(rng):
    # Fast-CDR pads an empty trailing float64[] by 4 bytes; rosbags refuses more than 3.
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    for n in range(1, 9):
        names = ['x' * k for k in range(1, n + 1)]
        values = rng.standard_normal(n)
        for msg in (
            codecs.state_msg(names, values, values, None, 5),
            codecs.control_msg(names, values, 5),
            codecs.energy_msg(5, dict(zip(names, values, strict=True))),
            codecs.constraint_error_msg(5, names, values),
        ):
            decoded = store.deserialize_cdr(serialize_message(msg), 'sensor_msgs/msg/JointState')
            assert list(decoded.name) == names


@pytest.mark.parametrize('stamp', [0, 1, 999_999_999, 1_000_000_000, MAX_STAMP])
def test_clock_and_cdr_stamp(stamp):
    msg = codecs.clock_msg(stamp)
    assert codecs.clock_from_msg(through_cdr(msg)) == stamp
    assert codecs.stamp_from_cdr(serialize_message(msg)) == stamp
    state = codecs.state_msg(['x'], [1.0], [2.0], None, stamp)
    assert codecs.stamp_from_cdr(serialize_message(state)) == stamp
    wrench = codecs.wrench_msgs(['m0'], None, None, stamp)[0]
    assert codecs.stamp_from_cdr(serialize_message(wrench)) == stamp


@pytest.mark.parametrize('stamp', [-1, MAX_STAMP + 1, 1.5])
def test_bad_stamp_is_refused(stamp):
    with pytest.raises(ValueError, match='`stamp_ns`'):
        codecs.state_msg(['x'], [1.0], [1.0], None, stamp)


def test_bad_shapes_are_refused():
    with pytest.raises(ValueError, match='`q`'):
        codecs.state_msg(['a', 'b'], [1.0], [1.0, 2.0], None, 0)
    with pytest.raises(ValueError, match='`v`'):
        codecs.state_msg(['a'], [1.0], [[1.0]], None, 0)
    with pytest.raises(ValueError, match='`forces`'):
        codecs.wrench_msgs(['a', 'b'], np.zeros((2, 2)), None, 0)
    with pytest.raises(ValueError, match='`names`'):
        codecs.control_msg([1, 2], [1.0, 2.0], 0)
    with pytest.raises(ValueError, match='`values`'):
        codecs.energy_msg(0, {})


def test_topic_names():
    assert topics.state_topic('lattice') == '/lattice/state'
    assert topics.control_topic('gyros', '/robot1/') == '/robot1/gyros/control'
    assert topics.wrench_topic('beam', 'a/b') == '/a/b/beam/wrench'
    assert topics.energy_topic('lattice', '/') == '/lattice/energy'
    assert topics.constraint_error_topic('energy') == '/energy/constraint_error'
    assert topics.type_for_topic('/ns/lattice/wrench') == 'geometry_msgs/msg/WrenchStamped'
    assert topics.type_for_topic('/clock') == 'rosgraph_msgs/msg/Clock'
    assert topics.type_for_topic('/lattice/other') is None
    for bad in ('', '1x', 'a-b', 'a/b'):
        with pytest.raises(ValueError, match='`plant`'):
            topics.state_topic(bad)
    with pytest.raises(ValueError, match='`namespace`'):
        topics.state_topic('lattice', '/bad ns')


def test_qos_choices_and_rosbag2_rendering():
    assert qos.qos_for_topic('/lattice/state') is qos.STATE_QOS
    assert qos.qos_for_topic('/x/lattice/energy') is qos.DIAGNOSTIC_QOS
    assert qos.STATE_QOS.reliability == ReliabilityPolicy.RELIABLE
    assert qos.CONTROL_QOS.reliability == ReliabilityPolicy.RELIABLE
    assert qos.DIAGNOSTIC_QOS.reliability == ReliabilityPolicy.RELIABLE  # every tick recorded
    assert qos.STATIC_QOS.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert qos.TIME_SOURCE_QOS.depth == 1
    text = qos.rosbag2_qos_yaml([qos.STATE_QOS, qos.STATIC_QOS])
    # An independent parser (rosbags) reads what we render.
    parsed = parse_qos(text)
    assert [p.depth for p in parsed] == [qos.LOSSLESS_DEPTH, 1]
    assert [p.reliability.name for p in parsed] == ['RELIABLE', 'RELIABLE']
    assert [p.durability.name for p in parsed] == ['VOLATILE', 'TRANSIENT_LOCAL']
    back = qos.qos_from_rosbag2_yaml(text)
    assert back[0].history == HistoryPolicy.KEEP_LAST and back[1].depth == 1
    assert back[1].durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert qos.rosbag2_qos_yaml([]) == ''


def test_schema_text_follows_rosbag2_layout():
    text = schemas.schema_text('sensor_msgs/msg/JointState')
    top = schemas.interface_file('sensor_msgs', 'JointState', '.msg').read_text()
    assert text.startswith(top)
    sections = re.findall(r'\n={80}\nMSG: (\S+)\n', text)
    assert sections == ['std_msgs/Header', 'builtin_interfaces/Time']
    # Relative names complete with the package; sorted, depth-first, each once.
    sections = re.findall(
        r'\n={80}\nMSG: (\S+)\n', schemas.schema_text('geometry_msgs/WrenchStamped')
    )
    assert sections == [
        'geometry_msgs/Wrench',
        'geometry_msgs/Vector3',
        'std_msgs/Header',
        'builtin_interfaces/Time',
    ]
    with pytest.raises(ValueError, match='`type_name`'):
        schemas.schema_text('no_such_msgs/msg/Nothing')
    with pytest.raises(ValueError, match='`type_name`'):
        schemas.schema_text('JointState')


def test_type_hash_equals_what_a_live_publisher_announces():
    import rclpy
    from sensor_msgs.msg import JointState

    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node('hash_probe', context=context)
        node.create_publisher(JointState, '/hash_probe', 1)
        info = node.get_publishers_info_by_topic('/hash_probe')[0]
        assert str(info.topic_type_hash) == schemas.type_hash('sensor_msgs/msg/JointState')
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_message_class_lookup():
    from rosgraph_msgs.msg import Clock

    assert schemas.message_class('rosgraph_msgs/msg/Clock') is Clock
    assert schemas.type_name_of(Clock()) == 'rosgraph_msgs/msg/Clock'
    with pytest.raises(ValueError, match='`msg`'):
        schemas.type_name_of(3.0)

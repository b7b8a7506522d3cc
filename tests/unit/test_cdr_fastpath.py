"""`cdr.Decoder`'s per-message fast path (the last layout checked in one struct call, rclpy's
padding bytes remembered once checked) decodes what rclpy decodes, and never takes a message
of another layout of the same size for the remembered one."""

import numpy as np
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from ucm_msgs_py import cdr, codecs


def _bits(a):
    return np.asarray(a, dtype=float).tobytes()


def test_stream_of_rclpy_and_own_messages_decodes_as_rclpy():
    rng = np.random.default_rng(11)
    names = [f'q{i}' for i in range(101)]
    enc = cdr.JointStateEncoder(names, 'run1')
    dec = cdr.Decoder(cdr.JOINT_STATE)
    for k in range(200):
        q, v, u = rng.standard_normal((3, 101))
        q[k % 101] = [np.nan, np.inf, -0.0][k % 3]
        stamp = 10**9 * k + k
        theirs = serialize_message(codecs.state_msg(names, q, v, u, stamp, 'run1'))
        data = theirs if k % 2 else enc.encode(stamp, q, v, u)
        got = dec.decode(data)
        ref = deserialize_message(theirs, JointState)
        assert got.stamp_ns == stamp and got.frame_id == ref.header.frame_id == 'run1'
        assert list(got.names) == list(ref.name)
        for mine, field in zip(got[3:], ('position', 'velocity', 'effort'), strict=True):
            assert _bits(mine) == _bits(getattr(ref, field))


def test_same_size_other_names_is_not_taken_for_the_last_layout():
    dec = cdr.Decoder(cdr.JOINT_STATE)
    a = cdr.JointStateEncoder(['ab', 'cd'])
    b = cdr.JointStateEncoder(['ab', 'ce'])  # same size, one structure byte differs
    x = np.array([1.0, 2.0])
    theirs = serialize_message(codecs.state_msg(['ab', 'cd'], x, x, x, 5))
    for _ in range(3):  # the rclpy message's padding is now remembered
        assert dec.decode(theirs).names == ('ab', 'cd')
    assert len(a.encode(1, x, x, x)) == len(b.encode(1, x, x, x))
    assert dec.decode(b.encode(7, x, x, x)).names == ('ab', 'ce')
    assert dec.decode(a.encode(8, x, x, x)).names == ('ab', 'cd')

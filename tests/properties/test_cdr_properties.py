"""Property tests of ucm_msgs_py.cdr: bit identity with rclpy over random messages.

Drawn: names (0-8 of them, any UTF-8 text without NUL or surrogates, empty strings
included), frame_id, independent lengths of the three float64 arrays (0-8, so empty and
mismatched arrays at every alignment), values as raw 64-bit patterns (every NaN payload,
signed zeros, infinities, subnormals), stamps over the whole int32-second range.
"""

from __future__ import annotations

from hypothesis import given
from hypothesis import strategies as st
import numpy as np
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from ucm_msgs_py import cdr, codecs

MAX_STAMP = (2**31 - 1) * 1_000_000_000 + 999_999_999

text = st.text(
    alphabet=st.characters(blacklist_categories=('Cs',), blacklist_characters='\x00'),
    max_size=6,
)
stamps = st.integers(0, MAX_STAMP)


def float64s(n: int):
    """Arrays of n float64 with arbitrary bit patterns."""
    return st.lists(st.integers(0, 2**64 - 1), min_size=n, max_size=n).map(
        lambda words: np.array(words, dtype=np.uint64).view(np.float64)
    )


@st.composite
def joint_states(draw):
    names = draw(st.lists(text, max_size=8))
    lengths = draw(st.tuples(*[st.integers(0, 8)] * 3))
    arrays = [draw(float64s(n)) for n in lengths]
    return draw(stamps), names, draw(text), arrays


def bits(a) -> bytes:
    return np.ascontiguousarray(a, dtype=np.float64).tobytes()


def significant(layout: cdr.Layout, data: bytes) -> bytes:
    """`data` without its padding bytes (rclpy leaves them uninitialised)."""
    keep = bytearray(layout.mask)
    keep[4:12] = b'\xff' * 8
    for off, n in layout.blocks:
        keep[off : off + 8 * n] = b'\xff' * (8 * n)
    return bytes(b for b, k in zip(data[: layout.size], keep, strict=True) if k)


def rclpy_message(stamp, names, frame_id, arrays) -> JointState:
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
    msg.header.frame_id = frame_id
    msg.name = names
    msg.position, msg.velocity, msg.effort = (codecs._to_array(a, None, 'x') for a in arrays)
    return msg


@given(joint_states())
def test_joint_state_matches_rclpy(case):
    stamp, names, frame_id, arrays = case
    ours = cdr.encode_joint_state(stamp, names, *arrays, frame_id=frame_id)
    theirs = serialize_message(rclpy_message(stamp, names, frame_id, arrays))
    layout = cdr.joint_state_layout(names, frame_id, [a.size for a in arrays])
    # rclpy returns extra bytes only after an empty float64[] (size estimate), never fewer
    assert len(theirs) >= len(ours) == layout.size
    if all(a.size for a in arrays):
        assert len(theirs) == len(ours)
    assert significant(layout, theirs) == significant(layout, ours)
    back = deserialize_message(ours, JointState)
    assert back.header.frame_id == frame_id and list(back.name) == names
    assert back.header.stamp.sec * 1_000_000_000 + back.header.stamp.nanosec == stamp
    for got, want in zip((back.position, back.velocity, back.effort), arrays, strict=True):
        assert bytes(memoryview(got).cast('B')) == bits(want)
    for data in (ours, theirs):
        sample = cdr.decode_joint_state(data)
        assert (sample.stamp_ns, sample.frame_id, sample.names) == (stamp, frame_id, tuple(names))
        assert [bits(x) for x in sample[3:]] == [bits(a) for a in arrays]


@given(stamps, text, float64s(6))
def test_wrench_matches_rclpy(stamp, frame_id, values):
    msg = codecs.wrench_msgs([frame_id], values[None, :3], values[None, 3:], stamp)[0]
    theirs = serialize_message(msg)
    ours = cdr.encode_wrench(stamp, frame_id, values[:3], values[3:])
    layout = cdr.wrench_layout(frame_id)
    assert len(ours) == len(theirs)
    assert significant(layout, theirs) == significant(layout, ours)
    sample = cdr.decode_wrench(theirs)
    assert (sample.stamp_ns, sample.frame_id) == (stamp, frame_id)
    assert bits(np.concatenate([sample.force, sample.torque])) == bits(values)


@given(stamps)
def test_clock_is_byte_identical(stamp):
    theirs = serialize_message(codecs.clock_msg(stamp))
    assert cdr.encode_clock(stamp) == theirs
    assert cdr.decode_clock(theirs) == stamp


@given(
    st.lists(text, max_size=5),
    st.lists(
        st.tuples(
            stamps, st.sampled_from(['', 'a', 'abcd', 'é']), st.booleans(), st.integers(0, 20)
        ),
        min_size=1,
        max_size=25,
    ),
    st.integers(0, 2**32 - 1),
)
def test_batch_decode_equals_per_message_decode(names, messages, seed):
    """Messages of one name set, frame_ids varying, rclpy- or ucm-encoded (garbage or zero
    padding), laid out with gaps in a buffer: the stream decoder reads what the per-message
    decoder reads, row by row."""
    rng = np.random.default_rng(seed)
    parts, starts, sizes, want = [], [], [], []
    pos = 0
    for stamp, frame_id, use_rclpy, gap in messages:
        arrays = [rng.standard_normal(len(names)) for _ in range(3)]
        if use_rclpy:
            data = serialize_message(rclpy_message(stamp, names, frame_id, arrays))
        else:
            data = cdr.encode_joint_state(stamp, names, *arrays, frame_id=frame_id)
        parts += [bytes(gap), data]
        starts.append(pos + gap)
        sizes.append(len(data))
        pos += gap + len(data)
        want.append(cdr.decode_joint_state(data))
    buf = np.frombuffer(b''.join(parts), np.uint8)
    batch = cdr.StreamDecoder(cdr.JOINT_STATE).decode(buf, np.array(starts), np.array(sizes))
    assert batch.stamp_ns.tolist() == [s.stamp_ns for s in want]
    assert batch.names == tuple(names)
    for i, field in enumerate(cdr.JOINT_STATE_FIELDS):
        assert bits(getattr(batch, field)) == bits(np.array([s[3 + i] for s in want]))

"""ucm_msgs_py.cdr against rclpy's serializer, and the fast MCAP paths (mcap_writer, mcap_reader).

Bit identity with rclpy means: every byte that is not alignment padding is equal (rclpy leaves
padding uninitialised, so it differs between two rclpy calls), rclpy decodes our bytes to the
same bits, and our decoder reads rclpy's bytes to the same bits. Recordings: the column reader
returns exactly what ``read_run`` (rclpy deserialisation) returns, for files written by every
writer path, and a cut file gives back the messages before the cut.
"""

from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys
import textwrap

from mcap.reader import make_reader
import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.highlevel import AnyReader
from sensor_msgs.msg import JointState

from ucm_bringup.mcap_reader import iter_batches, iter_raw, read_channels, read_columns, read_run
from ucm_bringup.mcap_recovery import recover_summary
from ucm_bringup.mcap_writer import RunWriter
from ucm_msgs_py import cdr, codecs

PY = sys.executable
MAX_STAMP = (2**31 - 1) * 1_000_000_000 + 999_999_999
# Values a lossy path (text, float32, Python arithmetic) would change; NaN payloads included.
SPECIAL = np.concatenate(
    [
        [0.0, -0.0, np.inf, -np.inf, 5e-324, -2.2250738585072014e-308, 1.7976931348623157e308],
        np.array(
            [0x7FF8_0000_0000_0000, 0xFFF8_0000_0000_0001, 0x7FF0_0000_0000_0001,
             0x7FF8_DEAD_BEEF_0001],
            dtype=np.uint64,
        ).view(np.float64),
    ]
)  # fmt: skip


def bits(a) -> bytes:
    return np.ascontiguousarray(a, dtype=np.float64).tobytes()


def padding_free(layout: cdr.Layout, data: bytes) -> bytes:
    """`data` with the alignment padding bytes of `layout` zeroed (they carry no value)."""
    data_mask = bytearray(layout.size)
    data_mask[4:12] = b'\xff' * 8
    for off, n in layout.blocks:
        data_mask[off : off + 8 * n] = b'\xff' * (8 * n)
    keep = np.frombuffer(layout.mask, np.uint8) | np.frombuffer(bytes(data_mask), np.uint8)
    return (np.frombuffer(data[: layout.size], np.uint8) & keep).tobytes()


def rclpy_size(names, frame_id, lengths) -> int:
    """Length rclpy returns for a JointState: its size estimate pads to 8 before every
    float64[] count's values, empty or not (the written bytes skip it when empty)."""

    def string(pos, text):
        return -(-pos // 4) * 4 + 4 + len(text.encode()) + 1

    pos = string(8, frame_id)
    pos = -(-pos // 4) * 4 + 4
    for name in names:
        pos = string(pos, name)
    for n in lengths:
        pos = -(-pos // 4) * 4 + 4
        pos = -(-pos // 8) * 8 + 8 * n
    return 4 + pos


def joint_state(stamp, names, p, v, e, frame_id=''):
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(stamp, 1_000_000_000)
    msg.header.frame_id = frame_id
    msg.name = list(names)
    msg.position, msg.velocity, msg.effort = (codecs._to_array(a, None, 'x') for a in (p, v, e))
    return msg


def assert_joint_state_identical(stamp, names, p, v, e, frame_id=''):
    """Our encoding == rclpy's outside padding; both decoders agree bit for bit."""
    ours = cdr.encode_joint_state(stamp, names, p, v, e, frame_id)
    theirs = serialize_message(joint_state(stamp, names, p, v, e, frame_id))
    layout = cdr.joint_state_layout(names, frame_id, [len(p), len(v), len(e)])
    assert len(ours) == layout.size
    assert len(theirs) == rclpy_size(names, frame_id, [len(p), len(v), len(e)])
    assert padding_free(layout, theirs) == padding_free(layout, ours)
    if len(theirs) == len(ours):  # no empty array at an unaligned offset
        assert theirs[len(ours) :] == b''
    back = deserialize_message(ours, JointState)
    assert (back.header.stamp.sec, back.header.stamp.nanosec) == divmod(stamp, 10**9)
    assert back.header.frame_id == frame_id and list(back.name) == list(names)
    for got, want in zip((back.position, back.velocity, back.effort), (p, v, e), strict=True):
        assert bits(np.frombuffer(got, np.float64) if len(got) else []) == bits(want)
    for data in (ours, theirs):
        sample = cdr.decode_joint_state(data)
        assert sample.stamp_ns == stamp and sample.frame_id == frame_id
        assert sample.names == tuple(names)
        assert (bits(sample.position), bits(sample.velocity), bits(sample.effort)) == (
            bits(p),
            bits(v),
            bits(e),
        )


@pytest.fixture
def rng():
    return np.random.default_rng(1729)


# -- bit identity with rclpy --------------------------------------------------------------------
@pytest.mark.parametrize('n', [0, 1, 2, 3, 7, 101])
def test_joint_state_special_values_bit_identical(rng, n):
    names = [f'q{i}' for i in range(n)]
    values = rng.permutation(np.resize(SPECIAL, 3 * n)).reshape(3, n)
    for stamp in (0, 1, 999_999_999, 12_345_678_901, MAX_STAMP):
        assert_joint_state_identical(stamp, names, *values)


@pytest.mark.parametrize(
    'lengths', [(0, 0, 0), (3, 0, 0), (0, 3, 0), (0, 0, 3), (3, 3, 0), (1, 2, 5), (0, 1, 0)]
)
def test_joint_state_empty_and_unequal_arrays(rng, lengths):
    for names in ([], ['a'], ['ab', 'c', 'defg']):
        p, v, e = (rng.standard_normal(n) for n in lengths)
        assert_joint_state_identical(5, names, p, v, e)


def test_names_and_frame_ids_of_any_length_and_utf8(rng):
    for names in (['', ''], ['a' * k for k in range(1, 10)], ['é', '漢字', 'x', 'Ω≈ç'], ['🙂']):
        values = rng.standard_normal((3, len(names)))
        for frame in ('', 'w', 'world', 'base_link_é'):
            assert_joint_state_identical(42, names, *values, frame_id=frame)


def test_rosbags_reads_our_empty_arrays_and_refuses_rclpys():
    from rosbags.serde.errors import SerdeError
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    for names, lengths in ((['a', 'bc'], (0, 0, 0)), (['a'], (1, 0, 0)), ([], (0, 0, 0))):
        arrays = [np.ones(n) for n in lengths]
        ours = cdr.encode_joint_state(3, names, *arrays)
        msg = store.deserialize_cdr(ours, 'sensor_msgs/msg/JointState')
        assert list(msg.name) == names and len(msg.velocity) == lengths[1]
        theirs = serialize_message(joint_state(3, names, *arrays))
        assert len(theirs) > len(ours)
        with pytest.raises(SerdeError, match='size mismatch'):
            store.deserialize_cdr(theirs, 'sensor_msgs/msg/JointState')


def test_what_rclpy_accepts_and_we_refuse():
    # rclpy silently cuts a string at an embedded NUL; we refuse it (and surrogates).
    msg = joint_state(0, ['a\x00b'], [1.0], [1.0], [1.0])
    assert list(deserialize_message(serialize_message(msg), JointState).name) == ['a']
    with pytest.raises(ValueError, match='`names` must not contain NUL'):
        cdr.JointStateEncoder(['a\x00b'])
    with pytest.raises(ValueError, match='UTF-8'):
        cdr.JointStateEncoder(['\udcff'])
    with pytest.raises(ValueError, match='`frame_id` must be strings'):
        cdr.wrench_layout(3)


def test_codec_messages_encode_identically(rng):
    """The encoder objects reproduce the ucm codecs' messages (state, control, energy,
    constraint error, wrench, clock)."""
    names = [f'q{i}' for i in range(101)]
    q, v, u = rng.standard_normal((3, 101))
    stamp = 123_456_789_012
    enc = cdr.JointStateEncoder(names)
    cases = [
        (enc.encode(stamp, q, v, u), codecs.state_msg(names, q, v, u, stamp), enc.layout),
        (enc.encode(stamp, q, v, None), codecs.state_msg(names, q, v, None, stamp), enc.layout),
    ]
    act = ['q74', 'q75']
    ctl = cdr.JointStateEncoder(act)
    cases.append(
        (ctl.encode(stamp, effort=u[:2]), codecs.control_msg(act, u[:2], stamp), ctl.layout)
    )
    energy = cdr.JointStateEncoder(codecs.ENERGY_NAMES)
    values = dict(zip(codecs.ENERGY_NAMES, q[:4].tolist(), strict=True))
    cases.append((energy.encode(stamp, q[:4]), codecs.energy_msg(stamp, values), energy.layout))
    phi = cdr.JointStateEncoder(['c0', 'c1', 'c2'])
    cases.append(
        (
            phi.encode(stamp, q[:3], v[:3]),
            codecs.constraint_error_msg(stamp, ['c0', 'c1', 'c2'], q[:3], v[:3]),
            phi.layout,
        )
    )
    frames = ['m75', 'm76', 'slave3', 'node31', '']
    forces, torques = rng.standard_normal((2, 5, 3))
    wrench = cdr.WrenchEncoder(frames)
    for ours, msg, layout in zip(
        wrench.encode(stamp, forces, torques),
        codecs.wrench_msgs(frames, forces, torques, stamp),
        wrench.layouts,
        strict=True,
    ):
        cases.append((ours, msg, layout))
    for ours, msg, layout in cases:
        theirs = serialize_message(msg)
        assert len(theirs) == len(ours)
        assert padding_free(layout, theirs) == padding_free(layout, ours)
    for stamp_ in (0, 1, 10**9, MAX_STAMP):
        assert cdr.encode_clock(stamp_) == serialize_message(codecs.clock_msg(stamp_))
        assert cdr.decode_clock(serialize_message(codecs.clock_msg(stamp_))) == stamp_


def test_wrench_special_values_and_round_trip(rng):
    for frame in ('', 'a', 'm1', 'abc', 'm123', 'slave3_', 'node31.xyz'):
        values = rng.permutation(np.resize(SPECIAL, 6))
        msg = codecs.wrench_msgs([frame], values[None, :3], values[None, 3:], MAX_STAMP)[0]
        theirs = serialize_message(msg)
        ours = cdr.encode_wrench(MAX_STAMP, frame, values[:3], values[3:])
        layout = cdr.wrench_layout(frame)
        assert len(ours) == len(theirs) == layout.size
        assert padding_free(layout, theirs) == padding_free(layout, ours)
        for data in (ours, theirs):
            sample = cdr.decode_wrench(data)
            assert (sample.stamp_ns, sample.frame_id) == (MAX_STAMP, frame)
            assert bits(np.concatenate([sample.force, sample.torque])) == bits(values)
        t, f, force, torque = codecs.wrench_from_msg(deserialize_message(ours, type(msg)))
        assert (t, f) == (MAX_STAMP, frame) and bits(force) + bits(torque) == bits(values)


# -- encoders and decoders ----------------------------------------------------------------------
def test_batch_encoders_equal_one_message_at_a_time(rng):
    names = [f'q{i}' for i in range(5)]
    stamps = rng.integers(0, MAX_STAMP, 20)
    p, v, e = rng.standard_normal((3, 20, 5))
    enc = cdr.JointStateEncoder(names)
    rows = enc.encode_batch(stamps, p, v, e)
    assert rows.shape == (20, enc.size)
    for i in range(20):
        assert rows[i].tobytes() == enc.encode(int(stamps[i]), p[i], v[i], e[i])
    zeros = enc.encode_batch(stamps, p)
    assert zeros[3].tobytes() == enc.encode(int(stamps[3]), p[3], None, None)
    wrench = cdr.WrenchEncoder(['m1', 'm10'])
    forces, torques = rng.standard_normal((2, 20, 2, 3))
    per_frame = wrench.encode_batch(stamps, forces, torques)
    for i in range(20):
        assert [r[i].tobytes() for r in per_frame] == wrench.encode(
            int(stamps[i]), forces[i], torques[i]
        )
    clocks = cdr.encode_clock_batch(stamps)
    assert [c.tobytes() for c in clocks] == [cdr.encode_clock(int(s)) for s in stamps]


def test_encoder_accepts_any_float64_input(rng):
    enc = cdr.JointStateEncoder(['a', 'b', 'c'])
    q = rng.standard_normal(6)
    want = enc.encode(5, q[::2].copy(), q[:3].copy(), q[3:].copy())
    assert enc.encode(5, q[::2], list(q[:3]), q[3:].astype('>f8')) == want
    assert enc.encode(np.int64(5), q[::2], q[:3], q[3:]) == want


def test_decoder_remembers_layouts_and_reads_rclpy_padding(rng):
    dec = cdr.Decoder(cdr.JOINT_STATE)
    for k in range(30):
        n = k % 4
        names = [f'j{i}' * (1 + k % 3) for i in range(n)]
        p, v, e = rng.standard_normal((3, n))
        theirs = serialize_message(joint_state(k, names, p, v, e, 'f' * (k % 2)))
        for data in (theirs, cdr.encode_joint_state(k, names, p, v, e, 'f' * (k % 2))):
            s = dec.decode(data)
            assert (s.stamp_ns, s.names, s.frame_id) == (k, tuple(names), 'f' * (k % 2))
            assert bits(s.position) + bits(s.velocity) + bits(s.effort) == bits(
                np.concatenate([p, v, e])
            )
    assert sum(len(v) for v in dec._by_size.values()) <= 4 * 3 * 2  # one per layout
    wrench = cdr.Decoder(cdr.WRENCH_STAMPED)
    sample = wrench.decode(cdr.encode_wrench(7, 'm3', [1.0, 2.0, 3.0]))
    assert sample.frame_id == 'm3' and sample.force.tolist() == [1.0, 2.0, 3.0]
    assert cdr.Decoder(cdr.CLOCK).decode(cdr.encode_clock(9)) == 9


def concatenated(messages, rng):
    """Messages laid end to end with random gaps; returns (buffer, starts, sizes)."""
    parts, starts, pos = [], [], 0
    for data in messages:
        gap = int(rng.integers(0, 40))
        parts.append(bytes(rng.integers(0, 256, gap, dtype=np.uint8)))
        pos += gap
        starts.append(pos)
        parts.append(data)
        pos += len(data)
    sizes = [len(d) for d in messages]
    return np.frombuffer(b''.join(parts), np.uint8), np.array(starts), np.array(sizes)


def test_stream_decoder_equals_per_message_decoding(rng):
    names = ['q0', 'q1', 'q2']
    messages, want = [], []
    for k in range(60):  # frame_id changes the layout, not the columns
        p, v, e = rng.standard_normal((3, 3))
        frame = ['', 'a', 'abcde'][k % 3]
        data = serialize_message(joint_state(k, names, p, v, e, frame))
        if k % 2:
            data = cdr.encode_joint_state(k, names, p, v, e, frame)
        messages.append(data)
        want.append(cdr.decode_joint_state(data))
    buf, starts, sizes = concatenated(messages, rng)
    batch = cdr.StreamDecoder(cdr.JOINT_STATE).decode(buf, starts, sizes)
    assert batch.names == tuple(names)
    assert batch.stamp_ns.tolist() == [s.stamp_ns for s in want]
    for field in cdr.JOINT_STATE_FIELDS:
        assert bits(getattr(batch, field)) == bits([getattr(s, field) for s in want])
    some = cdr.StreamDecoder(cdr.JOINT_STATE, fields=['velocity'], names=['q2', 'q0'])
    part = some.decode(buf, starts, sizes)
    assert part.position is None and part.names == ('q2', 'q0')
    assert bits(part.velocity) == bits([s.velocity[[2, 0]] for s in want])
    frames = ['m1', 'm2', 'm10', '', 'm1']
    wrenches = [cdr.encode_wrench(k, frames[k % 5], rng.standard_normal(3)) for k in range(40)]
    buf, starts, sizes = concatenated(wrenches, rng)
    batch = cdr.StreamDecoder(cdr.WRENCH_STAMPED).decode(buf, starts, sizes)
    got = [(batch.names[f], bits(x)) for f, x in zip(batch.frame, batch.force, strict=True)]
    assert got == [
        (frames[k % 5], bits(cdr.decode_wrench(w).force)) for k, w in enumerate(wrenches)
    ]


def test_layout_decode_batch(rng):
    enc = cdr.JointStateEncoder(['a', 'b'])
    q = rng.standard_normal((10, 2))
    rows = enc.encode_batch(np.arange(10), q)
    stamps, (p, v, e) = enc.layout.decode_batch(rows.tobytes(), np.arange(10) * enc.size)
    assert stamps.tolist() == list(range(10)) and bits(p) == bits(q)
    assert (v == 0).all() and (e == 0).all()
    bad = rows.copy()
    bad[4, 20] ^= 1  # a byte of a name
    with pytest.raises(ValueError, match='message 4 does not match'):
        enc.layout.decode_batch(bad.tobytes(), np.arange(10) * enc.size)


def test_bad_input_is_refused():
    enc = cdr.JointStateEncoder(['a', 'b'])
    for stamp in (-1, MAX_STAMP + 1, 1.5):
        with pytest.raises(ValueError, match='`stamp_ns`'):
            enc.encode(stamp, [1.0, 2.0], [1.0, 2.0], [1.0, 2.0])
    with pytest.raises(ValueError, match=r'`velocity` must have shape \(2,\)'):
        enc.encode(0, [1.0, 2.0], [1.0], [1.0, 2.0])
    with pytest.raises(ValueError, match=r'`position` must have shape \(3, 2\)'):
        enc.encode_batch([0, 1, 2], np.zeros((3, 3)))
    with pytest.raises(ValueError, match='`stamps_ns`'):
        enc.encode_batch([0.5], np.zeros((1, 2)))
    good = enc.encode(0, [1.0, 2.0], [1.0, 2.0], [1.0, 2.0])
    with pytest.raises(ValueError, match='little-endian XCDR1'):
        cdr.decode_joint_state(b'\x00\x00' + good[2:])  # big-endian CDR
    with pytest.raises(ValueError, match='truncated'):
        cdr.decode_joint_state(good[:-9])
    with pytest.raises(ValueError, match='`type_name`'):
        cdr.Decoder('std_msgs/msg/String')
    with pytest.raises(ValueError, match='`fields`'):
        cdr.StreamDecoder(cdr.JOINT_STATE, fields=['q'])


def test_cdr_needs_no_rclpy():
    code = 'import sys, ucm_msgs_py.cdr; print("rclpy" in sys.modules)'
    out = subprocess.run([PY, '-c', code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == 'False'


# -- recordings ---------------------------------------------------------------------------------
NAMES = [f'q{i}' for i in range(7)]
FRAMES = ['m0', 'm16']


def write_codec_run(path, rng, ticks=300, **kwargs):
    """The current embedded path: codecs messages, serialised by rclpy in RunWriter.write."""
    with RunWriter(path, {'ucm_run': {'mode': 'test'}}, **kwargs) as w:
        for k in range(ticks):
            t = k * 10_000_000
            q, v = rng.standard_normal((2, 7))
            u = rng.standard_normal(2)
            w.write('/clock', codecs.clock_msg(t), t)
            w.write('/lattice/state', codecs.state_msg(NAMES, q, v, np.zeros(7), t), t)
            w.write('/lattice/control', codecs.control_msg(FRAMES, u, t), t)
            forces = np.column_stack([u, -u, u])
            for msg in codecs.wrench_msgs(FRAMES, forces, None, t):
                w.write('/lattice/wrench', msg, t)
            w.write(
                '/lattice/energy', codecs.energy_msg(t, {'kinetic': float(q @ q), 'total': k}), t
            )


def write_tick_run(path, rng, ticks=300, per_call=37, **kwargs):
    """The same kind of run through the encoders and RunWriter.write_ticks."""
    state, control = cdr.JointStateEncoder(NAMES), cdr.JointStateEncoder(FRAMES)
    energy, wrench = cdr.JointStateEncoder(['kinetic', 'total']), cdr.WrenchEncoder(FRAMES)
    with RunWriter(path, **kwargs) as w:
        ids = [
            w.register('/clock', cdr.CLOCK),
            w.register('/lattice/state', cdr.JOINT_STATE),
            w.register('/lattice/control', cdr.JOINT_STATE),
            w.register('/lattice/wrench', cdr.WRENCH_STAMPED),
            w.register('/lattice/energy', cdr.JOINT_STATE),
        ]
        for k0 in range(0, ticks, per_call):
            t = np.arange(k0, min(ticks, k0 + per_call)) * 10_000_000
            q, v = rng.standard_normal((2, t.size, 7))
            u = rng.standard_normal((t.size, 2))
            forces = np.stack([u, -u, u], axis=2)
            w0, w1 = wrench.encode_batch(t, forces)
            kin = np.column_stack([np.einsum('ij,ij->i', q, q), np.arange(k0, k0 + t.size)])
            w.write_ticks(
                t,
                [
                    (ids[0], cdr.encode_clock_batch(t)),
                    (ids[1], state.encode_batch(t, q, v)),
                    (ids[2], control.encode_batch(t, effort=u)),
                    (ids[3], w0),
                    (ids[3], w1),
                    (ids[4], energy.encode_batch(t, kin)),
                ],
            )


def assert_columns_equal_read_run(path, **kwargs):
    run = read_run(path)
    cols = read_columns(path, **kwargs)
    assert cols.complete and cols.stop_reason == 'finalised'
    assert set(cols) == set(run.topics)
    for topic, messages in run.topics.items():
        c = cols[topic]
        assert c.count == len(messages) == len(c)
        assert c.log_ns.tolist() == [t for t, _ in messages]
        msgs = [m for _, m in messages]
        if c.type_name == cdr.JOINT_STATE:
            assert c.names == tuple(msgs[0].name)
            assert c.t_ns.tolist() == [codecs.time_to_ns(m.header.stamp) for m in msgs]
            for field in cdr.JOINT_STATE_FIELDS:
                assert bits(getattr(c, field)) == bits([np.array(getattr(m, field)) for m in msgs])
        elif c.type_name == cdr.WRENCH_STAMPED:
            ref = [codecs.wrench_from_msg(m) for m in msgs]
            assert [c.names[f] for f in c.frame] == [r[1] for r in ref]
            assert bits(c.force) == bits([r[2] for r in ref])
            assert bits(c.torque) == bits([r[3] for r in ref])
        else:
            assert c.t_ns.tolist() == [codecs.clock_from_msg(m) for m in msgs]
    return cols


@pytest.mark.parametrize('compression', ['zstd', 'lz4', 'none'])
def test_columns_equal_read_run(tmp_path, rng, compression):
    path = tmp_path / 'run.mcap'
    write_codec_run(path, rng, compression=compression, chunk_size=8192)
    cols = assert_columns_equal_read_run(path)
    assert cols.metadata['ucm_run'] == {'mode': 'test'}
    assert len(cols['/lattice/wrench']) == 600


def test_tick_writer_file_is_read_by_everyone(tmp_path, rng):
    path = tmp_path / 'ticks.mcap'
    write_tick_run(path, rng, chunk_size=4096)
    cols = assert_columns_equal_read_run(path)
    assert {t: len(c) for t, c in cols.items()} == {
        '/clock': 300, '/lattice/state': 300, '/lattice/control': 300,
        '/lattice/wrench': 600, '/lattice/energy': 300,
    }  # fmt: skip
    assert {t: ch.count for t, ch in read_channels(path).items()} == {
        t: len(c) for t, c in cols.items()
    }
    # tick-major order in the file, as K rounds of per-message writes
    with open(path, 'rb') as stream:
        order = [(m.log_time, c.topic) for _, c, m in make_reader(stream).iter_messages()]
    tick = ['/clock', '/lattice/state', '/lattice/control', '/lattice/wrench', '/lattice/wrench']
    assert order[:6] == [(0, t) for t in [*tick, '/lattice/energy']]
    with AnyReader([path]) as reader:
        states = [
            reader.deserialize(raw, conn.msgtype)
            for conn, _, raw in reader.messages()
            if conn.topic == '/lattice/state'
        ]
    assert bits([s.position for s in states]) == bits(cols['/lattice/state'].position)


def test_write_raw_copies_a_recording_exactly(tmp_path, rng):
    a, b = tmp_path / 'a.mcap', tmp_path / 'b.mcap'
    write_codec_run(a, rng)
    with RunWriter(b) as w:
        ids = {}
        for topic, type_name, log_ns, pub_ns, data in iter_raw(a):
            if topic not in ids:
                ids[topic] = w.register(topic, type_name)
            w.write_raw(ids[topic], data, log_ns, pub_ns)
    assert list(iter_raw(a)) == list(iter_raw(b))
    assert_columns_equal_read_run(b)


def test_decimation_selection_and_batches(tmp_path, rng):
    path = tmp_path / 'run.mcap'
    write_codec_run(path, rng, ticks=250, chunk_size=4096)
    full = read_columns(path)
    part = read_columns(
        path,
        ['/lattice/state', '/lattice/wrench'],
        stride={'/lattice/state': 7, '/lattice/wrench': 10},
        fields=['position', 'effort'],
        names={'/lattice/state': ['q5', 'q1']},
    )
    state = part['/lattice/state']
    assert set(part) == {'/lattice/state', '/lattice/wrench'}
    assert state.velocity is None and state.names == ('q5', 'q1') and state.count == 250
    assert bits(state.position) == bits(full['/lattice/state'].position[::7][:, [5, 1]])
    assert state.t_ns.tolist() == full['/lattice/state'].t_ns[::7].tolist()
    wrench = part['/lattice/wrench']  # the two wrenches of a kept tick stay together
    assert bits(wrench.force) == bits(full['/lattice/wrench'].force.reshape(250, 2, 3)[::10])
    capped = read_columns(path, ['/lattice/state'], max_samples=100)['/lattice/state']
    assert len(capped) == 84  # stride ceil(250 / 100) = 3
    pieces = list(iter_batches(path, ['/lattice/state', '/lattice/energy'], batch=64))
    assert max(len(p) for p in pieces) == 64
    for topic in ('/lattice/state', '/lattice/energy'):
        mine = [p for p in pieces if p.topic == topic]
        assert bits(np.concatenate([p.position for p in mine])) == bits(full[topic].position)
        assert np.concatenate([p.log_ns for p in mine]).tolist() == full[topic].log_ns.tolist()


def test_unsorted_log_times_are_sorted_like_read_run(tmp_path, rng):
    path = tmp_path / 'run.mcap'
    enc = cdr.JointStateEncoder(['a'])
    times = rng.permutation(200) * 1000
    with RunWriter(path, chunk_size=2048) as w:
        ch = w.register('/x/state', cdr.JOINT_STATE)
        for t in times.tolist():
            w.write_raw(ch, enc.encode(t, [t * 1.0]), t)
    cols = assert_columns_equal_read_run(path)
    assert cols['/x/state'].log_ns.tolist() == sorted(times.tolist())


def test_reading_errors(tmp_path, rng):
    path = tmp_path / 'run.mcap'
    with RunWriter(path) as w:
        w.write('/x/state', codecs.state_msg(['a'], [1.0], [1.0], None, 0), 0)
        w.write('/x/state', codecs.state_msg(['a', 'b'], [1.0, 2.0], [1.0, 2.0], None, 1), 1)
        w.write('/diag', codecs.clock_msg(3), 3)  # a Clock on a non-ucm topic is fine
        from std_msgs.msg import String

        w.write('/text', String(data='hello'), 4)
    with pytest.raises(ValueError, match='names or array lengths change'):
        read_columns(path, ['/x/state'])
    with pytest.raises(ValueError, match='/text has type'):
        read_columns(path, ['/text'])
    assert set(read_columns(path, ['/diag'])) == {'/diag'}
    with pytest.raises(ValueError, match='`stride`'):
        read_columns(path, stride=0)
    with pytest.raises(ValueError, match='`path`'):
        read_columns(tmp_path / 'missing.mcap')
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(path.read_bytes()[:-30])
    with pytest.raises(ValueError, match='allow_truncated=True'):
        read_columns(cut)


def record_ends(path) -> list[tuple[str, int]]:
    """(topic, file offset of the end of its record) of every message of an uncompressed
    recording, in file order (from its chunk and message indexes)."""
    with open(path, 'rb') as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        topics = {cid: ch.topic for cid, ch in summary.channels.items()}
        out = []
        for index in summary.chunk_indexes:
            stream.seek(index.chunk_start_offset + 9 + 8 * 3 + 4)
            name_len = int.from_bytes(stream.read(4), 'little')
            data_start = index.chunk_start_offset + 9 + 8 * 3 + 4 + 4 + name_len + 8
            stream.seek(data_start)
            raw = stream.read(index.uncompressed_size)
            pos = 0
            while pos < len(raw):
                op, length = raw[pos], int.from_bytes(raw[pos + 1 : pos + 9], 'little')
                if op == 0x05:
                    cid = int.from_bytes(raw[pos + 9 : pos + 11], 'little')
                    out.append((topics[cid], data_start + pos + 9 + length))
                pos += 9 + length
    return out


def test_cut_file_gives_back_the_messages_before_the_cut(tmp_path, rng):
    path = tmp_path / 'run.mcap'
    write_codec_run(path, rng, compression='none', chunk_size=4096)
    full = read_columns(path)
    ends = record_ends(path)
    data = path.read_bytes()
    cut = tmp_path / 'cut.mcap'
    # cuts up to just after the last message; the indexes, metadata and DataEnd follow it
    for where in np.linspace(200, ends[-1][1] + 40, 9).astype(int).tolist():
        cut.write_bytes(data[:where])
        before = [topic for topic, end in ends if end <= where]
        recovery = recover_summary(cut)
        assert not recovery.complete and recovery.file_size == where
        assert recovery.total == len(before)
        for topic in full:
            assert recovery.messages.get(topic, 0) == before.count(topic)
        cols = read_columns(cut, allow_truncated=True)
        assert not cols.complete and cols.bytes_read <= where
        for topic, c in cols.items():
            assert len(c) == before.count(topic)
            for name, arr in c.arrays().items():
                assert (
                    bits(arr) == bits(full[topic].arrays()[name][: len(c)])
                    if (arr.dtype == float)
                    else arr.tolist() == full[topic].arrays()[name][: len(c)].tolist()
                )
    for whole in (path, cut):  # cut: without the last byte, i.e. after DataEnd
        cut.write_bytes(data[:-1])
        recovery = recover_summary(whole)
        assert recovery.complete and recovery.total == len(ends)
        assert recovery.stop_reason == 'finalised'


def test_cut_zstd_file_recovers_a_prefix(tmp_path, rng):
    path = tmp_path / 'run.mcap'
    write_codec_run(path, rng, ticks=600, chunk_size=16384)
    full = read_columns(path)
    data = path.read_bytes()
    with open(path, 'rb') as stream:
        chunks = make_reader(stream).get_summary().chunk_indexes
    cut = tmp_path / 'cut.mcap'
    for index in chunks[1:-1:3]:
        where = index.chunk_start_offset + index.chunk_length // 2  # inside a chunk
        cut.write_bytes(data[:where])
        state = read_columns(cut, ['/lattice/state'], allow_truncated=True)['/lattice/state']
        # every state of the chunks before the cut one, and maybe some of the cut one
        before = int((full['/lattice/state'].log_ns < index.message_start_time).sum())
        assert before <= len(state) < len(full['/lattice/state'])
        assert bits(state.position) == bits(full['/lattice/state'].position[: len(state)])


KILLED_CHILD = textwrap.dedent(
    """
    import os, signal, sys
    import numpy as np
    from ucm_bringup.mcap_writer import RunWriter
    from ucm_msgs_py import cdr
    enc = cdr.JointStateEncoder([f'q{i}' for i in range(101)])
    w = RunWriter(sys.argv[1])
    ch = w.register('/lattice/state', cdr.JOINT_STATE)
    for k in range(2000):
        w.write_raw(ch, enc.encode(k * 1000, np.full(101, float(k))), k * 1000)
    os.kill(os.getpid(), signal.SIGKILL)
    """
)


def test_killed_writer_part_file_is_recovered(tmp_path):
    path = tmp_path / 'run.mcap'
    subprocess.run([PY, '-c', KILLED_CHILD, str(path)], timeout=120)
    part = Path(str(path) + '.part')
    assert part.exists() and not path.exists()
    recovery = recover_summary(part)
    assert not recovery.complete and recovery.channels == {'/lattice/state': cdr.JOINT_STATE}
    state = read_columns(part, allow_truncated=True)['/lattice/state']
    # whole chunks of ~310 states reached the file; the open chunk died with the process
    assert 1000 < len(state) == recovery.messages['/lattice/state'] < 2000
    assert state.t_ns.tolist() == [k * 1000 for k in range(len(state))]
    assert (state.position == np.arange(len(state))[:, None]).all()
    os.remove(part)


def test_fast_writer_arguments(tmp_path):
    path = tmp_path / 'run.mcap'
    with RunWriter(path) as w:
        ch = w.register('/clock', cdr.CLOCK)
        with pytest.raises(ValueError, match='`channel_id` 9'):
            w.write_raw(9, cdr.encode_clock(0), 0)
        with pytest.raises(ValueError, match='`log_time_ns`'):
            w.write_raw(ch, cdr.encode_clock(0), -1)
        with pytest.raises(ValueError, match='`parts` rows'):
            w.write_ticks([0, 1], [(ch, np.zeros((3, 12), np.uint8))])
        with pytest.raises(ValueError, match='`log_times_ns`'):
            w.write_batch(ch, cdr.encode_clock_batch([0]), [0.5])
        w.write_batch(ch, cdr.encode_clock_batch([0, 1]), [0, 1], [5, 6])
        w.write_raw(ch, bytearray(cdr.encode_clock(2)), 2)
        ticks = [(ch, cdr.encode_clock_batch([3, 4]))]
        for bad in ([(2, ch, b'')], [(1, ch, b''), (0, ch, b'')]):
            with pytest.raises(ValueError, match='`after` rows must increase within'):
                w.write_ticks([3, 4], ticks, after=bad)
        # a sparse message after row 0, stamped with that row's times
        w.write_ticks([3, 4], ticks, [7, 8], after=[(0, ch, cdr.encode_clock(9))])
    with pytest.raises(ValueError, match='closed'):
        w.write_raw(ch, cdr.encode_clock(0), 0)
    with open(path, 'rb') as stream:
        got = [
            (m.log_time, m.publish_time, cdr.decode_clock(m.data))
            for _, _, m in make_reader(stream).iter_messages(log_time_order=False)
        ]
    assert got == [(0, 5, 0), (1, 6, 1), (2, 2, 2), (3, 7, 3), (3, 7, 9), (4, 8, 4)]

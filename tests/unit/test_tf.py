"""``/tf`` of a recording (`ucm_msgs_py.tf`, `ucm_bringup.frames`): the bytes are
tf2_msgs/msg/TFMessage as rclpy would serialise it, the vendored schema and hash are Jazzy's
(rosbags' Jazzy type store), each wrench frame sits where the markers draw its body, and
the recorder's ``tf_from`` parameter gives the embedded run's very bytes."""

from __future__ import annotations

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from ucm_bringup import frames
from ucm_dynamics import scenarios
from ucm_msgs_py import markers, schemas, tf

STORE = get_typestore(Stores.ROS2_JAZZY)
#: a controlled scenario of each plant
CONTROLLED = ('ex1_homogeneous', 'gyro_ex1_sine_chain', 'beam_ctrl_ex1_clamp_tip')


def test_the_bytes_are_tfmessages_from_world():
    enc = tf.TFEncoder(['r/m75', 'r/m76'])
    where = [[[150.0, 0, 0], [152.5, 0, 0]], [[1.0, -2.0, 3.0], [4.0, 5.0, -0.0]]]
    rows = enc.encode_batch([1_500_000_000, 2_000_000_001], where)
    assert rows.shape == (2, enc.size)
    for row, stamp, xyz in zip(rows, [(1, 500_000_000), (2, 1)], where, strict=True):
        data = row.tobytes()
        msg = STORE.deserialize_cdr(data, tf.TF_MESSAGE_TYPE)
        assert STORE.serialize_cdr(msg, tf.TF_MESSAGE_TYPE).tobytes() == data
        for transform, child, p in zip(msg.transforms, enc.children, xyz, strict=True):
            assert (transform.header.stamp.sec, transform.header.stamp.nanosec) == stamp
            assert transform.header.frame_id == 'world' and transform.child_frame_id == child
            t, r = transform.transform.translation, transform.transform.rotation
            assert [t.x, t.y, t.z] == p and [r.x, r.y, r.z, r.w] == [0, 0, 0, 1]
    assert enc.encode(2_000_000_001, where[1]) == rows[1].tobytes()


def test_the_vendored_schema_and_hash_are_jazzys():
    assert schemas.type_hash(tf.TF_MESSAGE_TYPE) == STORE.hash_rihs01(tf.TF_MESSAGE_TYPE)
    text = schemas.schema_text(tf.TF_MESSAGE_TYPE)
    assert text.startswith('geometry_msgs/TransformStamped[] transforms\n')
    assert 'MSG: geometry_msgs/TransformStamped' in text and 'MSG: std_msgs/Header' in text


def _marker_points(scenario, q) -> np.ndarray:
    """Every point the plant's markers draw for state q: sphere centres, line and arrow
    points, cylinder centres."""
    shapes = scenario.spec.outputs.markers(scenario, 0.0, q, np.zeros_like(q), np.zeros_like(q))
    out = []
    for item in markers.marker_items(shapes):
        out += [np.asarray(item.position)[None], np.asarray(item.points).reshape(-1, 3)]
    return np.concatenate(out)


@pytest.mark.parametrize('name', CONTROLLED)
def test_each_frame_is_where_the_markers_draw_its_body(name):
    """At moved states, each wrench frame is one of the markers' points, exactly: the
    lattice's ringed masses, the beam's centreline, the gyroscopes' spin axes' tails."""
    sc = scenarios.load(name)
    body = frames.body_frames(sc, 'ucm-0a')
    rng = np.random.default_rng(27)
    q = sc.q0 + 0.3 * rng.standard_normal((3, sc.q0.size))
    where = body.frames(sc, q)
    assert where.shape == (3, len(body.children), 3)
    for qi, frame in zip(q, where, strict=True):
        points = _marker_points(sc, qi)
        for xyz in frame:
            assert (points == xyz).all(axis=1).any(), (xyz, points[:5])


def test_the_frames_follow_the_state():
    """The lattice's frame x is the mass's rest place plus its displacement (x_i = 2 m * i +
    q_i); the beam's node31 is its r, the state's ``node31.r.*`` positions."""
    sc = scenarios.load('ex1_homogeneous')
    body = frames.body_frames(sc, 'ucm-0a')
    assert body.children == ['ucm-0a/m75', 'ucm-0a/m76']
    q = np.stack([sc.q0, sc.q0 + 0.25])
    np.testing.assert_array_equal(body.frames(sc, q)[:, :, 0], [[150.0, 152.0], [150.25, 152.25]])
    beam = scenarios.load('beam_ctrl_ex1_clamp_tip')
    names = list(beam.coordinate_names)
    at = [names.index(f'node31.r.{axis}') for axis in 'xyz']
    q = beam.q0 + np.linspace(0, 1, beam.q0.size)[None] * [[0.0], [1.0]]
    beam_body = frames.body_frames(beam, 'r')
    np.testing.assert_array_equal(beam_body.frames(beam, q)[:, 0], q[:, at])


@pytest.mark.parametrize('name', CONTROLLED)
def test_the_recorder_parameter_gives_the_embedded_bytes(name):
    """``tf_from`` carries the plant's scenario; the recorder's `BodyFrames` reads the
    positions from the state's bytes and writes what the embedded run writes from q."""
    from ucm_msgs_py.run_encoders import PlantEncoders

    sc = scenarios.load(name)
    entries = frames.tf_from_param([('lattice/state', sc)], 'ucm-0a')
    (recorder,) = frames.parse_tf_from(entries, 'ucm-0a').values()
    embedded = frames.body_frames(sc, 'ucm-0a')
    q = sc.q0 + np.arange(2 * sc.q0.size).reshape(2, -1) * 1e-3
    stamps = np.array([0, 10_000_000])
    states = PlantEncoders(sc.coordinate_names, 'ucm-0a').state_encoder.encode_batch(
        stamps, q, q, q
    )
    ok, rows = recorder.from_states(states)
    assert ok.all() and np.array_equal(rows, embedded.rows(stamps, q))
    other = PlantEncoders(sc.coordinate_names, 'ucm-0b').state_encoder.encode_batch(
        stamps, q, q, q
    )
    assert not recorder.from_states(other)[0].any()  # another run's state: no frames


def test_a_bad_tf_from_entry_is_one_line():
    with pytest.raises(ValueError, match='`tf_from` entries must be "state_topic=<scenario'):
        frames.parse_tf_from(['lattice/state={"plant": "nope"'], 'r')
    with pytest.raises(ValueError, match='`tf_from` entries'):
        frames.parse_tf_from(['no topic'], 'r')


def test_a_run_without_wrenches_places_no_frames():
    assert frames.body_frames(scenarios.load('beam_5_locking'), 'ucm-0a') is None
    assert frames.tf_from_param([('beam/state', scenarios.load('beam_5_locking'))], 'r') == ['']
    assert frames.parse_tf_from([], 'r') == {}

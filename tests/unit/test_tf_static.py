"""``/tf_static`` of a recording (`ucm_msgs_py.tf`): the bytes are tf2_msgs/msg/TFMessage as
rclpy would serialise it, the vendored schema and hash are Jazzy's (rosbags' Jazzy type
store), and the recorder's parameter round-trips the frames exactly."""

from __future__ import annotations

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from ucm_bringup import frames
from ucm_dynamics import scenarios
from ucm_msgs_py import schemas, tf

STORE = get_typestore(Stores.ROS2_JAZZY)


def test_the_bytes_are_a_tfmessage_from_world():
    data = tf.encode_tf_static(1_500_000_000, ['r/m75', 'r/m76'], [[150.0, 0, 0], [152.5, 0, 0]])
    msg = STORE.deserialize_cdr(data, tf.TF_MESSAGE_TYPE)
    assert STORE.serialize_cdr(msg, tf.TF_MESSAGE_TYPE).tobytes() == data
    first, second = msg.transforms
    assert (first.header.stamp.sec, first.header.stamp.nanosec) == (1, 500_000_000)
    assert first.header.frame_id == 'world' and second.child_frame_id == 'r/m76'
    assert second.transform.translation.x == 152.5 and second.transform.rotation.w == 1.0


def test_the_vendored_schema_and_hash_are_jazzys():
    assert schemas.type_hash(tf.TF_MESSAGE_TYPE) == STORE.hash_rihs01(tf.TF_MESSAGE_TYPE)
    text = schemas.schema_text(tf.TF_MESSAGE_TYPE)
    assert text.startswith('geometry_msgs/TransformStamped[] transforms\n')
    assert 'MSG: geometry_msgs/TransformStamped' in text and 'MSG: std_msgs/Header' in text


def test_the_recorder_parameter_round_trips_the_frames():
    children, where = frames.static_frames(scenarios.load('ex1_homogeneous'), 'ucm-0a')
    assert children == ['ucm-0a/m75', 'ucm-0a/m76']
    np.testing.assert_array_equal(where, [[150.0, 0, 0], [152.0, 0, 0]])  # x = 2 m * i + q0
    back = tf.parse_frames_param(tf.frames_param(children, where + 1e-13))
    assert back[0] == children and np.array_equal(back[1], where + 1e-13)
    with pytest.raises(ValueError, match='`tf_static` entries must be "child x y z"'):
        tf.parse_frames_param(['m75 1 2'])


def test_a_plant_without_wrenches_places_no_frames():
    assert frames.static_frames(scenarios.load('beam_5_locking'), 'ucm-0a') is None
    assert frames.static_frames_param([scenarios.load('beam_5_locking')], 'ucm-0a') == ['']

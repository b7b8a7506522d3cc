"""The embedded run's CDR writer (`embedded.SampleWriter`) writes exactly the messages of
`embedded.sample_messages` (the nodes' views through rclpy messages), for every plant."""

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message

from ucm_bringup.embedded import SampleWriter, sample_messages
from ucm_bringup.mcap_reader import iter_raw
from ucm_bringup.mcap_writer import RunWriter
from ucm_dynamics import scenarios
from ucm_msgs_py import schemas


@pytest.mark.parametrize(
    'name', ['ex1_homogeneous', 'gyro_ex2_incidence', 'beam_ctrl_ex2_pin_two_nodes']
)
def test_cdr_samples_equal_the_message_path(name, tmp_path):
    sc = scenarios.load(name)
    rng = np.random.default_rng(1)
    q = sc.q0 + 1e-3 * rng.normal(size=sc.q0.size)
    v = sc.v0 + 1e-3 * rng.normal(size=sc.q0.size)
    u = rng.normal(size=sc.q0.size)
    path = tmp_path / 'fast.mcap'
    with RunWriter(path) as writer:
        fast = SampleWriter(sc, writer, 'run42')
        fast.write(0.25, q, v, u, True)
        fast.write(0.5, q, v, -u, False)
    got = [
        (topic, deserialize_message(raw, schemas.message_class(type_name)))
        for topic, type_name, _, _, raw in iter_raw(path)
        if topic != '/tf'
    ]  # fmt: skip  (the frames: tests/unit/test_tf.py)
    expected = sample_messages(sc, 0.25, q, v, u, True, 'run42')
    expected += sample_messages(sc, 0.5, q, v, -u, False, 'run42')
    key = [topic for topic, _ in expected]
    assert sorted(topic for topic, _ in got) == sorted(key)
    for topic in set(key):
        mine = [m for t, m in got if t == topic]
        # through the wire format on both sides (float32 fields such as marker colours)
        theirs = [deserialize_message(serialize_message(m), type(m)) for t, m in expected
                  if t == topic]  # fmt: skip
        assert mine == theirs, topic

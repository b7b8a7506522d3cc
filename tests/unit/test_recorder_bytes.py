"""The recorder's in-place reads and its /clock bytes against rclpy's own serialization, and
the Fast DDS profile every ucm process gets (docs/ros_graph.md, "Start", "Recorder
throughput")."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pytest
from rclpy.serialization import serialize_message

from ucm_bringup.record import own_frame_id_cdr
from ucm_msgs_py import cdr, codecs
from ucm_nodes import dds

_NS = 1_000_000_000
# the edges of builtin_interfaces/Time as ucm stamps use it, and values in between
STAMPS = [0, 1, _NS - 1, _NS, 10 * _NS + 1, 123_456_789_012_345, (2**31 - 1) * _NS + _NS - 1]


@pytest.mark.parametrize('stamp', STAMPS)
def test_the_recorded_clock_is_what_rclpy_serializes(stamp):
    # the recorder writes /clock from the state's stamp with cdr.encode_clock
    data = cdr.encode_clock(stamp)
    assert data == serialize_message(codecs.clock_msg(stamp))
    assert cdr.decode_clock(data) == stamp
    assert len(data) == len(cdr.clock_layout().template)


def test_the_recorded_clock_on_random_stamps():
    rng = np.random.default_rng(7)
    for stamp in rng.integers(0, (2**31 - 1) * _NS, size=200).tolist():
        assert cdr.encode_clock(stamp) == serialize_message(codecs.clock_msg(stamp))


@pytest.mark.parametrize('run_id', ['ucm-1251f307893d', 'x', 'ü-run'])
def test_own_frame_id_bytes_follow_the_stamp_of_a_state(run_id):
    names = ['m1', 'm2']
    msg = codecs.state_msg(names, np.ones(2), np.ones(2), np.zeros(2), 5 * _NS, run_id)
    data = serialize_message(msg)
    own = own_frame_id_cdr(run_id)
    assert data[12 : 12 + len(own)] == own
    assert codecs.frame_id_from_cdr(data) == run_id
    # another run's id of the same length, and a prefix of ours, do not match
    other = serialize_message(
        codecs.state_msg(names, np.ones(2), np.ones(2), np.zeros(2), 0, run_id[::-1] + 'z')
    )
    assert other[12 : 12 + len(own)] != own
    prefix = serialize_message(
        codecs.state_msg(names, np.ones(2), np.ones(2), np.zeros(2), 0, run_id[:-1])
    )
    assert prefix[12 : 12 + len(own)] != own


def test_every_process_gets_the_ucm_dds_profile_unless_one_is_set():
    env: dict[str, str] = {}
    assert dds.use_ucm_dds_profile(env) == dds.DDS_PROFILE
    assert env[dds.PROFILES_VARIABLE] == dds.DDS_PROFILE
    mine = {dds.PROFILES_VARIABLE: 'mine.xml'}
    assert (
        dds.use_ucm_dds_profile(mine) == 'mine.xml' and mine[dds.PROFILES_VARIABLE] == 'mine.xml'
    )


def test_the_profile_shortens_announcements_and_heartbeats_and_sets_nothing_else():

    ns = {'d': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
    root = ET.parse(dds.DDS_PROFILE).getroot()
    (participant,) = root.findall('d:participant', ns)
    assert participant.get('is_default_profile') == 'true'
    rtps = participant.find('d:rtps', ns)
    assert [child.tag.split('}')[1] for child in rtps] == ['builtin']  # no transports
    config = rtps.find('d:builtin/d:discovery_config', ns)
    initial = config.find('d:initialAnnouncements', ns)
    count = int(initial.find('d:count', ns).text)
    period = int(initial.find('d:period/d:nanosec', ns).text) * 1e-9
    lease = int(config.find('d:leaseAnnouncement/d:nanosec', ns).text) * 1e-9
    # announced for >= 1 s at start, then at least every 0.5 s (Fast DDS: 5 x 0.1 s, 3 s)
    assert count * period >= 1.0 and lease <= 0.5
    assert int(config.find('d:leaseDuration/d:sec', ns).text) > 4 * lease
    # every writer: heartbeat (repair of a missed sample) every 0.1 s instead of 3 s, none
    # piggybacked on the data, NACKs suppressed 10 ms (docs/ros_graph.md, "Cost per tick")
    (writer,) = root.findall('d:data_writer', ns)
    assert writer.get('is_default_profile') == 'true'
    assert [child.tag.split('}')[1] for child in writer] == ['qos', 'times']
    assert [child.tag.split('}')[1] for child in writer.find('d:qos', ns)] == [
        'disable_heartbeat_piggyback'
    ]
    assert writer.find('d:qos/d:disable_heartbeat_piggyback', ns).text == 'true'
    times = writer.find('d:times', ns)
    assert [child.tag.split('}')[1] for child in times] == [
        'heartbeatPeriod',
        'nackSupressionDuration',
    ]

    def seconds(element):
        return int(element.find('d:sec', ns).text) + int(element.find('d:nanosec', ns).text) * 1e-9

    assert seconds(times.find('d:heartbeatPeriod', ns)) == pytest.approx(0.1)
    assert seconds(times.find('d:nackSupressionDuration', ns)) == pytest.approx(0.01)
    assert len(root) == 2  # a participant and a writer profile, nothing else

"""The ROS recorder's ``/clock`` (docs/messages.md, "Recorder"): in lockstep written from the
state's stamps (the recorder does not read ``/clock``), in realtime recorded as received;
both recordings read by two independent readers (rosbags, mcap_ros2)."""

from __future__ import annotations

from graph_helpers import PERIOD, small_scenario
import numpy as np
import pytest

from ucm_bringup.launch import run_graph

pytestmark = pytest.mark.ros

_NS = 1_000_000_000


def _read_two_ways(path) -> dict[str, list[int]]:
    """Topic -> header/clock stamps [ns] as rosbags reads them; mcap_ros2 must decode every
    message to the same stamps, and the MCAP log time of stamped messages is that stamp."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.highlevel import AnyReader

    def stamp_of(msg) -> int:
        if hasattr(msg, 'transforms'):  # /tf: every transform of an instant carries its stamp
            t = msg.transforms[0].header.stamp
            assert {(x.header.stamp.sec, x.header.stamp.nanosec) for x in msg.transforms} == {
                (t.sec, t.nanosec)
            }
        else:
            t = msg.clock if hasattr(msg, 'clock') else msg.header.stamp
        return t.sec * _NS + t.nanosec

    by_rosbags: dict[str, list[int]] = {}
    with AnyReader([path]) as reader:
        for conn, _, raw in reader.messages():
            if conn.msgtype.endswith('MarkerArray'):  # no header of its own
                continue
            by_rosbags.setdefault(conn.topic, []).append(
                stamp_of(reader.deserialize(raw, conn.msgtype))
            )
    by_mcap: dict[str, list[int]] = {}
    with open(path, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        for _, channel, message, msg in reader.iter_decoded_messages():
            if channel.topic.endswith('markers'):
                continue
            by_mcap.setdefault(channel.topic, []).append(stamp_of(msg))
            if channel.topic in ('/clock', '/lattice/state', '/tf'):
                assert message.log_time == stamp_of(msg)
    assert {t: sorted(v) for t, v in by_mcap.items()} == {
        t: sorted(v) for t, v in by_rosbags.items()
    }
    return by_rosbags


def test_lockstep_clock_is_written_from_the_state_stamps(tmp_path):
    ticks = 20
    summary = run_graph(
        small_scenario(), mode='lockstep', out=tmp_path / 'ls.mcap', duration=ticks * PERIOD,
        control_period=PERIOD, show_progress=False,
    )  # fmt: skip
    assert summary.ok, (summary.failed, summary.reason)
    stamps = _read_two_ways(summary.out)
    expected = [k * round(PERIOD * _NS) for k in range(ticks + 1)]
    assert stamps['/lattice/state'] == expected
    assert stamps['/clock'] == expected  # one /clock per tick, exactly the ticks of the states
    # the clock's CDR bytes, as the sim clock publishes them: the file's /clock messages
    # deserialize through rclpy to the same stamps (rosgraph_msgs/Clock)
    from mcap.reader import make_reader
    from rclpy.serialization import deserialize_message
    from rosgraph_msgs.msg import Clock

    with open(summary.out, 'rb') as stream:
        raw = [m.data for _, _, m in make_reader(stream).iter_messages(topics=['/clock'])]
    assert [deserialize_message(d, Clock).clock.nanosec for d in raw[:3]] == expected[:3]


@pytest.mark.parametrize('mode', ['lockstep', 'realtime'])
def test_the_recorder_reads_clock_only_in_realtime(mode):
    from ucm_bringup.launch import RunConfig, graph_nodes, graph_parameters

    sc = small_scenario()
    nodes = graph_nodes(sc, record=True)
    params = graph_parameters(
        sc, nodes, RunConfig(mode=mode), duration=1.0, control_period=PERIOD, out=None
    )
    recorder, clock = params['ucm_recorder'], params['sim_clock']
    readers = 1 if mode == 'lockstep' else 2  # the plant (and the recorder)
    assert f'/clock={readers}' in clock['wait_subscribers']
    assert recorder['clock_from'] == ('lattice/state' if mode == 'lockstep' else '')
    assert '/clock' in recorder['topics']


def test_realtime_recorder_reads_clock(tmp_path):
    summary = run_graph(
        small_scenario(), mode='realtime', out=tmp_path / 'rt.mcap', duration=0.5,
        control_period=PERIOD, real_time_factor=1.0, show_progress=False,
    )  # fmt: skip
    assert summary.ok, (summary.failed, summary.reason)
    stamps = _read_two_ways(summary.out)
    clock = np.array(stamps['/clock'])
    # received from the sim clock: ticks on the period grid, strictly increasing, from 0 to
    # the end; the states are integrated to (a subset of) those ticks
    assert clock[0] == 0 and clock[-1] == round(0.5 * _NS)
    assert np.all(np.diff(clock) > 0) and np.all(clock % round(PERIOD * _NS) == 0)
    assert set(stamps['/lattice/state']) <= set(clock.tolist())

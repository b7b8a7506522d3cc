"""Times of a recording (docs/messages.md, "MCAP layout"): in a sim-time recording every
message is logged at the sim time of its instant, the same for every topic of one instant,
and published then (``publish_time == log_time``); lockstep (the recorder node) and
embedded (in-process writer) alike, on all three plants."""

from __future__ import annotations

from graph_helpers import small_scenario
from mcap.reader import make_reader
import pytest

from ucm_bringup.embedded import run_embedded
from ucm_bringup.launch import run_graph
from ucm_dynamics import scenarios
from ucm_msgs_py import codecs, markers, topics

pytestmark = pytest.mark.ros

#: (scenario, overrides, duration [s], control period [s]): a few ticks of each plant
PLANTS = {
    'lattice': (None, {}, 1.0, 0.01),
    'gyros': ('gyro_ex1_sine_chain', {}, 0.2, 0.01),
    'beam': ('beam_ctrl_ex1_clamp_tip', {}, 0.004, 0.001),
}


def _scenario(plant: str):
    name, overrides, duration, period = PLANTS[plant]
    sc = small_scenario() if name is None else scenarios.load(name, overrides)
    return sc, duration, period


def _record(plant: str, mode: str, path):
    sc, duration, period = _scenario(plant)
    if mode == 'embedded':
        run_embedded(sc, path, duration=duration, control_period=period)
        return path
    summary = run_graph(
        sc, mode='lockstep', out=path, duration=duration, control_period=period,
        show_progress=False,
    )  # fmt: skip
    assert summary.ok, (summary.failed, summary.reason)
    return summary.out


def path_of(tmp_path, plant: str, mode: str):
    return tmp_path / f'{plant}_{mode}.mcap'


def _assert_every_wrench_frame_is_placed(path) -> None:
    """Each wrench's ``header.frame_id`` is the child of a transform from ``world`` on
    ``/tf_static`` (decoded from the file's own schema by mcap_ros2), at the body's place."""
    from mcap_ros2.decoder import DecoderFactory

    wrench_frames, placed = set(), {}
    with open(path, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _, channel, message, msg in reader.iter_decoded_messages():
            if channel.topic.endswith('/wrench'):
                wrench_frames.add(msg.header.frame_id)
            elif channel.topic == '/tf_static':
                # at the start, transient local as tf2's static broadcaster offers it
                assert message.log_time == 0
                assert 'durability: transient_local' in channel.metadata['offered_qos_profiles']
                for transform in msg.transforms:
                    assert transform.header.frame_id == 'world'
                    placed[transform.child_frame_id] = transform.transform.translation
    assert wrench_frames and wrench_frames <= set(placed), (wrench_frames, placed)


def _times(path) -> list[tuple[str, str, int, int, int | None]]:
    """(topic, type, log_time, publish_time, stamp or None) of every message."""
    rows = []
    with open(path, 'rb') as stream:
        for schema, channel, message in make_reader(stream).iter_messages():
            if schema.name == topics.MARKERS_TYPE:
                stamp = markers.stamp_from_cdr(message.data)
            elif schema.name in codecs.STAMP_FIRST_TYPES:
                stamp = codecs.stamp_from_cdr(message.data)
            else:
                stamp = None
            rows.append(
                (channel.topic, schema.name, message.log_time, message.publish_time, stamp)
            )
    return rows


@pytest.mark.parametrize('mode', ['lockstep', 'embedded'])
@pytest.mark.parametrize('plant', sorted(PLANTS))
def test_every_message_is_logged_and_published_at_its_instant(plant, mode, tmp_path):
    rows = _times(_record(plant, mode, path_of(tmp_path, plant, mode)))
    seen = {topic for topic, *_ in rows}
    assert topics.markers_topic(plant) in seen
    assert f'/{plant}/state' in seen and '/clock' in seen
    for topic, type_name, log, publish, stamp in rows:
        where = f'{topic} [{type_name}] at log time {log} ns'
        assert publish == log, where
        if stamp is not None:
            assert log == stamp, where
    _assert_every_wrench_frame_is_placed(path_of(tmp_path, plant, mode))
    # one instant, one log time: each marker frame is logged with the state of its instant
    states = {log for topic, _, log, _, _ in rows if topic == f'/{plant}/state'}
    frames = [log for topic, _, log, _, _ in rows if topic == topics.markers_topic(plant)]
    assert frames and set(frames) <= states


def test_the_recorder_line_names_no_staging_file(tmp_path, capfd):
    """Under the launcher the recorder writes a staging file (`output_path.recording_path`)
    that the launcher moves to its name: its last line names none, the launcher's the file."""
    sc, _, period = _scenario('lattice')
    summary = run_graph(
        sc, mode='lockstep', out=tmp_path / 'named.mcap', duration=0.1, control_period=period,
        show_progress=False,
    )  # fmt: skip
    assert summary.ok, (summary.failed, summary.reason)
    err = capfd.readouterr().err
    (line,) = [x for x in err.splitlines() if 'ucm_recorder: wrote' in x]
    assert summary.run_id not in line and '.mcap' not in line, line


def test_lockstep_and_embedded_write_the_same_frames(tmp_path):
    """One function gives the recorder's parameter and the embedded run's message: the same
    ``/tf_static`` bytes for one run id."""
    sc, _, period = _scenario('lattice')
    run_id = 'ucm-000000000027'
    embedded = run_embedded(sc, tmp_path / 'e.mcap', duration=0.1, control_period=period,
                            run_id=run_id)  # fmt: skip
    summary = run_graph(
        sc, mode='lockstep', out=tmp_path / 'l.mcap', duration=0.1, control_period=period,
        show_progress=False, run_id=run_id,
    )  # fmt: skip
    assert summary.ok, (summary.failed, summary.reason)

    def static(path) -> list[bytes]:
        with open(path, 'rb') as stream:
            reader = make_reader(stream)
            return [m.data for _, _, m in reader.iter_messages(topics=['/tf_static'])]

    assert len(static(embedded)) == 1 and static(embedded) == static(summary.out)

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


#: one run id for both modes of a plant: the frames' names, so their bytes, are comparable
RUN_ID = 'ucm-000000000027'


def _record(plant: str, mode: str, path):
    sc, duration, period = _scenario(plant)
    if mode == 'embedded':
        run_embedded(sc, path, duration=duration, control_period=period, run_id=RUN_ID)
        return path
    summary = run_graph(
        sc, mode='lockstep', out=path, duration=duration, control_period=period,
        show_progress=False, run_id=RUN_ID,
    )  # fmt: skip
    assert summary.ok, (summary.failed, summary.reason)
    return summary.out


@pytest.fixture(scope='module')
def recordings(tmp_path_factory):
    """``recordings(plant, mode)``: the path of that run's recording, made once."""
    tmp, made = tmp_path_factory.mktemp('times'), {}

    def get(plant: str, mode: str):
        if (plant, mode) not in made:
            made[plant, mode] = _record(plant, mode, tmp / f'{plant}_{mode}.mcap')
        return made[plant, mode]

    return get


def _body_place(plant: str, state, body: str) -> tuple:
    """Where a wrench's body (``m75``, ``node31``, ``slave1``) is in a recorded state (its
    names and positions), from the state alone: a lattice mass at 2 m * i + q_i, a beam
    node at its r (the state's ``node<j>.r.*``); a gyroscope's support x = 1.5 m * i does
    not move (the markers' places: tests/unit/test_tf.py)."""
    names, q = list(state.name), list(state.position)
    if plant == 'lattice':
        return (2.0 * int(body[1:]) + q[names.index(body)], 0.0, 0.0)
    if plant == 'beam':
        return tuple(q[names.index(f'{body}.r.{axis}')] for axis in 'xyz')
    return (1.5 * int(body[5:]), 0.0, 0.0)


def _assert_every_wrench_is_placed_at_its_body(plant: str, path) -> None:
    """At every recorded instant, each wrench's ``header.frame_id`` is the child of a
    transform from ``world`` on ``/tf`` (decoded from the file's own schema by mcap_ros2),
    stamped and logged at that instant, at the body's place in that instant's state."""
    from mcap_ros2.decoder import DecoderFactory

    wrenches, placed, states = {}, {}, {}
    with open(path, 'rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _, channel, message, msg in reader.iter_decoded_messages():
            if channel.topic.endswith('/wrench'):
                wrenches.setdefault(message.log_time, set()).add(msg.header.frame_id)
            elif channel.topic.endswith('/state'):
                states[message.log_time] = msg
            elif channel.topic == '/tf':
                assert 'durability: volatile' in channel.metadata['offered_qos_profiles']
                assert message.log_time == message.publish_time
                for transform in msg.transforms:
                    stamp = transform.header.stamp
                    assert stamp.sec * 10**9 + stamp.nanosec == message.log_time
                    assert transform.header.frame_id == 'world'
                    t = transform.transform.translation
                    key = (message.log_time, transform.child_frame_id)
                    placed[key] = (t.x, t.y, t.z)
    assert wrenches and set(wrenches) == set(states), 'one wrench set per recorded state'
    for log_time, frame_ids in wrenches.items():
        for frame_id in frame_ids:
            body = _body_place(plant, states[log_time], frame_id.rpartition('/')[2])
            assert placed[log_time, frame_id] == body, (log_time, frame_id)
    assert len(placed) == sum(len(f) for f in wrenches.values())  # no other frames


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
def test_every_message_is_logged_and_published_at_its_instant(plant, mode, recordings):
    rows = _times(recordings(plant, mode))
    seen = {topic for topic, *_ in rows}
    assert topics.markers_topic(plant) in seen
    assert f'/{plant}/state' in seen and '/clock' in seen
    for topic, type_name, log, publish, stamp in rows:
        where = f'{topic} [{type_name}] at log time {log} ns'
        assert publish == log, where
        if stamp is not None:
            assert log == stamp, where
    _assert_every_wrench_is_placed_at_its_body(plant, recordings(plant, mode))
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


@pytest.mark.parametrize('plant', sorted(PLANTS))
def test_lockstep_and_embedded_write_the_same_frames(plant, recordings):
    """The recorder computes ``/tf`` from each state it receives, the embedded run from each
    state it integrates: the same bytes, one message per recorded state."""
    embedded = _messages(recordings(plant, 'embedded'), '/tf')
    assert len(embedded) == len(_messages(recordings(plant, 'embedded'), f'/{plant}/state')) > 1
    assert _messages(recordings(plant, 'lockstep'), '/tf') == embedded


def _messages(path, topic: str) -> list[bytes]:
    with open(path, 'rb') as stream:
        return [m.data for _, _, m in make_reader(stream).iter_messages(topics=[topic])]

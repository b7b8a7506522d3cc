"""Issue 11, items 3 and 8 and the low list: bad input is refused before anything starts,
an existing recording is never lost, no traceback reaches the user.

The issue's probes: ``--real-time-factor -1`` was caught by the clock after the graph had
started and left a good ``p.mcap`` with 0 messages; ``record_period`` > duration ran with a
wrong summary; several bad inputs printed tracebacks.
"""

from __future__ import annotations

import pytest
from reliability_helpers import SMALL, SMALL_SET, cli_env, good_recording, one_line_error, ucm

from ucm_bringup import analysis, cli
from ucm_bringup.embedded import run_embedded
from ucm_bringup.launch import EXIT_NODE_FAILED, run_graph
from ucm_dynamics import scenarios

pytestmark = [pytest.mark.reliability]


@pytest.fixture
def good(tmp_path):
    """A finalised recording the user wants to keep: path and its bytes."""
    return good_recording(tmp_path)


def test_a_refused_run_leaves_the_previous_recording_as_it_was(good):
    path, data = good
    proc = ucm('run', 'ex1_homogeneous', '--mode', 'realtime', '--real-time-factor', '-1',
               '--duration', '2', '--out', path, '--force', *SMALL_SET)  # fmt: skip
    one_line_error(proc, '`--real-time-factor` must be a positive number, got -1')
    assert path.read_bytes() == data


def test_an_existing_recording_is_replaced_only_with_force(good):
    path, data = good
    proc = ucm('run', 'ex1_homogeneous', '--mode', 'embedded', '--duration', '0.3',
               '--out', path, *SMALL_SET)  # fmt: skip
    one_line_error(proc, 'exists; pass --force')
    assert path.read_bytes() == data
    proc = ucm('run', 'ex1_homogeneous', '--mode', 'embedded', '--duration', '0.3',
               '--out', path, '--force', *SMALL_SET)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert analysis.load_recording(path).t[-1] == pytest.approx(0.3)
    assert sorted(p.name for p in path.parent.iterdir()) == ['p.mcap']


@pytest.mark.ros
def test_a_run_that_fails_before_recording_keeps_the_existing_file(good):
    """The plant refuses its parameters after the recorder has started: the recorder's file
    holds no state, so ``out`` (the previous recording) is not touched."""
    path, data = good
    summary = run_graph(
        scenarios.load('ex1_homogeneous', SMALL),
        out=path,
        duration=1.0,
        control_period=0.01,
        node_overrides={'lattice': {'lattice.n': 0}},
        show_progress=False,
    )
    assert summary.exit_code == EXIT_NODE_FAILED and summary.failed == 'plant'
    assert summary.out is None
    assert path.read_bytes() == data
    assert sorted(p.name for p in path.parent.iterdir()) == ['p.mcap']
    for label, lines in summary.logs.items():  # siblings stopped without a traceback
        assert not any('Traceback' in line or 'KeyboardInterrupt' in line for line in lines), (
            label,
            lines,
        )


@pytest.mark.parametrize(
    ('args', 'needle'),
    [
        (['--mode', 'realtime', '--real-time-factor', '0'], '`--real-time-factor`'),
        (['--mode', 'realtime', '--real-time-factor', 'nan'], '`--real-time-factor`'),
        (['--control-period', '0'], '`run.control_period`'),
        (['--control-period', '-0.01'], '`run.control_period`'),
        (['--control-period', '5'], 'must not exceed'),
        (['--duration', '0'], '`run.duration`'),
        (['--timeout', '0'], '`--timeout`'),
        (['--timeout', 'inf'], '`--timeout`'),
        (['--mode', 'embedded', '--set', 'run.record_period=2'], '`run.record_period` (2 s)'),
        (['--set', 'run.record_period=2'], 'must not exceed the duration'),
        (['--mode', 'embedded', '--set', 'lattice.n=100000', '--duration', '100000'],
         'the recording will not fit'),
    ],
)  # fmt: skip
def test_every_value_is_checked_before_anything_starts(tmp_path, args, needle):
    out = tmp_path / 'never.mcap'
    base = ['--duration', '1'] if '--duration' not in args else []
    proc = ucm('run', 'ex1_homogeneous', *SMALL_SET, *base, *args, '--out', out)
    one_line_error(proc, needle)  # no graph started: no domain was leased
    assert not any(tmp_path.iterdir())


def test_record_period_longer_than_the_run_is_refused_in_embedded_mode(tmp_path):
    """Issue item 8: 2 states and a wrong summary ('control onset never', peak 2.1e-6 N)."""
    proc = ucm('run', 'ex1_homogeneous', '--mode', 'embedded', '--duration', '20',
               '--set', 'run.record_period=25', '--out', tmp_path / 'x.mcap')  # fmt: skip
    one_line_error(proc, '`run.record_period` (25 s) must not exceed the duration (20 s)')


def _garbage(tmp_path):
    (tmp_path / 'garbage.mcap').write_text('not a recording\n')
    return tmp_path / 'garbage.mcap'


def _empty(tmp_path):
    (tmp_path / 'empty.mcap').write_bytes(b'')
    return tmp_path / 'empty.mcap'


def _truncated(tmp_path):
    sc = scenarios.load('ex1_homogeneous', {**SMALL, 'run.duration': 0.5})
    full = run_embedded(sc, tmp_path / 'full.mcap').read_bytes()
    (tmp_path / 'cut.mcap').write_bytes(full[: len(full) // 2])
    return tmp_path / 'cut.mcap'


def _foreign(tmp_path):
    from mcap.writer import Writer

    with open(tmp_path / 'foreign.mcap', 'wb') as stream:
        writer = Writer(stream)
        writer.start(profile='', library='a json tool')
        schema = writer.register_schema('foo.Bar', 'jsonschema', b'{"type": "object"}')
        channel = writer.register_channel('/foo', 'json', schema)
        writer.add_message(channel, 1, b'{"x": 1}', 1)
        writer.finish()
    return tmp_path / 'foreign.mcap'


@pytest.mark.parametrize(
    ('make', 'needle'),
    [
        (_garbage, 'not an MCAP file'),
        (_empty, 'an empty file'),
        (_truncated, 'not finalised'),
        (_foreign, 'no topic of a ROS 2 type'),
    ],
)
def test_replay_of_a_file_it_cannot_replay_is_one_line(tmp_path, make, needle):
    path = make(tmp_path)
    proc = ucm('replay', path, '--rate', '0', timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert 'Traceback' not in proc.stderr
    lines = [line for line in proc.stderr.strip().splitlines() if 'skipping' not in line]
    assert len(lines) == 1 and lines[0].startswith('ucm replay: cannot replay'), proc.stderr
    assert needle in lines[0]


def test_no_traceback_for_bad_paths(tmp_path, good, capsys):
    path, _ = good
    blocker = tmp_path / 'a_file'
    blocker.write_text('x')
    proc = ucm('run', 'ex1_homogeneous', '--mode', 'embedded', '--duration', '0.2',
               '--out', blocker / 'x.mcap', *SMALL_SET)  # fmt: skip
    one_line_error(proc, 'is not a directory')
    proc = ucm('analyze', path, '--csv', tmp_path / 'missing' / 'states.csv')
    one_line_error(proc, 'does not exist')
    assert proc.stdout == ''  # refused before the summary
    proc = ucm('analyze', tmp_path)
    one_line_error(proc, 'is a directory, not a recording')
    # the summary after the output was deleted (the run's directory removed meanwhile)
    assert cli._print_summary(tmp_path / 'gone' / 'run.mcap') == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'is gone' in err[0]


@pytest.mark.parametrize('value', ['high', '-3', '20'])
def test_a_bad_recorder_niceness_is_refused_before_the_graph_starts(tmp_path, value):
    env = {**cli_env(), 'UCM_RECORDER_NICE': value}
    proc = ucm('run', 'ex1_homogeneous', '--duration', '0.1', '--out', tmp_path / 'r.mcap',
               env=env)  # fmt: skip
    one_line_error(proc, '`UCM_RECORDER_NICE` must be an integer in 0..19')
    assert not any(tmp_path.iterdir())


def test_an_unfinalised_recording_is_kept_only_if_it_holds_a_state(good, tmp_path):
    """What the launcher keeps of a recorder that was stopped before it finalised: nothing
    for a file its writes never reached (empty, the magic alone), the file once it holds a
    state (`ucm recover` salvages it)."""
    from ucm_bringup.launch import _salvageable_states

    data = good[1]
    part = tmp_path / 'r.mcap.part'
    for head in (b'', data[:8], data[:16]):
        part.write_bytes(head)
        assert _salvageable_states(part, '/lattice/state') == 0
    part.write_bytes(data[: len(data) // 2])  # cut inside the data: the states before the cut
    assert _salvageable_states(part, '/lattice/state') > 0

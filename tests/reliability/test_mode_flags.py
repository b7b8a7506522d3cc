"""Issue 23, item 13: a flag the run's mode would ignore is refused, naming it.

The issue's probe: ``ucm run ... --mode embedded`` with ``--namespace``, ``--timeout``,
``--real-time-factor`` or ``--discovery`` ran and exited 0, the flag silently ignored (so did
``--real-time-factor`` in lockstep). Now each is one line naming the flag and the modes it
applies to, exit 2, before anything starts or is written.
"""

from __future__ import annotations

import os

import pytest
from reliability_helpers import SMALL_SET, one_line_error, ucm

from ucm_bringup.mcap_reader import read_channels

pytestmark = [pytest.mark.reliability]

GRAPH = 'lockstep and realtime'


@pytest.mark.parametrize(
    ('mode', 'flag', 'modes'),
    [
        ('embedded', ['--timeout', '3'], GRAPH),
        ('embedded', ['--namespace', 'robot1'], GRAPH),
        ('embedded', ['--discovery', 'subnet'], GRAPH),
        ('embedded', ['--single-process'], GRAPH),
        ('embedded', ['--start-paused'], GRAPH),
        ('embedded', ['--ready-timeout', '90'], GRAPH),
        ('embedded', ['--real-time-factor', '2'], 'realtime'),
        ('lockstep', ['--real-time-factor', '2'], 'realtime'),
    ],
)
def test_a_flag_the_mode_ignores_is_refused_in_one_line(tmp_path, mode, flag, modes):
    out = tmp_path / 'never.mcap'
    proc = ucm('run', 'ex1_homogeneous', '--mode', mode, '--duration', '1', *SMALL_SET,
               *flag, '--out', out)  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.splitlines() == [
        f'ucm: error: `{flag[0]}` applies to --mode {modes} only, not to --mode {mode}'
    ]
    assert proc.stdout == '' and not any(tmp_path.iterdir())


def test_the_graph_flags_still_work_in_their_mode(tmp_path):
    """Given in a graph mode, the flags reach the run (the namespace is in the recording)."""
    out = tmp_path / 'run.mcap'
    proc = ucm('run', 'ex1_homogeneous', '--duration', '0.5', *SMALL_SET, '--timeout', '10',
               '--namespace', 'robot1', '--discovery', 'localhost', '--out', out)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert '/robot1/lattice/state' in read_channels(out)
    # the Foxglove hint names the namespaced markers topic (the one in the recording)
    assert 'topic /robot1/lattice/markers (README.md' in proc.stdout, proc.stdout[-1000:]
    assert '/robot1/lattice/markers' in read_channels(out)


@pytest.mark.parametrize('value', ['abc', '0', '-5', 'nan'])
def test_a_bad_ready_timeout_from_the_environment_is_refused_in_one_line(tmp_path, value):
    env = {**os.environ, 'UCM_READY_TIMEOUT': value}
    proc = ucm('run', 'ex1_homogeneous', '--out', str(tmp_path / 'x.mcap'), *SMALL_SET, env=env)
    one_line_error(proc, 'UCM_READY_TIMEOUT must be a positive number of seconds')
    assert not (tmp_path / 'x.mcap').exists()

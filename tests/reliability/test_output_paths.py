"""Issue 23, part 2: no file of the user's is lost to the path a command writes.

The issue's probes, on the code before the fix: two ``ucm run ... --out X.mcap`` at once
both exited 0 and said ``recorded X.mcap``, and X held only the run that finished last;
``ucm analyze A.mcap --csv B.mcap`` replaced any file, a recording or its own input;
``--force --out`` onto a FIFO replaced it by a regular file (``show --ros-params`` hung on
one); ``--force`` replaced a good recording by the stub of a run that failed at once; a
scenario ``name: ../../escaped/deep/x`` wrote outside ``runs/``; ``--out mine.yaml --force``
replaced the scenario itself; ``show --ros-params`` replaced hand-edited params files.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
import re
import stat
import subprocess
import sys
import time

import pytest
from reliability_helpers import (
    PERIOD,
    SMALL,
    SMALL_SET,
    assert_same_run,
    cli_env,
    finish,
    good_recording,
    one_line_error,
    reference,
    small_run_args,
    start_ucm,
    stop,
    ucm,
)

from ucm_bringup import analysis
from ucm_bringup.embedded import run_embedded
from ucm_bringup.launch import run_graph
from ucm_dynamics import scenarios

pytestmark = [pytest.mark.reliability]

#: a process that holds an output path as a run does, until it is killed
HOLDER = (
    'import os, sys\n'
    'from pathlib import Path\n'
    'from ucm_bringup.output_path import lease_output\n'
    "with lease_output(Path(sys.argv[1]), f'pid {os.getpid()}, run ucm-0123456789ab'):\n"
    "    print('held', flush=True)\n"
    '    sys.stdin.read()\n'
)
#: a beam control run that diverges in its first control period (exit 1), in either mode
#: (as tests/e2e/test_beam_control_unstable.py)
UNSTABLE = ['beam_ctrl_ex3_circle_stabilised', '--duration', '0.01', '--control-period', '2e-4',
            '--set', 'control.track.c=20000', '--set', 'control.track.k=1e8']  # fmt: skip


@pytest.fixture
def good(tmp_path):
    return good_recording(tmp_path)


@contextlib.contextmanager
def _holder(out: Path):
    proc = subprocess.Popen(
        [sys.executable, '-c', HOLDER, str(out)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        env=cli_env(),
    )
    try:
        assert proc.stdout.readline().strip() == 'held'
        yield proc
    finally:
        proc.kill()
        proc.communicate()


def _files(directory: Path) -> dict[str, bytes]:
    """Every file under `directory` (hidden ones too), by relative path, with its bytes."""
    return {
        str(p.relative_to(directory)): p.read_bytes() for p in directory.rglob('*') if p.is_file()
    }


#: bytes of a recording in progress once its first chunk (1 MiB of messages, compressed) is
#: on disk: far above its header and metadata, so it holds states
RECORDED = 100_000


def _wait_for(directory: Path, pattern: str, proc: subprocess.Popen, limit: float) -> Path:
    """The file in `directory` matching the glob `pattern` once `proc` has written
    `RECORDED` bytes to it."""
    deadline = time.monotonic() + limit
    while time.monotonic() < deadline:
        for path in directory.glob(pattern):
            with contextlib.suppress(FileNotFoundError):
                if path.stat().st_size >= RECORDED:
                    return path
        assert proc.poll() is None, f'the run ended before {pattern} held {RECORDED} bytes'
        time.sleep(0.05)
    raise AssertionError(f'no {pattern} of {RECORDED} bytes in {directory} within {limit} s')


@pytest.mark.ros
@pytest.mark.parametrize('mode', ['embedded', 'lockstep'])
def test_a_run_onto_an_output_another_run_holds_is_refused_before_it_starts(tmp_path, mode):
    """The output is leased as the domain is: while a process holds it, ``ucm run`` onto it
    (and the library's run functions) are refused in one line naming the holder, before any
    node starts or any file is written; the kernel releases the lease when the holder dies."""
    out = tmp_path / 'x.mcap'
    with _holder(out) as holder:
        proc = ucm(*small_run_args(out, 1.0, '--mode', mode))
        one_line_error(
            proc,
            f'`--out` {out} is being written by another ucm run (pid {holder.pid}, run '
            'ucm-0123456789ab): two runs onto one file would lose one recording',
        )
        sc = scenarios.load('ex1_homogeneous', {**SMALL, 'run.duration': 0.2})
        with pytest.raises(ValueError, match='is being written by another ucm run'):
            if mode == 'embedded':
                run_embedded(sc, out, control_period=PERIOD)
            else:
                run_graph(sc, out=out, control_period=PERIOD, show_progress=False)
        assert not any(tmp_path.iterdir())
        holder.kill()
        holder.wait()
    proc = ucm(*small_run_args(out, 0.2, '--mode', 'embedded'))
    assert proc.returncode == 0, proc.stderr
    assert analysis.load_recording(out).t[-1] == pytest.approx(0.2)


@pytest.mark.ros
@pytest.mark.parametrize(('first_mode', 'second_mode'), [('lockstep', 'embedded'),
                                                         ('embedded', 'lockstep')])  # fmt: skip
def test_two_runs_onto_one_out_the_second_is_refused_the_first_records_as_alone(
    tmp_path, first_mode, second_mode
):
    """The issue's probe: a second run onto the ``--out`` of a running one is refused (exit
    2, naming the first run's pid and run id, nothing written); the first, stopped with
    Ctrl-C once the second was refused, holds a bit-identical prefix of a solo run."""
    out = tmp_path / 'X.mcap'
    # long enough to outlive the second run's start on any machine; stopped below
    first = start_ucm(*small_run_args(out, 1000.0, '--mode', first_mode))
    try:
        # the recording in progress: X.<run id>.mcap.part (graph), X.mcap.part (embedded)
        part = _wait_for(tmp_path, 'X.*part', first, 300)
        second = ucm(*small_run_args(out, 3.0, '--mode', second_mode))
        found = re.search(r'another ucm run \(pid (\d+), run (ucm-[0-9a-f]{12})\)', second.stderr)
        one_line_error(second, f'`--out` {out} is being written by another ucm run')
        assert found and int(found.group(1)) == first.pid, second.stderr
        if first_mode == 'lockstep':
            assert part.name == f'X.{found.group(2)}.mcap.part'
        assert sorted(p.name for p in tmp_path.iterdir()) == [part.name]
        stop(first)
        err = finish(first, 120, [])
    finally:
        if first.poll() is None:
            first.kill()
            first.communicate()
    assert first.returncode == 130, err[-2000:]
    assert sorted(p.name for p in tmp_path.iterdir()) == ['X.mcap']
    rec = analysis.load_recording(out)
    assert rec.metadata['ucm_run']['run_id'] == found.group(2)
    # (interrupted: the last tick's energy may be missing, so no `every_tick`)
    assert_same_run(rec, reference(round(rec.t[-1] + PERIOD, 2), tmp_path), prefix=True)


@pytest.mark.ros
@pytest.mark.parametrize('mode', ['embedded', 'lockstep'])
def test_a_run_that_fails_keeps_the_good_file_and_its_own_recording_beside_it(good, mode):
    """``--force`` onto a good recording by a run that fails in its first control period:
    the good file keeps its bytes; the failed run's recording is kept beside it, under a
    name that says so, and the last lines say where."""
    path, data = good
    proc = ucm('run', *UNSTABLE, '--mode', mode, '--out', path, '--force')
    assert proc.returncode == 1, proc.stderr[-2000:]
    assert path.read_bytes() == data
    asides = sorted(path.parent.glob('p.failed-ucm-*.mcap'))
    assert [p.name for p in path.parent.iterdir() if p != path] == [asides[0].name]
    said = f"{path} left as it was (the run did not end as asked); this run's recording"
    assert said in proc.stderr and f'is {asides[0]}' in proc.stderr, proc.stderr[-2000:]
    rec = analysis.load_recording(asides[0])
    assert rec.t[0] == 0.0 and rec.t[-1] < 0.002  # what the failed run recorded


def test_analyze_replaces_no_file_without_force_and_never_its_own_input(good, tmp_path):
    path, data = good
    other = tmp_path / 'B.mcap'  # another recording
    other.write_bytes(data)
    proc = ucm('analyze', path, '--csv', other)
    one_line_error(proc, f'`--csv` {other} exists; pass --force to replace it')
    assert proc.stdout == ''  # refused before the summary
    proc = ucm('analyze', path, '--csv', path, '--force')
    one_line_error(
        proc, f'`--csv` {path} is the recording analysed: it is never replaced, not even with'
    )
    plots, csv, gif = tmp_path / 'P', tmp_path / 's.csv', tmp_path / 'a.gif'
    proc = ucm('analyze', path, '--plots', plots, '--csv', csv, '--animate', gif)
    assert proc.returncode == 0, proc.stderr
    (tmp_path / 's.csv').unlink()  # s_energy.csv, s_control.csv stay
    before = _files(tmp_path)
    for option, target, first in (('--plots', plots, plots / 'control.png'),
                                  ('--csv', csv, tmp_path / 's_control.csv'),
                                  ('--animate', gif, gif)):  # fmt: skip
        proc = ucm('analyze', path, option, target)
        one_line_error(proc, f'`{option}` {first} exists; pass --force to replace it')
        assert _files(tmp_path) == before  # nothing touched, no staging directory left
    proc = ucm('analyze', path, '--plots', plots, '--csv', csv, '--force')
    assert proc.returncode == 0, proc.stderr
    assert csv.is_file() and path.read_bytes() == data
    assert not [p for p in tmp_path.rglob('.ucm-*')]


def _run_onto(tmp_path, good, fifo):
    return ['run', 'ex1_homogeneous', '--mode', 'embedded', '--duration', '0.2', *SMALL_SET,
            '--out', fifo]  # fmt: skip


def _recover_onto(tmp_path, good, fifo):
    cut = tmp_path / 'cut.mcap.part'
    cut.write_bytes(good[1][: len(good[1]) // 2])
    return ['recover', cut, '--out', fifo]


@pytest.mark.parametrize(
    ('command', 'fifo_name'),
    [
        (_run_onto, 'x.mcap'),
        (_recover_onto, 'x.mcap'),
        (lambda tmp, good, fifo: ['analyze', good[0], '--csv', fifo], 'x.csv'),
        (lambda tmp, good, fifo: ['analyze', good[0], '--animate', fifo], 'x.gif'),
        (lambda tmp, good, fifo: ['analyze', good[0], '--plots', fifo.parent], 'P/energy.png'),
        (lambda tmp, good, fifo: ['show', 'ex1_homogeneous', '--ros-params', fifo.parent],
         'R/sim_clock.yaml'),
    ],
    ids=['run', 'recover', 'analyze-csv', 'analyze-animate', 'analyze-plots', 'show-ros-params'],
)  # fmt: skip
def test_no_command_replaces_a_fifo_even_with_force(tmp_path, good, command, fifo_name):
    """A FIFO (as a device such as /dev/null) is no regular file: refused in one line,
    even with --force, left as it is, and nothing else written beside it."""
    fifo = tmp_path / fifo_name
    fifo.parent.mkdir(exist_ok=True)
    os.mkfifo(fifo)
    args = command(tmp_path, good, fifo)
    before = _files(tmp_path)
    proc = ucm(*args, '--force', timeout=60)  # before: `show` blocked on the FIFO for ever
    one_line_error(proc, f'{fifo} is a FIFO, not a regular file')
    assert stat.S_ISFIFO(os.stat(fifo).st_mode)
    assert _files(tmp_path) == before
    if fifo.parent != tmp_path:  # nor any other file of the plots or params
        assert [p.name for p in fifo.parent.iterdir()] == [fifo.name]


def _escaping_scenario(work: Path) -> Path:
    text = ucm('show', 'ex1_homogeneous', *SMALL_SET).stdout
    path = work / 'esc.yaml'
    path.write_text(re.sub(r'(?m)^name: .*$', 'name: ../../escaped/deep/x', text))
    return path


def test_a_scenario_name_that_is_no_plain_file_name_makes_no_default_path(tmp_path):
    """``name: ../../escaped/deep/x`` steered ``runs/<name>_<mode>.mcap`` and
    ``ros_params/<name>`` out of the working directory, creating directories."""
    work = tmp_path / 'a' / 'b'
    work.mkdir(parents=True)
    scenario = _escaping_scenario(work)
    needle = "`name` '../../escaped/deep/x' must be a plain file name"
    proc = ucm('run', scenario, '--mode', 'embedded', '--duration', '0.2', cwd=work)
    one_line_error(proc, f'{needle} (letters, digits')
    assert 'the default path runs/<name>_embedded.mcap is made of it' in proc.stderr
    proc = ucm('show', scenario, '--ros-params', cwd=work)
    one_line_error(proc, f'{needle} (letters, digits')
    assert [str(p.relative_to(tmp_path)) for p in tmp_path.rglob('*') if p.is_file()] == [
        'a/b/esc.yaml'
    ]


def test_run_and_recover_write_only_recordings_and_never_their_input(tmp_path, good):
    scenario = tmp_path / 'mine.yaml'
    scenario.write_text(ucm('show', 'ex1_homogeneous', *SMALL_SET).stdout)
    data = scenario.read_bytes()
    proc = ucm('run', scenario, '--mode', 'embedded', '--duration', '0.2', '--out', scenario,
               '--force')  # fmt: skip
    one_line_error(proc, f'`--out` {scenario} must end in .mcap: it names a .mcap file')
    assert scenario.read_bytes() == data
    cut = tmp_path / 'cut.mcap'  # a truncated recording, salvaged onto itself
    cut.write_bytes(good[1][: len(good[1]) // 2])
    proc = ucm('recover', cut, '--out', cut, '--force')
    one_line_error(proc, f'`--out` {cut} is the file recovered: it is never replaced')
    assert cut.read_bytes() == good[1][: len(good[1]) // 2]


def test_show_ros_params_replaces_hand_edited_files_only_with_force(tmp_path):
    directory = tmp_path / 'params'
    assert ucm('show', 'ex1_homogeneous', '--ros-params', directory).returncode == 0
    edited = directory / 'lattice.yaml'
    edited.write_text(edited.read_text() + '# tuned by hand\n')
    before = _files(tmp_path)
    proc = ucm('show', 'ex1_homogeneous', '--ros-params', directory)
    one_line_error(proc, f'`--ros-params` {directory}/ucm_recorder.yaml exists; pass --force')
    assert _files(tmp_path) == before
    proc = ucm('show', 'ex1_homogeneous', '--ros-params', directory, '--force')
    assert proc.returncode == 0, proc.stderr
    assert '# tuned by hand' not in edited.read_text()

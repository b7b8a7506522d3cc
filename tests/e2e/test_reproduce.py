"""End-to-end: ``ucm reproduce`` as CI and a user run it.

- ``--quick`` over every group: every row passes (or is declared not reproducible, or is a
  ``--full`` number); a row that differs or failed is printed with its example, numbers and
  command;
- the report is the same on 1 worker and on a dask cluster of 2 (below the run header);
- a failing example (pointed at an invalid scenario through ``UCM_REPRODUCE_SCENARIO``)
  is a failed row with its error, the other rows still run, the exit code is 1;
- bad input: an unknown ``--only`` group, an ``--out`` holding a report without ``--force``.
"""

import os
from pathlib import Path
import re
import subprocess
import sys

import pytest

from ucm_bringup.reproduce.report import HEADER_END
from ucm_bringup.reproduce.table import EXAMPLES, ROWS

REPO = Path(__file__).resolve().parents[2]
OK = ('pass', 'not reproducible', 'skipped')


def reproduce(*args, env=None, timeout=900):
    environment = dict(os.environ, OPENBLAS_NUM_THREADS='1', **(env or {}))
    return subprocess.run(
        [sys.executable, '-m', 'ucm_bringup.cli', 'reproduce', *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=environment,
        cwd=REPO,
    )


def table_rows(report: Path) -> list[list[str]]:
    """The cells of every row of report.md's tables (number first)."""
    rows = []
    for line in report.read_text().splitlines():
        if re.match(r'\| \d+ \|', line):
            cells = re.split(r'(?<!\\)\|', line.strip().strip('|'))
            rows.append([c.strip() for c in cells])
    return rows


def status(cells: list[str]) -> str:
    return cells[6].split(':', 1)[0]


def rows_of(groups: set[str]) -> list:
    names = {e.name for e in EXAMPLES if e.group in groups}
    return [r for r in ROWS if r.example in names]


def below_header(report: Path) -> str:
    return report.read_text().split(HEADER_END, 1)[1]


@pytest.mark.slow
def test_quick_report_every_row_passes(tmp_path):
    out = tmp_path / 'quick'
    proc = reproduce('--quick', '--out', str(out), '--workers', '2')
    rows = table_rows(out / 'report.md')
    bad = [' | '.join(cells) for cells in rows if status(cells) not in OK]
    assert not bad, 'rows that do not pass:\n' + '\n'.join(bad) + '\n' + proc.stderr[-3000:]
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert len(rows) == len(ROWS)
    assert sum(status(c) == 'pass' for c in rows) > len(ROWS) // 2
    html = (out / 'report.html').read_text()
    assert html.count('data-row=') == len(ROWS)
    pictures = sorted(p.name for p in (out / 'figures').iterdir())
    assert pictures and all(
        f'figures/{name}' in (out / 'report.md').read_text() for name in pictures
    )


@pytest.mark.slow
def test_same_report_with_one_worker_and_on_a_dask_cluster_of_two(tmp_path):
    from ucm_bringup import sweep

    reports = []
    with sweep.local_cluster(2) as cluster:  # the engine of `ucm sweep`, at an address
        for where in (['--workers', '1'], ['--scheduler', cluster.scheduler_address]):
            out = tmp_path / where[0].strip('-')
            proc = reproduce('--quick', '--only', 'lattice', '--out', str(out), *where)
            assert proc.returncode == 0, proc.stderr[-3000:]
            reports.append(out)
    assert 'the dask scheduler at tcp://127.0.0.1:' in reports[1].joinpath('report.md').read_text()
    assert below_header(reports[0] / 'report.md') == below_header(reports[1] / 'report.md')
    first, second = (sorted((r / 'figures').iterdir()) for r in reports)
    assert [p.name for p in first] == [p.name for p in second]
    assert [p.read_bytes() for p in first] == [p.read_bytes() for p in second]
    assert len(table_rows(reports[0] / 'report.md')) == len(rows_of({'lattice'}))


@pytest.mark.slow
def test_a_failing_example_is_a_failed_row_and_the_others_still_run(tmp_path):
    broken = tmp_path / 'broken.yaml'
    text = (
        REPO / 'ros_ws/src/ucm_dynamics/ucm_dynamics/scenarios/builtin/ex5_fpu.yaml'
    ).read_text()
    broken.write_text(text.replace('actuators: [75, 76]', 'actuators: [75, 176]'))
    out = tmp_path / 'report'
    out.mkdir()
    (out / 'report.md').write_text('an older report\n')
    proc = reproduce(
        '--quick', '--only', 'lattice', '--out', str(out), '--workers', '2', '--force',
        env={'UCM_REPRODUCE_SCENARIO': f'ex5_fpu={broken}'},
    )  # fmt: skip
    assert proc.returncode == 1, proc.stderr[-3000:]
    assert 'Traceback' not in proc.stderr
    rows = table_rows(out / 'report.md')
    mine = [c for c in rows if c[1] == 'ex5_fpu' and status(c) != 'skipped']  # --full rows
    assert mine and all(status(c) == 'failed' and c[4] == '–' for c in mine)
    assert all('176' in c[6] and 'actuators' in c[6] for c in mine), mine[0]
    others = [c for c in rows if c[1] != 'ex5_fpu']
    assert others and all(status(c) in OK for c in others)
    assert re.search(r'row \d+ failed: ex5_fpu', proc.stderr)


def test_unknown_only_group_is_refused_in_one_line(tmp_path):
    out = tmp_path / 'report'
    proc = reproduce('--only', 'lattice,gyro', '--out', str(out))
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('ucm: error: `--only`'), proc.stderr
    assert "'gyro'" in lines[0] and 'gyros' in lines[0]
    assert not out.exists()


@pytest.mark.parametrize('workers', ['0', '-2'])
def test_workers_below_one_are_refused(tmp_path, workers):
    proc = reproduce('--workers', workers, '--out', str(tmp_path / 'r'))
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        f'ucm: error: `--workers` takes N >= 1; got {workers}'
    ]


def test_an_older_report_is_kept_without_force(tmp_path):
    out = tmp_path / 'report'
    out.mkdir()
    (out / 'report.html').write_text('older')
    proc = reproduce('--only', 'beam', '--out', str(out))
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and '--force' in lines[0] and 'older report' in lines[0], proc.stderr
    assert (out / 'report.html').read_text() == 'older'
    assert sorted(p.name for p in out.iterdir()) == ['report.html']


def test_quick_and_full_are_exclusive(tmp_path):
    proc = reproduce('--quick', '--full', '--out', str(tmp_path / 'r'))
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1


def test_workers_and_scheduler_are_exclusive(tmp_path):
    proc = reproduce(
        '--workers', '2', '--scheduler', 'tcp://127.0.0.1:1', '--out', str(tmp_path / 'r')
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        'ucm: error: `--workers` and `--scheduler` are exclusive (the scheduler has its own)'
    ]
    assert not (tmp_path / 'r').exists()

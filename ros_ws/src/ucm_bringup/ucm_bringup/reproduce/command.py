"""``ucm reproduce [--quick|--full] [--only GROUPS] [--out DIR] [--workers N | --scheduler
ADDRESS] [--force]``:
check the input, run the examples, evaluate the rows, write the report.

Bad input (an unknown ``--only`` group, ``--workers`` < 1, an ``--out`` that is a file or
holds a report without ``--force``) is refused before anything runs (ValueError: one line,
exit 2). The report is made in staging directories beside ``--out`` and moved into place at
the end (`ucm_bringup.output_path.StagedOutputs`), so an interrupted run leaves the older
report as it was. Exit 0 when no row differs or failed, else 1.
"""

from __future__ import annotations

import contextlib
import datetime
import os
from pathlib import Path
import platform
import signal
import subprocess
import sys
import time

from ucm_bringup import output_path
from ucm_bringup.reproduce import checks, figures, report, runner
from ucm_bringup.reproduce.table import EXAMPLES, GROUPS, ROWS

REPORT_FILES = ('report.md', 'report.html')


def parse_only(text: str | None) -> tuple[str, ...]:
    """The groups of ``--only a,b`` (all by default); refuses an unknown name."""
    if text is None:
        return GROUPS
    from ucm_dynamics.scenarios import did_you_mean

    names = tuple(dict.fromkeys(n.strip() for n in text.split(',') if n.strip()))
    for name in names:
        if name not in GROUPS:
            raise ValueError(f'`--only` takes {", ".join(GROUPS)} (comma-separated); got '
                             f'{name!r}{did_you_mean(name, GROUPS)}')  # fmt: skip
    if not names:
        raise ValueError(f'`--only` takes {", ".join(GROUPS)} (comma-separated); got nothing')
    return names


def default_out(quick: bool) -> Path:
    return Path('runs') / ('reproduce_quick' if quick else 'reproduce_full')


def check_out(out: Path, force: bool) -> None:
    """Refuse an `out` that is not a directory to write into, or that holds a report and
    no `force` (as ``ucm run`` keeps an existing recording)."""
    output_path.check_directory(out, '--out')
    for name in REPORT_FILES:
        output_path.check_target(out / name, '--out', force,
                                 replaced='it holds an older report')  # fmt: skip


def _git(*args: str) -> str:
    root = Path(__file__).resolve().parents[5]
    with contextlib.suppress(OSError, subprocess.SubprocessError):
        done = subprocess.run(['git', '-C', str(root), *args], capture_output=True, text=True,
                              timeout=10, check=False)  # fmt: skip
        if done.returncode == 0:
            return done.stdout.strip()
    return ''


def _cpu() -> str:
    with contextlib.suppress(OSError):
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                return line.split(':', 1)[1].strip()
    return platform.processor() or 'unknown CPU'


def source_state() -> str:
    """The commit the code is at, and whether tracked files differ from it (taken at the
    start: the report's numbers come from this code)."""
    commit = _git('rev-parse', '--short=12', 'HEAD') or 'unknown'
    dirty = _git('status', '--porcelain', '--untracked-files=no')
    return f'commit {commit}' + (' (with uncommitted changes)' if dirty else '')


def run_info(
    mode: str, where: str, wall: float, loads: tuple, outcomes: dict, source: str
) -> report.RunInfo:
    date = datetime.datetime.now(datetime.UTC).strftime('%Y-%m-%d %H:%M UTC')
    cores = len(os.sched_getaffinity(0))
    walls = ', '.join(f'{name} {o.wall_s:.1f} s' for name, o in outcomes.items())
    lines = [
        f'- date: {date}; {source}',
        f'- machine: {platform.node()}, {_cpu()}, {cores} cores, '
        f'Python {platform.python_version()}',
        f'- command: `ucm {" ".join(sys.argv[1:]) or "reproduce"}` ({where})',
        f'- wall time {wall:.1f} s; load average {loads[0]:.2f} at the start, '
        f'{loads[1]:.2f} at the end (shared machine: wall times are indicative)',
        f'- wall time per example: {walls}',
    ]
    return report.RunInfo(lines, mode)


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def run(args) -> int:
    quick = not args.full
    groups = parse_only(args.only)
    if args.workers is not None and args.workers < 1:
        raise ValueError(f'`--workers` takes N >= 1; got {args.workers}')
    if args.workers is not None and args.scheduler:
        raise ValueError('`--workers` and `--scheduler` are exclusive (the scheduler has its own)')
    out = Path(args.out) if args.out else default_out(quick)
    check_out(out, args.force)
    examples = [e for e in EXAMPLES if e.group in groups and e.runs_in(quick)]
    workers = args.workers or len(os.sched_getaffinity(0))
    where = f'the dask scheduler at {args.scheduler}' if args.scheduler else f'{workers} workers'
    mode = 'quick' if quick else 'full'
    signal.signal(signal.SIGTERM, _interrupt)  # as Ctrl-C: the workers end, --out is kept
    print(f'[ucm] reproduce ({mode}): {len(examples)} examples of {", ".join(groups)} on '
          f'{where} into {out}', file=sys.stderr, flush=True)  # fmt: skip
    start, load0, source = time.perf_counter(), os.getloadavg()[0], source_state()
    outcomes = runner.run_all(examples, quick, workers, log=sys.stderr, scheduler=args.scheduler)
    rows = [r for r in ROWS if r.example in {e.name for e in EXAMPLES if e.group in groups}]
    results = [checks.evaluate(r, outcomes, quick) for r in rows]
    figs = figures.figures(outcomes, quick)
    wall = time.perf_counter() - start
    info = run_info(mode, where, wall, (load0, os.getloadavg()[0]), outcomes, source)
    with output_path.StagedOutputs(args.force) as staged:
        page = staged.stage(out, '--out')
        pictures = staged.stage(out / report.FIGURES, '--out')
        report.write(page, info, results, figs)
        for path in (page / report.FIGURES).iterdir():
            path.rename(pictures / path.name)
        (page / report.FIGURES).rmdir()
        written = staged.publish()
    print(f'[ucm] reproduce: {len(results)} rows, {report.counts(results)} ({wall:.0f} s)',
          file=sys.stderr)  # fmt: skip
    bad = [(i, r) for i, r in enumerate(results, start=1) if r.status in checks.FAILING]
    for index, result in bad:
        print(f'ucm reproduce: row {index} {result.status}: ' + ' | '.join(
            report.cells(index, result)[1:7]), file=sys.stderr)  # fmt: skip
    for path in written:
        if path.name in REPORT_FILES:
            print(f'[ucm] wrote {path}', file=sys.stderr)
    return 1 if bad else 0

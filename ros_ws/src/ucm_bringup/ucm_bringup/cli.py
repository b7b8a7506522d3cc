"""``scripts/ucm``: the user's door to ucm.

Subcommands::

    ucm list                                  built-in scenarios, one line each
    ucm show SCENARIO [--set k=v ...]         the fully resolved YAML, ready to edit
    ucm show SCENARIO --ros-params [DIR] [--force]   one ROS params file per node
    ucm run SCENARIO [--mode embedded|lockstep|realtime] [--duration T] [--out RUN.mcap]
                     [--force] [--control-period P] [--timeout S] [--ready-timeout S]
                     [--single-process]
                     [--real-time-factor R] [--namespace NS] [--discovery localhost|subnet]
                     [--set k=v ...]
    ucm analyze RUN.mcap [--plots DIR] [--json] [--csv FILE] [--animate FILE.gif] [--force]
    ucm recover RUN.mcap.part [--out FILE] [--force]
    ucm lyapunov SCENARIO [--duration T] [--json]
    ucm replay RUN.mcap [--rate R]
    ucm sweep SCENARIO (--grid KEY=V1,V2,... ... | --random KEY=LO:HI ... --samples N [--seed S])
                       [--workers N | --scheduler ADDRESS] [--out DIR] [--force] [--keep-runs]
                       [--duration T] [--set k=v ...]
    ucm sweep --resume DIR [--workers N | --scheduler ADDRESS]    the points not yet run
    ucm sweep --plot DIR                      the maps of a finished sweep (DIR/maps/*.png)
    ucm reproduce [--quick|--full] [--only PLANTS] [--out DIR] [--workers N | --scheduler
                  ADDRESS] [--force]          the thesis's examples, one report row per number

Bad input ends with one line ``ucm: error: ...`` and exit code 2, before anything starts or
is written (so is a flag the mode would ignore: ``--timeout``, ``--ready-timeout``,
``--namespace``, ``--discovery``, ``--single-process``, ``--start-paused`` in embedded mode,
``--real-time-factor`` outside realtime). Every file a command writes is checked first
(`ucm_bringup.output_path`): a regular file or absent, never one of the command's inputs, an
existing one replaced only with ``--force`` (by a run only if it ends as asked; else its
recording goes beside it); a run holds its ``--out`` while it runs, so a second run onto it
is refused.

Exit codes of ``ucm run`` (docs/ros_graph.md): 0 done, 1 a node failed,
2 bad input, 3 watchdog (a node went silent), 130 interrupted (SIGINT/SIGTERM; the recording
is finalised).
"""

from __future__ import annotations

import argparse
import contextlib
import difflib
import math
import os
from pathlib import Path
import shlex
import shutil
import signal
import sys
import tempfile
import time

from ucm_bringup import output_path
from ucm_dynamics.memory import available_bytes, budget_text
from ucm_dynamics.memory import size_text as _gb
from ucm_nodes.fast_exit import run_main

EXIT_BAD_INPUT = 2
EXIT_RUN_FAILED = 1
EXIT_WATCHDOG = 3
EXIT_INTERRUPTED = 130

#: a step below this fraction of the record period is reported (a stiff run)
STEP_COLLAPSE = 1e-6


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2 (argparse prints usage too)
        self.exit(EXIT_BAD_INPUT, f'ucm: error: {message}{self._hint(message)}\n')

    def parse_args(self, args=None, namespace=None):
        """As argparse's, but an unrecognized argument is reported by the sub-command that
        was given it, so that the hint names an option of that command."""
        parsed, extras = self.parse_known_args(args, namespace)
        if extras:
            self._command_parser(parsed).error(f'unrecognized arguments: {" ".join(extras)}')
        return parsed

    def _command_parser(self, parsed: argparse.Namespace) -> argparse.ArgumentParser:
        for action in self._actions:
            if isinstance(action, argparse._SubParsersAction):
                return action.choices.get(getattr(parsed, action.dest, None), self)
        return self

    def _hint(self, message: str) -> str:
        """`` (did you mean --control-period?)`` for a mistyped option: the closest other
        option of this command (difflib)."""
        if not message.startswith('unrecognized arguments:'):
            return ''
        for word in message.split(':', 1)[1].split():
            if word.startswith('--'):
                option = word.split('=')[0]
                # compared without the dashes, which every option shares
                others = {o.lstrip('-'): o for o in self._option_string_actions if o != option}
                close = difflib.get_close_matches(option.lstrip('-'), sorted(others), n=1)
                return f' (did you mean {others[close[0]]}?)' if close else ''
        return ''


class _Progress:
    """Progress of an embedded run (`ucm_bringup.progress.RunProgress`: sim time, percent,
    sim-s per wall-s, ETA and the integrator's last step size); one warning when the step
    collapses far below the record period (a stiff run), with the time and what to do."""

    def __init__(self, total: float, record_period: float, stream=None):
        from ucm_bringup.progress import RunProgress

        self.total = total
        self.record_period = record_period
        self.display = RunProgress(total, stream=stream)
        self.t = 0.0  # last record instant handed on
        self.t_now = 0.0  # where the integrator is
        self.step_size: float | None = None
        self.warned = False
        self.note = ''  # the integrator's work so far (implicit methods), said at the end

    def __call__(self, t: float) -> None:
        self.t = t
        self.t_now = max(self.t_now, t)
        self._show()

    def step(self, t_now: float, h: float, note: str = '') -> None:
        self.t_now, self.step_size = t_now, h
        self.note = note or self.note
        if not self.warned and 0 < h < STEP_COLLAPSE * self.record_period:
            self.warned = True
            self.display.write(
                f'[ucm] warning: the step size fell to {h:.3g} s at t = {t_now:.6g} s, '
                f'{self.record_period / h:.2g} times below the record period '
                f'({self.record_period:g} s): the system is stiff here (a huge force or an '
                'extreme state, e.g. a typo in `initial.q`). An implicit method '
                '(`--set integrator.method=Radau`) or a smaller state will be faster; '
                'Ctrl-C stops the run and keeps what was recorded.'
            )
        self._show()

    def _show(self) -> None:
        step = '' if self.step_size is None else f'step {self.step_size:.2e} s'
        self.display.update(self.t_now, note=step)

    def close(self) -> None:
        self.display.close()


def _cmd_list(args) -> int:
    from ucm_dynamics import scenarios

    rows = scenarios.descriptions()  # the built-ins, then the plant packages'
    width = max(len(name) for name, _ in rows)
    for name, description in rows:
        print(f'{name:<{width}}  {description}')
    return 0


def _cmd_show(args) -> int:
    from ucm_dynamics import scenarios

    sc = scenarios.load(args.scenario, args.set)
    if args.ros_params is not None:
        directory = Path(args.ros_params) if args.ros_params else _default_params_dir(sc.name)
        return _show_ros_params(sc, directory, args.force, _scenario_input(args.scenario))
    if args.force:
        raise ValueError('`--force` applies to `--ros-params` only (show prints to stdout)')
    print(f'# scenario {sc.name}: every field, defaults filled in (schema: docs/scenarios.md)')
    if args.expand:
        import yaml

        print(yaml.safe_dump(sc.explicit_data(), sort_keys=False, default_flow_style=None))
    else:
        print(sc.to_yaml(), end='')
    return 0


def _scenario_input(scenario: str) -> list[output_path.Input]:
    """The scenario file a command reads, as an input no output may replace."""
    return [('the scenario of this command', Path(scenario))]


def _default_params_dir(name: str) -> Path:
    output_path.plain_stem(name, 'name', 'ros_params/<name>', '--ros-params DIR')
    return Path('ros_params') / name


def _show_ros_params(sc, directory: Path, force: bool, inputs: list[output_path.Input]) -> int:
    """``ucm show NAME --ros-params DIR``: the params file of each node, and how to start it.
    Refuses (before writing any) a file there that is not regular, is an input, or exists
    without `force` (a params file edited by hand)."""
    from ucm_bringup.launch import node_command, node_params_paths, write_node_params

    output_path.check_directory(directory, '--ros-params')
    for path in node_params_paths(sc, directory):
        output_path.check_target(path, '--ros-params', force, inputs)
    command = shlex.join(['ucm', *sys.argv[1:]])
    written = write_node_params(sc, directory, command=command)
    print(f'# {sc.name}: one params file per node in {directory} (docs/ros_graph.md, "By hand")')
    print(
        "# start each in its own terminal after `source scripts/env.sh` (the venv's python), "
        'same ROS_DOMAIN_ID (any order; the clock waits):'
    )
    for node, path in written:
        cmd = node_command(node.module, path)
        cmd[0] = 'python'
        print(shlex.join(cmd))
    print('# add `-r __ns:=/robot1` after --ros-args (every node) to run it in a namespace')
    return 0


def _ready_timeout(given: float | None) -> float | None:
    """``--ready-timeout``, else ``UCM_READY_TIMEOUT`` [s] (a slow or loaded host's default
    for every run), else None (the launcher's `STARTUP_TIMEOUT`)."""
    if given is not None:
        return given
    text = os.environ.get('UCM_READY_TIMEOUT', '').strip()
    if not text:
        return None
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f'UCM_READY_TIMEOUT must be a positive number of seconds, got {text!r}')
    return value


def _lease_out(out: str | None, name: str, mode: str, note: str):
    """The lease of the run's recording path (held to the rename of the recording): ``--out``
    exactly, or the first free default ``runs/<name>_<mode>[-k].mcap``."""
    if out:
        return output_path.lease_output(Path(out), note)
    output_path.plain_stem(name, 'name', f'runs/<name>_{mode}.mcap', '--out FILE.mcap')
    return output_path.lease_free_name(Path('runs'), f'{name}_{mode}', '.mcap', note)


def _check_out(out: Path, force: bool, inputs: list[output_path.Input], replaced: str) -> None:
    """A recording path (``--out`` of run and recover): ends in .mcap, a regular file or
    absent, not an input, replaced only with `force` (`replaced` says when)."""
    output_path.check_target(out, '--out', force, inputs, suffix='.mcap', replaced=replaced)


def _check_fits(sc, duration: float, out: Path, log) -> None:
    """Refuse a run whose recording cannot fit on the disk or whose process cannot fit in
    memory; warn when the recording will be large."""
    from ucm_bringup.embedded import estimate

    est = estimate(sc, duration)
    base = output_path.existing_ancestor(out.parent)
    free = shutil.disk_usage(base).free
    if est.disk_bytes > free:
        raise ValueError(
            f'the recording will not fit: up to {_gb(est.disk_bytes)} ({est.samples} samples) '
            f'with {_gb(free)} free in {base}; shorten `--duration` or raise '
            '`run.record_period`'
        )
    avail = available_bytes()
    if avail is not None and est.memory_bytes > avail:
        raise ValueError(
            f'the run will not fit in memory: ~{_gb(est.memory_bytes)} needed, '
            f'{budget_text()}; use a smaller state'
        )
    if est.disk_bytes > min(0.5 * free, 10e9):
        print(
            f'[ucm] warning: the recording may take up to {_gb(est.disk_bytes)} '
            f'({est.samples} samples; {_gb(free)} free in {base})',
            file=log,
            flush=True,
        )


def _identity(path: Path):
    with contextlib.suppress(OSError):
        st = path.stat()
        return st.st_ino, st.st_mtime_ns, st.st_size
    return None


#: memory the summary takes per recorded coordinate and state: the arrays plus the
#: deserialized messages it reads (measured ~10 MB per state of 10^5 coordinates) [bytes]
SUMMARY_BYTES = 100


def _print_summary(path: Path, sc=None, hold: float | None = None) -> int:
    from ucm_bringup import analysis

    if not path.is_file():
        print(f'ucm: error: the recording {path} is gone (moved or deleted)', file=sys.stderr)
        return EXIT_RUN_FAILED
    avail = available_bytes()
    if sc is not None and avail is not None:
        from ucm_bringup.mcap_reader import read_channels
        from ucm_msgs_py import topics

        info = read_channels(path).get(topics.state_topic(sc.plant))
        states = info.count if info is not None else 0
        need = states * sc.q0.size * SUMMARY_BYTES
        if need > avail / 2:
            print(
                f'[ucm] recorded {path} ({states} states); no summary: it would take '
                f'~{_gb(need)} of memory ({_gb(avail)} available); `ucm analyze` it where '
                'there is more',
                file=sys.stderr,
            )
            return 0
    try:
        rec = analysis.load_recording(path, summary_only=True)
    except (ValueError, OSError, MemoryError) as exc:
        print(f'ucm: error: cannot summarise {path}: {exc}', file=sys.stderr)
        return EXIT_RUN_FAILED
    print(f'[ucm] recorded {path} ({rec.t.size} states)')
    print(analysis.format_summary(analysis.summarize(rec)))
    warning = analysis.held_control_warning(rec, hold)
    if warning:
        print(warning, file=sys.stderr)
    return 0


def _ucm_command() -> str:
    """How the user calls the CLI from here: ``scripts/ucm`` of this checkout, relative to
    the working directory when it is below it, else absolute; ``ucm`` outside a checkout."""
    script = Path(__file__).resolve().parents[4] / 'scripts' / 'ucm'
    if not script.is_file():
        return 'ucm'
    with contextlib.suppress(ValueError):
        return str(script.relative_to(Path.cwd().resolve()))
    return str(script)


def next_steps(out: Path, plant: str, namespace: str = '') -> str:
    """The two ways to look at a recording `out`: the analysis command with its plots
    directory, and Foxglove's 3-D panel (README.md, "Watch a run in 3-D"); the markers
    topic carries the run's `namespace`."""
    from ucm_msgs_py import topics

    plots = out.with_name(out.stem + '_plots')
    analyze = shlex.join([_ucm_command(), 'analyze', str(out), '--plots', str(plots)])
    markers = topics.markers_topic(plant, namespace)
    return (
        f'[ucm] next: {analyze}\n'
        f'[ucm]   or open {shlex.quote(str(out))} in Foxglove, 3D panel, frame `world`, topic '
        f'{markers} (README.md, "Watch a run in 3-D")'
    )


def wall_time_line(result) -> str:
    """What a graph run's wall time went to: start-up (the nodes built, discovery and
    matching, tick 0 complete), the loop (its ticks/s are the loop's) and finalising (the
    nodes stopped, the recording closed and renamed)."""
    start = (result.first_tick_s or 0.0) + (result.start_s or 0.0)
    loop = result.ticks / result.ticks_per_s if result.ticks_per_s > 0 else 0.0
    rest = max(result.wall_s - start - loop, 0.0)
    return (
        f'[ucm] {result.ticks} ticks in {result.wall_s:.1f} s wall: start-up {start:.1f} s, '
        f'loop {loop:.1f} s ({result.ticks_per_s:.0f} ticks/s), finalising {rest:.1f} s'
    )


def _summary_and_next(out: Path, sc, hold: float | None, namespace: str = '') -> int:
    """The summary, a warning if the held control let the constraints drift (`hold`: the
    control period [s], None: continuous), and the next steps."""
    code = _print_summary(out, sc, hold)
    if code == 0:
        print(next_steps(out, sc.plant, namespace), flush=True)
    return code


def _positive(value: float | None, name: str) -> None:
    if value is not None and not (math.isfinite(value) and value > 0):
        raise ValueError(f'`{name}` must be a positive number, got {value}')


#: ``ucm run`` flags that only some modes use: their default (None on the command line: not
#: given) and those modes; another mode refuses them rather than ignore them
MODE_FLAGS = {
    'timeout': (5.0, ('lockstep', 'realtime')),
    'namespace': ('', ('lockstep', 'realtime')),
    'discovery': ('localhost', ('lockstep', 'realtime')),
    'ready_timeout': (None, ('lockstep', 'realtime')),
    'single_process': (False, ('lockstep', 'realtime')),
    'start_paused': (False, ('lockstep', 'realtime')),
    'real_time_factor': (1.0, ('realtime',)),
    'controller': ('ucm', ('lockstep',)),
}


def _check_mode_flags(args) -> None:
    """Refuse a flag the run's mode would ignore (one line naming it and the modes it
    applies to); then fill in the defaults of the flags not given."""
    for name, (default, modes) in MODE_FLAGS.items():
        value = getattr(args, name)
        if value is None or value is False:  # not given (`--timeout 0` is given)
            setattr(args, name, default)
        elif args.mode not in modes:
            flag = '--' + name.replace('_', '-')
            raise ValueError(
                f'`{flag}` applies to --mode {" and ".join(modes)} only, not to --mode {args.mode}'
            )


def _check_live(args) -> None:
    """``--live``: its address once the port is free (a taken one is refused here, before
    anything starts), and where a viewer connects (docs/live.md)."""
    if args.live is None:
        return
    from ucm_bringup import live

    args.live = live.check_free(args.live)
    print(f'[ucm] live: Foxglove, Open connection, {live.url(args.live)} (docs/live.md)',
          file=sys.stderr, flush=True)  # fmt: skip


def _cmd_run(args) -> int:
    from ucm_bringup.progress import plain_interval
    from ucm_bringup.run_metadata import new_run_id
    from ucm_dynamics import scenarios

    plain_interval()  # a bad UCM_PROGRESS_INTERVAL is bad input, before anything starts
    _check_mode_flags(args)
    _check_live(args)
    _positive(args.real_time_factor, '--real-time-factor')
    _positive(args.timeout, '--timeout')
    _positive(args.ready_timeout, '--ready-timeout')
    _ready_timeout(args.ready_timeout)  # a bad UCM_READY_TIMEOUT is bad input, before anything
    overrides = scenarios.parse_overrides(args.set)
    if args.duration is not None:
        overrides['run.duration'] = args.duration
    if args.control_period is not None:
        overrides['run.control_period'] = args.control_period
    sc = scenarios.load(args.scenario, overrides)
    run_id = new_run_id()
    # held from here to the rename of the recording: a second run onto `out` is refused
    with _lease_out(args.out, sc.name, args.mode, f'pid {os.getpid()}, run {run_id}') as leased:
        out = Path(args.out) if args.out else leased
        if not args.out:
            print(f'[ucm] recording to {out}', file=sys.stderr, flush=True)
        replaced = 'it is replaced only if the new run ends as asked'
        _check_out(out, args.force, _scenario_input(args.scenario), replaced)
        command = shlex.join(['ucm', *sys.argv[1:]])
        if args.mode == 'embedded':
            return _run_embedded(args, sc, out, command, run_id)
        return _run_graph(args, sc, out, command, run_id)


def _run_graph(args, sc, out: Path, command: str, run_id: str) -> int:
    """``ucm run --mode lockstep|realtime`` once `out` is held."""
    from ucm_bringup.launch import RECORDER_NODE, STARTUP_TIMEOUT, RunConfig, run_graph

    ready = _ready_timeout(args.ready_timeout)

    period = sc.control_period if sc.control_period is not None else sc.record_period
    if period > sc.duration:
        raise ValueError(
            f'`run.control_period` ({period:g} s) must not exceed the duration ({sc.duration:g} s)'
        )
    _check_fits(sc, sc.duration, out, sys.stderr)
    # Ticking faster than the record period (a stiff plant ticks every few µs):
    # the recorder keeps one message per record period of each topic; the rest is
    # counted and the decimation written into the file's metadata.
    config = RunConfig(
        mode=args.mode,
        out=out,
        control_period=period,
        single_process=args.single_process,
        real_time_factor=args.real_time_factor,
        participant_timeout=args.timeout,
        startup_timeout=STARTUP_TIMEOUT if ready is None else ready,
        record_period=sc.record_period if period < sc.record_period else None,
        command=command,
        namespace=args.namespace,
        discovery=args.discovery,
        run_id=run_id,
        start_paused=args.start_paused,
        controller=args.controller,
        node_overrides={RECORDER_NODE: {'live': args.live}} if args.live else None,
    )
    existed = out.exists()
    result = run_graph(sc, config)
    if not result.ok:
        who = f' ({result.failed})' if result.failed else ''
        salvage = (
            ''
            if result.out is not None or result.aside is not None
            else (_salvage_hint(result.partial))
        )
        print(f'ucm: run failed{who}: {result.reason}{salvage}', file=sys.stderr)
        if result.aside is not None:
            print(f'[ucm] {_kept_aside(out, result.aside)}', file=sys.stderr)
        elif result.out is not None:
            print(f'[ucm] partial recording kept: {result.out}', file=sys.stderr)
        elif existed and result.partial is None:
            print(f'[ucm] {out} left as it was (this run recorded nothing)', file=sys.stderr)
        return result.exit_code
    print(wall_time_line(result), file=sys.stderr)
    return _summary_and_next(out, sc, period, args.namespace or '')


def _salvage_hint(partial: Path | None) -> str:
    """The end of the failure line of a run that left the unfinalised `partial` ('' for
    none)."""
    if partial is None:
        return ''
    return (
        f': the partial data is in {partial}: `ucm recover {shlex.quote(str(partial))}` '
        'salvages it (`ucm analyze` reads it as it is)'
    )


def _kept_aside(out: Path, aside: Path, held: str = '') -> str:
    """Where the recording of a run that did not end as asked is, `out` being kept."""
    return (
        f'{out} left as it was (the run did not end as asked); '
        f"this run's recording{held} is {aside}"
    )


def _embedded_kept(out: Path, before, run_id: str, outcome: str, t: float) -> str:
    """What an embedded run that stopped early left (`before`: `_identity` of `out` at the
    start), for its last line; '' if it recorded nothing."""
    aside = output_path.aside_path(out, run_id, outcome)
    if aside.is_file():
        return _kept_aside(out, aside, f' (t = 0 .. {t:.6g} s)')
    if _identity(out) not in (None, before):
        return f'the recording {out} holds t = 0 .. {t:.6g} s'
    return ''


def _run_embedded(args, sc, out: Path, command: str, run_id: str) -> int:
    from ucm_bringup.embedded import RunInterrupted, check_embedded, run_embedded
    from ucm_bringup.mcap_writer import RecordingFullError

    check_embedded(sc, sc.duration, sc.control_period)
    _check_fits(sc, sc.duration, out, sys.stderr)
    print(
        f'[ucm] embedded run of {sc.name}: {sc.duration:g} s, {sc.integrator.method}, '
        f'control {"continuous" if sc.control_period is None else sc.control_period}',
        file=sys.stderr,
    )
    progress = _Progress(sc.duration, sc.record_period)
    before = _identity(out)
    try:
        run_embedded(sc, out, command=command, progress=progress, on_step=progress.step,
                     run_id=run_id, live=args.live)  # fmt: skip
    except RunInterrupted as exc:
        progress.close()
        name = signal.Signals(exc.signum).name
        where = _embedded_kept(out, before, run_id, 'interrupted', progress.t) or (
            f'nothing was recorded{"; " + str(out) + " left as it was" if before else ""}'
        )
        print(f'ucm: interrupted ({name}) at sim time t = {progress.t_now:.6g} s; {where}',
              file=sys.stderr)  # fmt: skip
        return EXIT_INTERRUPTED
    except RecordingFullError as exc:  # the writer stopped; its .part ends at a whole record
        progress.close()
        if exc.first_ns is None:  # not one message: nothing to salvage
            exc.part.unlink(missing_ok=True)
        hint = _salvage_hint(None if exc.first_ns is None else exc.part)
        print(f'ucm: run failed (recorder): {exc.describe()}{hint}', file=sys.stderr)
        return EXIT_RUN_FAILED
    except ArithmeticError as exc:  # the plant's monitor or the integrator's Newton
        progress.close()
        where = _embedded_kept(out, before, run_id, 'failed', progress.t)
        where = f'; {where}' if where else ''
        print(f'ucm: error: {" ".join(str(exc).split())}{where}', file=sys.stderr)
        return EXIT_RUN_FAILED
    finally:
        progress.close()  # the bar ends before any message (idempotent)
    if progress.note:
        print(f'[ucm] {progress.note}', file=sys.stderr)
    return _summary_and_next(out, sc, sc.control_period)


def _damaged(path: Path, what: str) -> ValueError:
    """The one-line refusal of a damaged recording, pointing to ``ucm recover``."""
    fix = shlex.join([_ucm_command(), 'recover', str(path)])
    return ValueError(
        f'`RUN.mcap` {path} is damaged: {what}; no numbers from it: `{fix}` writes a copy of '
        'what is intact and names what was lost'
    )


@contextlib.contextmanager
def _readable(path: Path):
    """`path` if it is an intact finalised recording, else a salvaged copy of an unfinalised
    one (said on stderr); a damaged one is refused (`_damaged`)."""
    from ucm_bringup import mcap_recovery

    if path.is_dir():
        raise ValueError(f'`RUN.mcap` {path} is a directory, not a recording')
    if not path.is_file():
        raise ValueError(f'`RUN.mcap` {path} does not exist')
    if mcap_recovery.is_finalised(path):
        yield path
        return
    with tempfile.TemporaryDirectory(prefix='ucm_recover_') as tmp:
        copy = Path(tmp) / 'recovered.mcap'
        report = mcap_recovery.salvage(path, copy)
        if report.damage:
            raise _damaged(path, '; '.join(report.damage))
        print(
            f'[ucm] {path} is not finalised: {report.describe()}; `ucm recover` writes a '
            'finalised copy',
            file=sys.stderr,
        )
        yield copy


def _cmd_analyze(args) -> int:
    from ucm_bringup import analysis
    from ucm_bringup.mcap_reader import DamagedRecordingError

    run = Path(args.run)
    inputs = [('the recording analysed', run)]
    if args.csv:
        output_path.check_target(Path(args.csv), '--csv', args.force, inputs,
                                 parent_must_exist=True)  # fmt: skip
    if args.animate:
        output_path.check_target(Path(args.animate), '--animate', args.force, inputs,
                                 suffix='.gif', parent_must_exist=True)  # fmt: skip
    if args.plots:
        output_path.check_directory(Path(args.plots), '--plots')
    try:
        with _readable(run) as path:
            rec = analysis.load_recording(path)
            summary = analysis.summarize(rec)
            frame = analysis.load_marker_frame(path, rec) if args.plots else None
    except DamagedRecordingError as exc:
        raise _damaged(run, exc.what) from None
    # every file is made aside and checked before any target is touched
    with output_path.StagedOutputs(args.force, inputs) as outputs:
        if args.plots:
            stage = outputs.stage(Path(args.plots), '--plots')
            analysis.make_plots(rec, stage)
            if frame is not None:  # the 3-D picture Foxglove shows (README, "Watch a run in 3-D")
                analysis.plot_marker_frame(frame, rec.title, stage / 'markers.png')
        if args.csv:
            csv = Path(args.csv)
            analysis.write_csv(rec, outputs.stage(csv.parent, '--csv') / csv.name)
        if args.animate:
            gif = Path(args.animate)
            analysis.animate(rec, outputs.stage(gif.parent, '--animate') / gif.name)
        written = outputs.publish()
    if args.json:
        print(analysis.summary_json(summary))
    else:
        print(analysis.format_summary(summary))
    for path in written:
        print(f'[ucm] wrote {path}', file=sys.stderr)
    return 0


def _cmd_recover(args) -> int:
    from ucm_bringup import mcap_recovery

    src = Path(args.run)
    if src.is_dir() or not src.is_file():
        raise ValueError(f'`RUN` {src} is not a file')
    out = Path(args.out) if args.out else mcap_recovery.default_output(src)
    with output_path.lease_output(out, f'pid {os.getpid()}, ucm recover'):
        _check_out(out, args.force, [('the file recovered', src)], '')
        report = mcap_recovery.salvage(src, out)
    print(f'ucm recover: {report.describe()}; wrote {out}')
    return 0


def _cmd_lyapunov(args) -> int:
    from ucm_bringup import spectra
    from ucm_dynamics import scenarios

    sc = scenarios.load(args.scenario, args.set)
    print(spectra.format_spectra(sc.name, spectra.spectra(sc, args.duration), args.json))
    return 0


def _cmd_replay(args) -> int:
    from ucm_bringup import replay

    # replay.main reads argv as sys.argv does: the program name first
    argv = ['ucm replay', args.run] + (['--rate', str(args.rate)] if args.rate is not None else [])
    if args.topics:
        argv += ['--topics', *args.topics]
    if args.wait_for_subscribers:
        argv.append('--wait-for-subscribers')
    if args.live is not None:
        argv += ['--live', args.live]
    return replay.main(argv)


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def _sweep_plan(args):
    """The plan of ``ucm sweep`` and its directory (None: the default, `_sweep_lease`);
    `--resume DIR` takes the plan in DIR, and refuses a differing one given with it."""
    from ucm_bringup import sweep

    def asked(scenario: str):
        return sweep.make_plan(scenario, args.grid, args.random, args.samples, args.seed,
                               args.set, args.duration)  # fmt: skip

    if args.resume:
        directory = Path(args.resume)
        plan = sweep.load_plan(directory)
        if (args.scenario or args.grid or args.random) and not asked(
            args.scenario or plan.scenario
        ).same_sweep(plan):
            raise ValueError(f'this sweep is not the one in {directory}; `--resume DIR` alone '
                             'goes on with that one')  # fmt: skip
        return plan, directory
    if not args.scenario:
        raise ValueError('`SCENARIO` is missing (or give `--resume DIR` or `--plot DIR`)')
    if args.out:
        output_path.check_directory(Path(args.out), '--out')
    return asked(args.scenario), Path(args.out) if args.out else None


def _sweep_lease(plan, directory: Path | None):
    """Hold the sweep's directory while it runs (a second sweep into it is refused); the
    default is sweeps/<name>, or -2, -3, ... (a default never refuses a sweep)."""
    note = f'pid {os.getpid()}, ucm sweep'
    if directory is not None:
        return output_path.lease_output(directory, note)
    name = output_path.plain_stem(plan.name, 'name', 'sweeps/<name>', '--out DIR')
    return output_path.lease_free_name(Path('sweeps'), name, '', note)


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def _cmd_sweep(args) -> int:
    """``ucm sweep``: check everything, then run the points (`ucm_bringup.sweep`)."""
    from ucm_bringup import sweep

    if args.plot:
        if args.scenario or args.resume or args.grid or args.random:
            raise ValueError('`--plot DIR` draws the maps of a finished sweep; give it alone')
        from ucm_bringup import sweep_maps

        for path in sweep_maps.draw(Path(args.plot)):
            print(f'[ucm] wrote {path}', file=sys.stderr)
        return 0
    if args.workers is not None and (args.workers < 1 or args.scheduler):
        raise ValueError('`--workers` takes N >= 1, and not with `--scheduler`')
    plan, directory = _sweep_plan(args)
    with _sweep_lease(plan, directory) as free:
        directory = free or directory
        if not args.resume:
            sweep.start(plan, directory, args.force)
        todo = sweep.pending(plan, directory)
        seed = f', seed {plan.seed}' if plan.seed is not None else ''
        print(f'[ucm] sweep of {plan.scenario}: {len(plan.points)} points ({len(todo)} to run'
              f'{seed}) into {directory}', file=sys.stderr)  # fmt: skip
        start = time.perf_counter()
        signal.signal(signal.SIGTERM, _interrupt)  # as Ctrl-C: the rows so far are kept
        try:
            with sweep.cluster_client(args.workers, args.scheduler) as client:
                outcome = sweep.run_sweep(plan, directory, client, args.keep_runs)
        except KeyboardInterrupt:
            print(f'\nucm: interrupted; `{_ucm_command()} sweep --resume {directory}` runs the '
                  'points not yet written', file=sys.stderr)  # fmt: skip
            return EXIT_INTERRUPTED
    counts = ', '.join(f'{n} {status}' for status, n in sorted(outcome.counts.items()))
    print(f'[ucm] {outcome.ran} points ({counts or "none to run"}) in '
          f'{time.perf_counter() - start:.1f} s', file=sys.stderr)  # fmt: skip
    if outcome.written is None or outcome.counts.get('lost'):
        print(f'ucm: points are missing or lost; `{_ucm_command()} sweep --resume {directory}` '
              'runs them', file=sys.stderr)  # fmt: skip
        return EXIT_RUN_FAILED
    for path in outcome.written:
        print(f'[ucm] wrote {path}', file=sys.stderr)
    print(f'[ucm] next: {_ucm_command()} sweep --plot {directory}', file=sys.stderr)
    return 0


def _cmd_reproduce(args) -> int:
    """``ucm reproduce``: the thesis's examples, one report row per number
    (`ucm_bringup.reproduce`)."""
    from ucm_bringup.reproduce import command

    return command.run(args)


class _ReproduceHelp(argparse.HelpFormatter):
    """``ucm reproduce --help``: ``{groups}`` is the plants with a reproduction, read from
    the registry only when the help is printed (every ``ucm`` call builds the parser)."""

    def _get_help_string(self, action) -> str:
        text = super()._get_help_string(action)
        if '{groups}' in text:
            from ucm_bringup.reproduce.table import GROUPS

            text = text.replace('{groups}', ', '.join(GROUPS))
        return text


def _add_reproduce(sub) -> None:
    rep = sub.add_parser('reproduce', help="re-run the thesis's examples into one report",
                         formatter_class=_ReproduceHelp)  # fmt: skip
    length = rep.add_mutually_exclusive_group()
    length.add_argument('--quick', action='store_true',
                        help='shortened durations, fits CI (the default)')  # fmt: skip
    length.add_argument('--full', action='store_true', help="the thesis's durations")
    rep.add_argument('--only', metavar='GROUPS',
                     help='comma-separated: {groups} (default: all)')  # fmt: skip
    rep.add_argument('--out', metavar='DIR',
                     help='report directory (default runs/reproduce_quick or _full)')  # fmt: skip
    rep.add_argument('--workers', type=int, help='worker processes (default: cores)')
    rep.add_argument('--scheduler', metavar='ADDRESS',
                     help="a running dask scheduler's workers instead (as ucm sweep)")  # fmt: skip
    rep.add_argument('--force', action='store_true', help='replace an older report in --out')
    rep.set_defaults(func=_cmd_reproduce)


def _add_live(parser, what: str) -> None:
    from ucm_bringup.live import DEFAULT_HOST, DEFAULT_PORT

    parser.add_argument(
        '--live',
        nargs='?',
        const=str(DEFAULT_PORT),
        metavar='PORT',
        help=f'{what} to Foxglove over WebSocket as it goes, on {DEFAULT_HOST}:PORT (default '
        f'{DEFAULT_PORT}; HOST:PORT binds HOST; docs/live.md)',
    )


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog='ucm', description='Udwadia-Kalaba control of simulated plants.')
    sub = parser.add_subparsers(dest='command', required=True, parser_class=_Parser)
    sub.add_parser(
        'list', help="list the scenarios (built-in, then plant packages')"
    ).set_defaults(func=_cmd_list)
    show = sub.add_parser('show', help='print the fully resolved YAML of a scenario')
    show.add_argument('scenario', help='built-in name or YAML file')
    show.add_argument(
        '--set',
        action='append',
        default=[],
        metavar='KEY=VALUE',
        help='set a scenario field (dotted name, YAML value; repeated; default: the scenario)',
    )
    show.add_argument('--expand', action='store_true', help='explicit per-mass arrays')
    show.add_argument(
        '--ros-params',
        nargs='?',
        const='',
        metavar='DIR',
        help='write one ROS params file per node into DIR (default ros_params/<scenario>)',
    )
    show.add_argument(
        '--force', action='store_true', help='replace existing params files (--ros-params)'
    )
    show.set_defaults(func=_cmd_show)
    run = sub.add_parser('run', help='run a scenario and record it to MCAP')
    run.add_argument('scenario', help='built-in name (ucm list) or YAML file')
    run.add_argument(
        '--mode',
        choices=('embedded', 'lockstep', 'realtime'),
        default='lockstep',
        help='embedded: in-process, the law in the right-hand side; lockstep: the ROS graph '
        'on a sim clock that waits for every node (bit-identical to embedded --control-period); '
        'realtime: the graph paced to the wall clock (default: lockstep)',
    )
    run.add_argument('--duration', type=float, help='sim time [s]')
    run.add_argument('--out', help='recording path (default runs/<scenario>_<mode>.mcap)')
    run.add_argument(
        '--force', action='store_true', help='replace an existing --out (if the run records)'
    )
    run.add_argument('--control-period', type=float, help='sample-and-hold period [s]')
    run.add_argument(
        '--timeout', type=float, help='graph modes: longest silence of a node [s] (default 5)'
    )
    run.add_argument(
        '--ready-timeout',
        type=float,
        metavar='S',
        help='lockstep/realtime: wall time the nodes may take to start and match before tick '
        '0 [s] (default 60, or UCM_READY_TIMEOUT; a large state builds for longer)',
    )
    run.add_argument('--single-process', action='store_true', help='all nodes in one process')
    run.add_argument(
        '--start-paused',
        action='store_true',
        help='lockstep/realtime: the clock waits before tick 0 for '
        '`python -m ucm_plants.clock_ctl resume` (or step, until T)',
    )
    run.add_argument(
        '--real-time-factor', type=float, help='realtime mode: sim s per wall s (default 1)'
    )
    run.add_argument(
        '--namespace', metavar='NS', help='graph modes: ROS namespace of every node (not /clock)'
    )
    run.add_argument(
        '--discovery',
        choices=('localhost', 'subnet'),
        help='graph modes: DDS discovery range, this host only (default) or the attached '
        'networks too',
    )
    run.add_argument(
        '--set',
        action='append',
        default=[],
        metavar='KEY=VALUE',
        help='set a scenario field (dotted name, YAML value; repeated; default: the scenario)',
    )
    run.add_argument(
        '--controller',
        choices=('ucm', 'external'),
        help="lockstep: ucm's own controller node (default), or external: none is started and "
        'the plant waits each tick for the control of your node (the run prints how to attach)',
    )
    _add_live(run, 'serve the run')
    run.set_defaults(func=_cmd_run)
    analyze = sub.add_parser('analyze', help='metrics and plots of a recording')
    analyze.add_argument('run', help='RUN.mcap (an unfinalised one is salvaged first)')
    analyze.add_argument('--plots', metavar='DIR', help='write PNG plots here')
    analyze.add_argument('--json', action='store_true', help='print the metrics as JSON')
    analyze.add_argument(
        '--csv',
        metavar='FILE',
        help="export the states as CSV; energy, control, diagnostics and the plant's own "
        'histories go next to it (FILE_energy.csv, ...)',
    )
    analyze.add_argument(
        '--animate', metavar='FILE.gif', help='a GIF of the plant over time (a few seconds)'
    )
    analyze.add_argument(
        '--force', action='store_true', help='replace existing plots, CSV and GIF files'
    )
    analyze.set_defaults(func=_cmd_analyze)
    recover = sub.add_parser(
        'recover', help='salvage what an unfinalised (crashed) recording holds'
    )
    recover.add_argument('run', help='RUN.mcap.part, or any truncated MCAP')
    recover.add_argument('--out', help='finalised copy (default: RUN without .part)')
    recover.add_argument('--force', action='store_true', help='replace an existing --out')
    recover.set_defaults(func=_cmd_recover)
    lyap = sub.add_parser('lyapunov', help='Lyapunov spectra of a scenario (Benettin, QR)')
    lyap.add_argument('scenario', help='built-in name or YAML file')
    lyap.add_argument('--duration', type=float, default=1000.0, help='T [s] (thesis: 1000)')
    lyap.add_argument('--json', action='store_true', help='print the spectra as JSON')
    lyap.add_argument(
        '--set',
        action='append',
        default=[],
        metavar='KEY=VALUE',
        help='set a scenario field (dotted name, YAML value; repeated; default: the scenario)',
    )
    lyap.set_defaults(func=_cmd_lyapunov)
    replay = sub.add_parser('replay', help='republish a recording with /clock')
    replay.add_argument('run', help='RUN.mcap')
    replay.add_argument('--rate', type=float, help='sim seconds per wall second (0: max)')
    replay.add_argument('--topics', nargs='+', metavar='TOPIC', help='replay only these topics')
    replay.add_argument(
        '--wait-for-subscribers',
        action='store_true',
        help='wait (up to 30 s, saying so) until every topic has a subscriber, then replay',
    )
    _add_live(replay, 'serve the replayed messages')
    replay.set_defaults(func=_cmd_replay)
    sw = sub.add_parser('sweep', help='a parameter study: embedded runs on a dask cluster')
    sw.add_argument('scenario', nargs='?', help='built-in name or YAML file')
    sw.add_argument('--grid', action='append', default=[], metavar='KEY=V1,V2,...',
                    help='one axis of the grid (repeated: the cartesian product)')  # fmt: skip
    sw.add_argument('--random', action='append', default=[], metavar='KEY=LO:HI',
                    help='draw KEY uniformly from [LO, HI) (with --samples)')  # fmt: skip
    sw.add_argument('--samples', type=int, help='points of a --random sweep')
    sw.add_argument('--seed', type=int, help='seed of the --random draw (default: a new one)')
    sw.add_argument('--workers', type=int, help='local worker processes (default: cores)')
    sw.add_argument('--scheduler', metavar='ADDRESS', help='a running dask scheduler instead')
    sw.add_argument('--out', metavar='DIR', help='results directory (default sweeps/<scenario>)')
    sw.add_argument('--force', action='store_true', help='replace the sweep in --out')
    sw.add_argument('--keep-runs', action='store_true', help='keep each recording (DIR/runs)')
    sw.add_argument('--resume', metavar='DIR', help='run the missing points of the sweep in DIR')
    sw.add_argument('--plot', metavar='DIR', help='draw the maps of the sweep in DIR')
    sw.add_argument('--duration', type=float, help='sim time of every point [s]')
    sw.add_argument(
        '--set',
        action='append',
        default=[],
        metavar='KEY=VALUE',
        help='set a scenario field (dotted name, YAML value; repeated; default: the scenario)',
    )
    sw.set_defaults(func=_cmd_sweep)
    _add_reproduce(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ValueError as exc:
        print(f'ucm: error: {" ".join(str(exc).split())}', file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:
        print(f'ucm: error: {exc}', file=sys.stderr)
        return EXIT_RUN_FAILED
    except KeyboardInterrupt:
        print('\nucm: interrupted', file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == '__main__':
    run_main(main)

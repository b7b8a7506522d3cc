"""``scripts/ucm``: the user's door to ucm.

Subcommands::

    ucm list                                  built-in scenarios, one line each
    ucm show SCENARIO [--set k=v ...]         the fully resolved YAML, ready to edit
    ucm run SCENARIO [--mode embedded|lockstep|realtime] [--duration T] [--out RUN.mcap]
                     [--control-period P] [--single-process] [--set k=v ...]
    ucm analyze RUN.mcap [--plots DIR] [--json] [--csv FILE] [--animate FILE.gif]
    ucm replay RUN.mcap [--rate R]

Bad input ends with one line ``ucm: error: ...`` and exit code 2; a failed run exits 1.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import shlex
import sys
import time

EXIT_BAD_INPUT = 2
EXIT_RUN_FAILED = 1
EXIT_INTERRUPTED = 130


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # one line, exit 2 (argparse prints usage too)
        self.exit(EXIT_BAD_INPUT, f'ucm: error: {message}\n')


def _progress_printer(total: float, stream=sys.stderr):
    """Report sim time, percent and wall time about once a second."""
    start = time.monotonic()
    last = [0.0]

    def report(t: float) -> None:
        now = time.monotonic()
        if now - last[0] < 1.0 and t < total:
            return
        last[0] = now
        pct = 100.0 * t / total if total else 100.0
        stream.write(f'\r[ucm] t = {t:9.3f} / {total:g} s  {pct:5.1f}%  {now - start:7.1f} s wall')
        if t >= total:
            stream.write('\n')
        stream.flush()

    return report


def _cmd_list(args) -> int:
    from ucm_dynamics import scenarios

    rows = scenarios.builtin_descriptions()
    width = max(len(name) for name, _ in rows)
    for name, description in rows:
        print(f'{name:<{width}}  {description}')
    return 0


def _cmd_show(args) -> int:
    from ucm_dynamics import scenarios

    sc = scenarios.load(args.scenario, args.set)
    print(f'# scenario {sc.name}: every field, defaults filled in (schema: docs/scenarios.md)')
    if args.expand:
        import yaml

        print(yaml.safe_dump(sc.explicit_data(), sort_keys=False, default_flow_style=None))
    else:
        print(sc.to_yaml(), end='')
    return 0


def _default_out(name: str, mode: str) -> Path:
    return Path('runs') / f'{name}_{mode}.mcap'


def _print_summary(path: Path) -> None:
    from ucm_bringup import analysis

    rec = analysis.load_recording(path)
    print(f'[ucm] recorded {path} ({rec.t.size} states)')
    print(analysis.format_summary(analysis.summarize(rec)))


def _cmd_run(args) -> int:
    from ucm_dynamics import scenarios

    overrides = scenarios.parse_overrides(args.set)
    if args.duration is not None:
        overrides['run.duration'] = args.duration
    if args.control_period is not None:
        overrides['run.control_period'] = args.control_period
    sc = scenarios.load(args.scenario, overrides)
    out = Path(args.out) if args.out else _default_out(sc.name, args.mode)
    command = shlex.join(['ucm', *sys.argv[1:]])
    if args.mode == 'embedded':
        from ucm_bringup.embedded import run_embedded

        if args.single_process:
            raise ValueError('`--single-process` applies to lockstep/realtime runs only')
        print(
            f'[ucm] embedded run of {sc.name}: {sc.duration:g} s, {sc.integrator.method}, '
            f'control {"continuous" if sc.control_period is None else sc.control_period}',
            file=sys.stderr,
        )
        run_embedded(sc, out, command=command, progress=_progress_printer(sc.duration))
    else:
        from ucm_bringup.launch import RunConfig, run_graph

        period = sc.control_period if sc.control_period is not None else sc.record_period
        # Ticking faster than the record period (a stiff plant ticks every few µs):
        # the recorder keeps one message per record period of each topic; the rest is
        # counted and the decimation written into the file's metadata.
        config = RunConfig(
            mode=args.mode,
            out=out,
            control_period=period,
            single_process=args.single_process,
            real_time_factor=args.real_time_factor,
            record_period=sc.record_period if period < sc.record_period else None,
            command=command,
        )
        result = run_graph(sc, config)
        if not result.ok:
            who = f' ({result.failed})' if result.failed else ''
            print(f'ucm: run failed{who}: {result.reason}', file=sys.stderr)
            if out.is_file():
                print(f'[ucm] partial recording kept: {out}', file=sys.stderr)
            return EXIT_RUN_FAILED
        print(
            f'[ucm] {result.ticks} ticks in {result.wall_s:.1f} s wall '
            f'({result.ticks_per_s:.0f} ticks/s)',
            file=sys.stderr,
        )
    _print_summary(out)
    return 0


def _cmd_analyze(args) -> int:
    from ucm_bringup import analysis

    rec = analysis.load_recording(args.run)
    summary = analysis.summarize(rec)
    if args.json:
        print(analysis.summary_json(summary))
    else:
        print(analysis.format_summary(summary))
    if args.plots:
        for path in analysis.make_plots(rec, args.plots):
            print(f'[ucm] wrote {path}', file=sys.stderr)
    if args.csv:
        for path in analysis.write_csv(rec, args.csv):
            print(f'[ucm] wrote {path}', file=sys.stderr)
    if args.animate:
        print(f'[ucm] wrote {analysis.animate(rec, args.animate)}', file=sys.stderr)
    return 0


def _cmd_replay(args) -> int:
    from ucm_bringup import replay

    # replay.main reads argv as sys.argv does: the program name first
    argv = ['ucm replay', args.run] + (['--rate', str(args.rate)] if args.rate is not None else [])
    return replay.main(argv)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog='ucm', description='Udwadia-Kalaba control of simulated plants.')
    sub = parser.add_subparsers(dest='command', required=True, parser_class=_Parser)
    sub.add_parser('list', help='list the built-in scenarios').set_defaults(func=_cmd_list)
    show = sub.add_parser('show', help='print the fully resolved YAML of a scenario')
    show.add_argument('scenario', help='built-in name or YAML file')
    show.add_argument('--set', action='append', default=[], metavar='KEY=VALUE')
    show.add_argument('--expand', action='store_true', help='explicit per-mass arrays')
    show.set_defaults(func=_cmd_show)
    run = sub.add_parser('run', help='run a scenario and record it to MCAP')
    run.add_argument('scenario', help='built-in name (ucm list) or YAML file')
    run.add_argument('--mode', choices=('embedded', 'lockstep', 'realtime'), default='lockstep')
    run.add_argument('--duration', type=float, help='sim time [s]')
    run.add_argument('--out', help='recording path (default runs/<scenario>_<mode>.mcap)')
    run.add_argument('--control-period', type=float, help='sample-and-hold period [s]')
    run.add_argument('--single-process', action='store_true', help='all nodes in one process')
    run.add_argument('--real-time-factor', type=float, default=1.0, help='realtime mode')
    run.add_argument('--set', action='append', default=[], metavar='KEY=VALUE')
    run.set_defaults(func=_cmd_run)
    analyze = sub.add_parser('analyze', help='metrics and plots of a recording')
    analyze.add_argument('run', help='RUN.mcap')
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
    analyze.set_defaults(func=_cmd_analyze)
    replay = sub.add_parser('replay', help='republish a recording with /clock')
    replay.add_argument('run', help='RUN.mcap')
    replay.add_argument('--rate', type=float, help='sim seconds per wall second (0: max)')
    replay.set_defaults(func=_cmd_replay)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ValueError as exc:
        print(f'ucm: error: {exc}', file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print('\nucm: interrupted; the recording was finalised', file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == '__main__':
    sys.exit(main())

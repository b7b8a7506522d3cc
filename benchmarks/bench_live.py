"""What watching a run live costs it (docs/live.md, "What a viewer costs the run").

Usage::

    .venv/bin/python benchmarks/bench_live.py [--duration 20] [--rounds 2] [--json]

1. ``lockstep``: Ex. 1 (101 masses, P = 0.01 s) in lockstep, started paused so that a viewer
   is subscribed before tick 0, in four variants taken in turn each round: no ``--live``;
   ``--live`` and no viewer; a viewer that reads everything (every topic); a slow viewer
   that subscribes to every topic and never reads. Reports the loop's ticks/s of each (the
   run's own wall-time line: start-up and finalising excluded) and its ratio to the run
   without ``--live`` (medians over the rounds, all in this one call: only ratios compare;
   ``paired``: the median over the rounds of each round's ratio, which cancels a load that
   drifts from round to round),
   and the CPU time of the whole run (every node and the CLI: ``RUSAGE_CHILDREN``; the
   viewer runs in this process and is not counted), which a loaded host distorts less.
2. ``tee``: `LiveTee.log` per message (a 101-mass state) in-process, with no subscriber and
   with a reading viewer subscribed [µs/message].
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import re
import resource
import statistics
import subprocess
import sys
import tempfile
import time

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / 'tests'))  # the test viewer and run watch: one client for both

from live_viewer import Viewer, free_port  # noqa: E402
from run_watch import ClockWatch, finish, lines_of  # noqa: E402

PERIOD = 0.01
VARIANTS = ('plain', 'live, no viewer', 'live, reading viewer', 'live, slow viewer')
TICKS_PER_S = re.compile(r'loop [\d.]+ s \((\d+) ticks/s\)')


def lockstep_run(variant: str, duration: float, tmp: Path) -> tuple[float, float]:
    """(ticks/s of the loop, CPU seconds of the whole run) of one run of `variant`."""
    port = free_port()
    args = [sys.executable, '-m', 'ucm_bringup.cli', 'run', 'ex1_homogeneous', '--force',
            '--out', str(tmp / 'run.mcap'), '--duration', str(duration),
            '--control-period', str(PERIOD), '--start-paused']  # fmt: skip
    if variant != 'plain':
        args += ['--live', str(port)]
    env = dict(os.environ, PYTHONUNBUFFERED='1')
    env.pop('ROS_DOMAIN_ID', None)  # a free one, chosen by the run
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env, cwd=REPO)  # fmt: skip
    lines_of(proc, 'stdout')
    found, _ = lines_of(proc).wait_for(r'ROS_DOMAIN_ID=(\d+) ', 300)
    viewer = None
    if 'reading' in variant:
        viewer = Viewer(port, (), proc)
    elif 'slow' in variant:
        topics = ['/clock', '/lattice/state', '/lattice/control', '/lattice/energy',
                  '/lattice/wrench', '/lattice/markers']  # fmt: skip
        viewer = Viewer(port, topics, proc, reads=False)
    with ClockWatch(PERIOD, domain=int(found.group(1)), proc=proc) as watch:
        watch.wait_until_paused()
        watch.resume()
    err = finish(proc, 1800)
    if proc.returncode != 0:
        raise SystemExit(f'{variant}: the run failed ({proc.returncode}):\n{err[-2000:]}')
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime
    if viewer is not None and viewer.reads:
        viewer.wait_closed()
    return float(TICKS_PER_S.findall(err)[-1]), cpu


def tee_cost(messages: int = 20000) -> dict[str, float]:
    """µs per `LiveTee.log` of a 101-mass state, unwatched and watched by a reading viewer."""
    import numpy as np

    from ucm_bringup.live import LiveTee
    from ucm_msgs_py import cdr, schemas

    names = [f'q{i}' for i in range(101)]
    data = cdr.JointStateEncoder(names).encode(0, np.zeros(101), np.zeros(101), np.zeros(101))
    port = free_port()
    out = {}
    with LiveTee(str(port)) as tee:
        full = 'sensor_msgs/msg/JointState'
        tee.add_channel(1, '/lattice/state', full, schemas.schema_text(full).encode())
        for label in ('no subscriber', 'reading viewer'):
            if label == 'reading viewer':
                viewer = Viewer(port, ['/lattice/state'])
                while not tee._channels[1].has_sinks():
                    time.sleep(0.01)
            start = time.perf_counter()
            for k in range(messages):
                tee.log(1, data, k)
            out[label] = (time.perf_counter() - start) / messages * 1e6
        viewer.close()
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=20.0, help='sim time per run [s]')
    parser.add_argument('--rounds', type=int, default=2, help='runs of each variant')
    parser.add_argument(
        '--variants', type=int, nargs='+', default=[0, 1, 2, 3],
        help='which variants, by index: ' + ', '.join(f'{i} {v}' for i, v in enumerate(VARIANTS)),
    )  # fmt: skip
    parser.add_argument('--json', action='store_true')
    args = parser.parse_args()
    variants = [VARIANTS[0], *(VARIANTS[i] for i in args.variants if i != 0)]
    rates: dict[str, list[float]] = {v: [] for v in variants}
    cpus: dict[str, list[float]] = {v: [] for v in variants}
    with tempfile.TemporaryDirectory(prefix='ucm_bench_live_') as tmp:
        for _ in range(args.rounds):
            for variant in variants:
                rate, cpu = lockstep_run(variant, args.duration, Path(tmp))
                rates[variant].append(rate)
                cpus[variant].append(cpu)
    plain, plain_cpu = statistics.median(rates['plain']), statistics.median(cpus['plain'])
    ticks = round(args.duration / PERIOD)
    result = {
        'duration_s': args.duration,
        'rounds': args.rounds,
        'ticks_per_s': rates,
        'ratio_to_plain': {v: statistics.median(r) / plain for v, r in rates.items()},
        'paired': {
            v: statistics.median(a / b for a, b in zip(r, rates['plain'], strict=True))
            for v, r in rates.items()
        },
        'cpu_s': cpus,
        'cpu_ratio_to_plain': {v: statistics.median(c) / plain_cpu for v, c in cpus.items()},
        'extra_cpu_ms_per_tick': {
            v: (statistics.median(c) - plain_cpu) / ticks * 1e3 for v, c in cpus.items()
        },
        'tee_us_per_message': tee_cost(),
    }
    if args.json:
        print(json.dumps(result, indent=1))
        return 0
    print(f'lockstep Ex. 1, {args.duration:g} s sim, {args.rounds} rounds: loop ticks/s '
          '(ratio of medians), CPU s of the run (ratio; extra ms per tick)')  # fmt: skip
    for v in variants:
        runs = ', '.join(f'{r:.0f}' for r in rates[v])
        cpu = ', '.join(f'{c:.1f}' for c in cpus[v])
        wall, share = result['ratio_to_plain'][v], result['cpu_ratio_to_plain'][v]
        extra = result['extra_cpu_ms_per_tick'][v]
        paired = result['paired'][v]
        print(f'  {v:22s} {runs:>24s}  x{wall:.2f} (paired x{paired:.2f})   {cpu:>18s}  '
              f'x{share:.2f} ({extra:+.2f})')  # fmt: skip
    for label, us in result['tee_us_per_message'].items():
        print(f'  LiveTee.log, {label}: {us:.2f} us/message')
    return 0


if __name__ == '__main__':
    sys.exit(main())

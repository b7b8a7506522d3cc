"""Benchmark of written objectives against the built-in laws they restate.

Usage: ``scripts/bench objectives [--quick] [--json] [--gyro-duration T] [--beam-duration T]``.

What it measures (issue "Control objectives you write"), all in the same call:

1. Whole CLI runs, ``scripts/ucm run NAME --mode embedded``, wall and CPU time of the
   process: gyro Ex. 1 (``gyro_ex1_sine_chain``, the compiled closed form; and its
   ``control.solver=uk`` Python path) against ``gyro_sync_written``, and the beam's Ex. 1
   (``beam_ctrl_ex1_clamp_tip``) against ``beam_clamp_written``. The ratio written /
   built-in is what the issue bounds (<= 1.5).
   A third gyro run writes a different objective (other gains, a time-dependent offset):
   the rows are a tape (data, `ucm_dynamics.objectives.compiled`), so a new objective
   compiles nothing; each run's ``[ucm] compiling`` lines (numba compiles, with an empty
   cache) are counted.
2. Loading: the time to build each scenario (the objective parsed, derived, compiled and
   checked at the initial state) and, for the written ones, the objective alone, the tape,
   and the first and second 1 s compiled runs in-process (the first loads the kernels
   from numba's cache).
3. One evaluation of each law at the initial state [us] (the Python path of the nodes),
   and for the written ones one sample of the compiled samples kernel (recorded blocks).

The machine is shared: wall and CPU times are both reported, with the load average at the
start; the ratios use CPU time.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import resource
import subprocess
import sys
import tempfile
import time
import timeit

import numpy as np

from ucm_dynamics import objectives, scenarios

REPO = Path(__file__).resolve().parents[1]
PAIRS = {
    'gyros': ('gyro_ex1_sine_chain', 'gyro_sync_written'),
    'beam': ('beam_ctrl_ex1_clamp_tip', 'beam_clamp_written'),
}
#: another objective on the gyros: the same tape kernels, no compile
OTHER_GYRO_OBJECTIVE = (
    "control.constraints=[{holonomic: 'q[master] - q[slave1] - 0.01*sin(t)', c: 2, k: 3}, "
    "{holonomic: 'q[master] - q[slave2]', c: 1.5, k: 2}, "
    "{holonomic: 'q[master] - q[slave3]', c: 1, k: 2}, "
    "{holonomic: 'q[slave3] - q[slave4]', c: 1, k: 1}]"
)


def cli_run(name: str, duration: float, directory: Path, extra=()) -> dict:
    """Wall and CPU time [s] of ``ucm run NAME --mode embedded`` in a child process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    out = directory / f'{name}.mcap'
    proc = subprocess.run(
        [sys.executable, '-m', 'ucm_bringup.cli', 'run', name, '--mode', 'embedded', '--out',
         str(out), '--force', '--duration', str(duration), *extra],
        check=True, capture_output=True, text=True, cwd=REPO,
        env=dict(os.environ, OPENBLAS_NUM_THREADS='1'),
    )  # fmt: skip
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    compiles = proc.stderr.count('[ucm] compiling')
    return {'wall_s': wall, 'cpu_s': cpu, 'compiles': compiles}


def loading(name: str) -> dict:
    """Scenario build time [s], objective build time [s] and one law call [us]."""
    start = time.perf_counter()
    scenario = scenarios.load(name)
    build = time.perf_counter() - start
    out = {'build_s': build}
    control = scenario.data['control']
    if control['law'] == 'constraints':
        start = time.perf_counter()
        objectives.objective(
            control['constraints'],
            scenario.names,
            control['params'],
            initial=(0.0, scenario.q0, scenario.v0),
        )
        out['objective_s'] = time.perf_counter() - start
    law, q, v = scenario.law, scenario.q0, scenario.v0
    law(0.0, q, v)
    count = 2000
    out['law_us'] = (
        min(timeit.repeat(lambda: law(0.1, q, v), number=count, repeat=3)) / count * 1e6
    )
    if control['law'] == 'constraints':
        out.update(compiled_loading(scenario, count))
    return out


def compiled_loading(scenario, count: int) -> dict:
    """The tape's build [s], two 1 s compiled runs [s] and one compiled sample [us]
    (empty where the plant has no compiled right-hand side)."""
    from ucm_dynamics.objectives.compiled import build_tape

    law, q, v = scenario.law, scenario.q0, scenario.v0
    start = time.perf_counter()
    build_tape(law.objective)
    out = {'tape_s': time.perf_counter() - start}
    for key in ('first_run_s', 'second_run_s'):
        start = time.perf_counter()
        run = law.continuous_run(q, v, 1.0, scenario.integrator, scenario.record_period)
        if run is None:
            return out
        for _ in run:
            pass
        out[key] = time.perf_counter() - start
    t = np.full(count, 0.1)
    qs, vs = np.tile(q, (count, 1)), np.tile(v, (count, 1))
    law.solve_samples(t[:1], qs[:1], vs[:1])
    best = min(timeit.repeat(lambda: law.solve_samples(t, qs, vs), number=1, repeat=3))
    out['sample_us'] = best / count * 1e6
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--quick', action='store_true', help='gyros 20 s, beam 0.05 s')
    parser.add_argument('--json', action='store_true')
    parser.add_argument('--gyro-duration', type=float, default=None)
    parser.add_argument('--beam-duration', type=float, default=None)
    args = parser.parse_args(argv)
    durations = {
        'gyros': args.gyro_duration or (20.0 if args.quick else 200.0),
        'beam': args.beam_duration or (0.05 if args.quick else 0.5),
    }
    report = {'load_average': os.getloadavg()[0], 'runs': {}, 'loading': {}}
    with tempfile.TemporaryDirectory() as tmp:
        directory = Path(tmp)
        for plant, (builtin, written) in PAIRS.items():
            duration = durations[plant]
            runs = {
                builtin: cli_run(builtin, duration, directory),
                written: cli_run(written, duration, directory),
            }
            if plant == 'gyros':
                runs[f'{written} (another objective)'] = cli_run(
                    written, duration, directory, ('--set', OTHER_GYRO_OBJECTIVE)
                )
                runs[f'{builtin} (solver uk)'] = cli_run(
                    builtin, duration, directory, ('--set', 'control.solver=uk')
                )
            ratio = runs[written]['cpu_s'] / runs[builtin]['cpu_s']
            report['runs'][plant] = {'duration_s': duration, 'runs': runs, 'ratio_cpu': ratio}
        for builtin, written in PAIRS.values():
            for name in (builtin, written):
                report['loading'][name] = loading(name)
    if args.json:
        print(json.dumps(report, indent=2))
        return 0
    print(f'load average at the start: {report["load_average"]:.2f}')
    print('\nwhole CLI runs, --mode embedded (CPU time of the process):')
    for plant, entry in report['runs'].items():
        print(f'  {plant}, {entry["duration_s"]:g} s simulated:')
        for name, run in entry['runs'].items():
            print(f'    {name:<50} wall {run["wall_s"]:7.2f} s   cpu {run["cpu_s"]:7.2f} s'
                  f'   compiles {run["compiles"]}')  # fmt: skip
        print(f'    ratio written / built-in (cpu): {entry["ratio_cpu"]:.2f}')
    print('\nloading and one evaluation at the initial state:')
    for name, entry in report['loading'].items():
        objective = f'   objective {entry["objective_s"]:.3f} s' if 'objective_s' in entry else ''
        build, law = entry['build_s'], entry['law_us']
        print(f'  {name:<28} build {build:.3f} s{objective}   law {law:.1f} us')
        if 'tape_s' in entry:
            runs = ''.join(
                f'   {label} {entry[key]:.3f} s'
                for key, label in (('first_run_s', '1 s run, first'), ('second_run_s', 'second'))
                if key in entry
            )
            sample = (
                f'   compiled sample {entry["sample_us"]:.2f} us' if 'sample_us' in entry else ''
            )
            print(f'  {"":<28} tape {entry["tape_s"]:.3f} s{runs}{sample}')
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""Benchmark of ``ucm sweep``: throughput on a local cluster against the serial loop, the
engine's cost per point, and a worker's memory over many points.

Usage: ``scripts/bench sweep [--workers 2] [--rss-points 200] [--rounds 2] [--quick] [--json]``.

All in one run, ratios against baselines measured in the same run (issue 29):

1. **Throughput.** The 40-point Ex. 1 grid (``control.alpha0`` 8 values x ``control.h_star``
   5 values, continuous law, 25 s each) run by the serial loop in this process
   (`ucm_bringup.sweep.serial_rows`: the same `run_point` one after the other) and by
   `run_sweep` on a `local_cluster` of N workers. *Warm*: each worker has run one point
   first (its imports and compiled kernels loaded, as after the first points of any
   sweep); *cold*: the cluster's start and the first points included (what one short
   ``ucm sweep`` call costs). Best of ``--rounds``; the tables must be equal bit for bit.
2. **Overhead per point.** The grid on one warm worker: the client's wall per point against
   the point's own time in the worker (``wall_s``: build, run, summary); the difference is
   scheduling, transfer and appending the row.
3. **Memory.** A ``--rss-points`` random sweep on N workers: each worker's resident memory
   after each of its points (``worker_rss_MB``), its first tenth against its last.

The machine is shared with other work: the load average at the start and end is reported;
wall time is what parallel throughput is about, so the ratios use it.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time

from ucm_bringup import sweep

GRID = [
    'control.alpha0=0.02,0.05,0.1,0.2,0.3,0.5,0.7,1.0',
    'control.h_star=100,125,150,175,200',
]
QUICK_GRID = ['control.alpha0=0.05,0.1,0.2,0.5', 'control.h_star=120,150']


def _warm(client) -> None:
    """Run one point on every worker (imports, compiled kernels from the cache)."""
    plan = sweep.make_plan('ex1_homogeneous', ['control.alpha0=0.1'], duration=1.0)
    futures = [
        client.submit(sweep.run_point, plan.raw, plan.overrides(0), workers=[w], pure=False)
        for w in client.scheduler_info()['workers']
    ]
    client.gather(futures)


def _cpu(client) -> float:
    """CPU time [s] of this process (client and, for a local cluster, the scheduler) and
    of every worker process."""
    return time.process_time() + sum(client.run(time.process_time).values())


def _sweep_wall(plan, client, rows=None) -> tuple[float, float, object]:
    """Wall and CPU time [s] (`_cpu`) of `run_sweep` of `plan` into a fresh directory,
    and its table."""
    import pyarrow.parquet as pq

    with tempfile.TemporaryDirectory(prefix='bench_sweep_') as tmp:
        sweep.start(plan, tmp, force=False)
        cpu, start = _cpu(client), time.perf_counter()
        sweep.run_sweep(plan, tmp, client, log=None, on_row=rows)
        wall, cpu = time.perf_counter() - start, _cpu(client) - cpu
        return wall, cpu, pq.read_table(os.path.join(tmp, sweep.RESULTS_PARQUET))


def _numbers(results) -> str:
    """The table but for `sweep.PLACE_COLUMNS` as JSON text: floats as their shortest
    round-trip repr, so equal text is equal bits (NaN included)."""
    keep = [n for n in results.column_names if n not in sweep.PLACE_COLUMNS]
    return json.dumps(results.select(keep).to_pylist())


def throughput(plan, workers: int, rounds: int) -> dict:
    from distributed import Client

    sweep.run_point(plan.raw, plan.overrides(0))  # this process's kernels, as the workers'
    serial, serial_cpu, warm, warm_cpu, cold = [], [], [], [], []
    reference = None
    for _ in range(rounds):
        start, cpu = time.perf_counter(), time.process_time()
        rows = sweep.serial_rows(plan)
        serial.append(time.perf_counter() - start)
        serial_cpu.append(time.process_time() - cpu)
        reference = _numbers(sweep.table(plan, rows))
        start = time.perf_counter()
        with sweep.local_cluster(workers) as cluster, Client(cluster) as client:
            _, _, results = _sweep_wall(plan, client)
            cold.append(time.perf_counter() - start)
            assert _numbers(results) == reference, 'the sweep differs from the serial loop'
            _warm(client)
            wall, cpu, results = _sweep_wall(plan, client)
            warm.append(wall)
            warm_cpu.append(cpu)
            assert _numbers(results) == reference
    bare = [row['wall_s'] for row in rows.values()]
    return {
        'points': len(plan.points),
        'workers': workers,
        'serial_wall_s': min(serial),
        'serial_cpu_s': min(serial_cpu),
        'sweep_warm_wall_s': min(warm),
        'sweep_warm_cpu_s': min(warm_cpu),
        'sweep_cold_wall_s': min(cold),
        'speedup_warm': min(serial) / min(warm),
        'speedup_cold': min(serial) / min(cold),
        # on `workers` idle cores the sweep's CPU spreads over them: the speed-up it allows
        'speedup_warm_cpu_bound': workers * min(serial_cpu) / min(warm_cpu),
        'point_mean_s': statistics.fmean(bare),
        'tables_equal': True,
    }


def overhead(plan) -> dict:
    from distributed import Client

    with sweep.local_cluster(1) as cluster, Client(cluster) as client:
        _warm(client)
        rows = {}
        wall, _, _ = _sweep_wall(plan, client, lambda i, row: rows.update({i: row}))
    inside = sum(row['wall_s'] for row in rows.values())
    n = len(rows)
    return {
        'points': n,
        'client_wall_per_point_s': wall / n,
        'worker_wall_per_point_s': inside / n,
        'overhead_per_point_s': (wall - inside) / n,
        'overhead_fraction': (wall - inside) / inside,
    }


def memory(points: int, workers: int) -> dict:
    from distributed import Client

    plan = sweep.make_plan('ex1_homogeneous', random=['control.alpha0=0.05:0.5'],
                           samples=points, seed=1)  # fmt: skip
    order: dict[str, list[float]] = {}
    with sweep.local_cluster(workers) as cluster, Client(cluster) as client:
        _warm(client)
        _sweep_wall(plan, client, lambda i, row: order.setdefault(row['worker'], []).append(
            row['worker_rss_MB']))  # fmt: skip
    out = {}
    for number, rss in enumerate(order.values()):
        tenth = max(1, len(rss) // 10)
        first, last = statistics.median(rss[:tenth]), statistics.median(rss[-tenth:])
        out[f'worker {number}'] = {
            'points': len(rss),
            'rss_first_tenth_MB': first,
            'rss_last_tenth_MB': last,
            'rss_max_MB': max(rss),
            'growth_MB': last - first,
        }
    return out


def text(result: dict) -> str:
    t, o = result['throughput'], result['overhead']
    load = ', '.join(f'{a:.1f}' for a in result['load_average_start'])
    lines = [
        f'ucm sweep benchmark; load average {load} at start, '
        f'{result["load_average_end"][0]:.1f} at end ({os.cpu_count()} cores)',
        '',
        f'throughput, {t["points"]}-point Ex. 1 grid (a point: {t["point_mean_s"]:.3f} s):',
        f'  serial loop                 {t["serial_wall_s"]:8.2f} s',
        f'  sweep, {t["workers"]} warm workers        {t["sweep_warm_wall_s"]:8.2f} s   '
        f'{t["speedup_warm"]:.2f}x',
        f'  sweep, cluster start incl.  {t["sweep_cold_wall_s"]:8.2f} s   '
        f'{t["speedup_cold"]:.2f}x',
        f'  CPU: serial {t["serial_cpu_s"]:.2f} s, sweep {t["sweep_warm_cpu_s"]:.2f} s (all '
        f'processes): on {t["workers"]} idle cores at most {t["speedup_warm_cpu_bound"]:.2f}x',
        f'  tables equal bit for bit: {t["tables_equal"]}',
        '',
        f'engine overhead, {o["points"]} points on 1 worker:',
        f'  client wall per point       {o["client_wall_per_point_s"] * 1e3:8.1f} ms',
        f'  point in the worker         {o["worker_wall_per_point_s"] * 1e3:8.1f} ms',
        f'  overhead per point          {o["overhead_per_point_s"] * 1e3:8.1f} ms '
        f'({100 * o["overhead_fraction"]:.1f} % of the point)',
        '',
        'worker memory (RSS after each point):',
    ]
    for name, m in result['memory'].items():
        lines.append(
            f'  {name}: {m["points"]} points, first tenth {m["rss_first_tenth_MB"]:.1f} MB, '
            f'last tenth {m["rss_last_tenth_MB"]:.1f} MB (growth {m["growth_MB"]:+.1f} MB, '
            f'max {m["rss_max_MB"]:.1f} MB)'
        )
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--workers', type=int, default=2)
    parser.add_argument('--rss-points', type=int, default=200)
    parser.add_argument('--rounds', type=int, default=2)
    parser.add_argument('--quick', action='store_true', help='8 points, 1 round (a smoke run)')
    parser.add_argument('--json', action='store_true')
    args = parser.parse_args(argv)
    grid = QUICK_GRID if args.quick else GRID
    rounds, rss_points = (1, 20) if args.quick else (args.rounds, args.rss_points)
    plan = sweep.make_plan('ex1_homogeneous', grid)
    result = {'load_average_start': os.getloadavg()}
    result['throughput'] = throughput(plan, args.workers, rounds)
    result['overhead'] = overhead(plan)
    result['memory'] = memory(rss_points, args.workers)
    result['load_average_end'] = os.getloadavg()
    if args.json:
        json.dump(result, sys.stdout, indent=2)
        print()
    else:
        print(text(result))
    return 0


if __name__ == '__main__':
    sys.exit(main())

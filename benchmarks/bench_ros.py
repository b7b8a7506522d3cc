"""ROS graph benchmark (``scripts/bench ros``): lockstep ticks/s against the rclpy floor, and
the sampled-data study of Ex. 1.

1. Floor: a JointState ping-pong between two processes (101 positions, velocities and
   efforts, like a lattice state), with the executor of `ucm_nodes.executors` and the
   state QoS, for both executor kinds. A lockstep tick needs three hops (clock -> plant ->
   controller -> clock/plant), i.e. 1.5 round trips, so the floor is
   ``round_trips_per_s / 1.5`` ticks/s.
2. Lockstep ticks/s of the 101-mass lattice (Ex. 1, P = 0.01 s), multi-process and
   single-process, next to the physics-only cost of one tick (`advance_held` + law) measured
   in the same run.
3. Sampled-data study: the energy of Ex. 1 run in lockstep with control periods
   0.1 ... 0.001 s against the continuous embedded run, over ``--horizon`` seconds (the
   thesis's 500 s is too slow at P = 1e-3 s: 500 000 ticks), as a table and a PNG.

Usage: ``scripts/bench ros [--horizon 20] [--periods 0.1,0.01,0.001] [--skip-study]
[--plot benchmarks/out/ros_sampled.png] [--round-trips 3000]``
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

ECHO_IN, ECHO_OUT = '/ucm_bench/ping', '/ucm_bench/pong'


def _echo(kind: str) -> None:
    """Child: republish every ping as a pong until killed."""
    import rclpy
    from sensor_msgs.msg import JointState

    from ucm_msgs_py import qos
    from ucm_nodes.executors import make_executor

    rclpy.init()
    node = rclpy.create_node('ucm_bench_echo')
    pub = node.create_publisher(JointState, ECHO_OUT, qos.STATE_QOS)
    node.create_subscription(JointState, ECHO_IN, pub.publish, qos.STATE_QOS)
    executor = make_executor(kind)
    executor.add_node(node)
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.5)
    except Exception:
        pass


def ping_pong(kind: str, round_trips: int) -> dict[str, float]:
    """Median round trip [us] and round trips/s between two processes."""
    import rclpy
    from rclpy.task import Future
    from sensor_msgs.msg import JointState

    from ucm_msgs_py import codecs, qos
    from ucm_nodes.executors import make_executor

    child = subprocess.Popen([sys.executable, __file__, '--echo', kind])
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node('ucm_bench_ping', context=context)
        pub = node.create_publisher(JointState, ECHO_IN, qos.STATE_QOS)
        names = [f'm{i + 1}' for i in range(101)]
        msg = codecs.state_msg(names, np.ones(101), np.ones(101), np.zeros(101), 0)
        times: list[float] = []
        done = Future()
        sent = [0.0]

        def on_pong(_):
            times.append(time.perf_counter() - sent[0])
            if len(times) >= round_trips:
                done.set_result(True)
                return
            sent[0] = time.perf_counter()
            pub.publish(msg)

        sub = node.create_subscription(JointState, ECHO_OUT, on_pong, qos.STATE_QOS)
        executor = make_executor(kind, context=context)
        executor.add_node(node)
        deadline = time.monotonic() + 30
        while pub.get_subscription_count() < 1 or sub.get_publisher_count() < 1:
            executor.spin_once(timeout_sec=0.05)
            if time.monotonic() > deadline:
                raise RuntimeError('echo process never matched')
        time.sleep(0.3)
        t0 = time.perf_counter()
        sent[0] = t0
        pub.publish(msg)
        while not done.done() and time.perf_counter() - t0 < 120:
            executor.spin_once(timeout_sec=0.1)
        wall = time.perf_counter() - t0
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
        child.terminate()
        try:
            child.wait(5)
        except subprocess.TimeoutExpired:
            child.kill()
    return {
        'median_us': 1e6 * statistics.median(times),
        'round_trips_per_s': len(times) / wall,
    }


def physics_cost(scenario, period: float, ticks: int = 200) -> float:
    """Seconds per tick of the physics alone: law + one held interval (advance_held)."""
    from ucm_dynamics.simulate import advance_held

    q, v = scenario.q0.copy(), scenario.v0.copy()
    t0 = time.perf_counter()
    for k in range(ticks):
        u = scenario.law(k * period, q, v)
        q, v, _ = advance_held(
            scenario.model, u, k * period, (k + 1) * period, q, v, scenario.integrator
        )
    return (time.perf_counter() - t0) / ticks


def lockstep_rate(scenario, period, duration, single, kind, workdir, record=True) -> dict:
    from ucm_bringup.launch import run_graph

    env = dict(os.environ, UCM_EXECUTOR=kind)
    old = os.environ.get('UCM_EXECUTOR')
    os.environ['UCM_EXECUTOR'] = kind  # single-process mode reads it in this process
    try:
        summary = run_graph(
            scenario,
            mode='lockstep',
            out=Path(workdir) / f'rate_{kind}_{int(single)}.mcap' if record else None,
            duration=duration,
            control_period=period,
            single_process=single,
            show_progress=False,
            env=env,
            participant_timeout=30.0,
        )
    finally:
        if old is None:
            os.environ.pop('UCM_EXECUTOR', None)
        else:
            os.environ['UCM_EXECUTOR'] = old
    if not summary.ok:
        raise RuntimeError(f'lockstep run failed: {summary.failed}: {summary.reason}')
    return {'ticks': summary.ticks, 'ticks_per_s': summary.ticks_per_s}


def sampled_study(periods, horizon, workdir, plot_path):
    """Energy error of lockstep runs vs the continuous embedded run, on a 0.1 s grid."""
    from ucm_bringup.launch import run_graph
    from ucm_bringup.mcap_io import read_run
    from ucm_dynamics import scenarios
    from ucm_dynamics.simulate import simulate_continuous, simulate_sampled
    from ucm_msgs_py import codecs

    grid = 0.1
    scenario = scenarios.load('ex1_homogeneous')
    h_star = scenario.data['control']['h_star']

    def energy_into(store):
        def record(t, q, v, u):
            store[round(t / grid)] = scenario.model.energy(q, v)

        return record

    cont: dict[int, float] = {}
    simulate_continuous(
        scenario.model, scenario.law, scenario.q0, scenario.v0, horizon, scenario.integrator,
        grid, recorder=energy_into(cont),
    )  # fmt: skip
    rows = []
    for period in periods:
        t0 = time.perf_counter()
        summary = run_graph(
            scenario,
            mode='lockstep',
            out=Path(workdir) / f'study_{period:g}.mcap',
            duration=horizon,
            control_period=period,
            record_period=grid,
            show_progress=False,
            participant_timeout=30.0,
        )
        wall = time.perf_counter() - t0
        if not summary.ok:
            raise RuntimeError(f'P = {period}: {summary.failed}: {summary.reason}')
        run = read_run(summary.out, ['/lattice/state'])
        ros: dict[int, float] = {}
        for _, msg in run.topics['/lattice/state']:
            stamp, q, v, _ = codecs.state_from_msg(msg)
            ros[round(stamp * 1e-9 / grid)] = scenario.model.energy(q, v)
        # the same run in process (simulate_sampled): the lockstep run must equal it
        emb: dict[int, float] = {}
        simulate_sampled(
            scenario.model, scenario.law, scenario.q0, scenario.v0, horizon, period,
            scenario.integrator, grid,
            recorder=energy_into(emb),
        )  # fmt: skip
        keys = sorted(set(ros) & set(cont))
        err = np.array([abs(ros[k] - cont[k]) / h_star for k in keys])
        ros_vs_emb = max(abs(ros[k] - emb[k]) / h_star for k in keys)
        rows.append(
            {
                'period': period,
                'ticks': summary.ticks,
                'ticks_per_s': summary.ticks_per_s,
                'wall_s': wall,
                'max_err': float(err.max()),
                'end_err': float(err[-1]),
                'end_from_target': abs(ros[keys[-1]] - h_star) / h_star,
                'ros_vs_embedded': ros_vs_emb,
            }
        )
        r = rows[-1]
        print(
            f'  P = {period:<7g} ticks {r["ticks"]:>6}  {r["ticks_per_s"]:6.0f} ticks/s  '
            f'max|H-Hc|/H* {r["max_err"]:.3e}  end {r["end_err"]:.3e}  '
            f'|H(T)-H*|/H* {r["end_from_target"]:.3e}  ros-vs-embedded {ros_vs_emb:.1e}',
            flush=True,
        )
    _plot(rows, horizon, plot_path)
    return rows


def _plot(rows, horizon, path):
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    p = np.array([r['period'] for r in rows])
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.loglog(p, [r['max_err'] for r in rows], 'o-', label=f'max over [0, {horizon:g}] s')
    ax.loglog(p, [r['end_err'] for r in rows], 's--', label=f'at t = {horizon:g} s')
    ax.axhline(1e-6, color='k', lw=0.8, ls=':', label='1e-6')
    ax.set_xlabel('control period P [s]')
    ax.set_ylabel('|H_lockstep - H_continuous| / H*')
    ax.loglog(p, [r['end_from_target'] for r in rows], '^:', label='|H(T) - H*| / H*')
    ax.set_title('Ex. 1 (101 masses): lockstep sample-and-hold vs continuous', fontsize=10)
    ax.legend()
    ax.grid(True, which='both', alpha=0.3)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='scripts/bench ros')
    parser.add_argument('--echo', help=argparse.SUPPRESS)
    parser.add_argument('--round-trips', type=int, default=3000)
    parser.add_argument('--rate-duration', type=float, default=10.0, help='sim s per rate run')
    parser.add_argument('--horizon', type=float, default=20.0, help='study horizon [s]')
    parser.add_argument('--periods', default='0.1,0.05,0.02,0.01,0.005,0.002,0.001')
    parser.add_argument('--skip-study', action='store_true')
    parser.add_argument('--plot', type=Path, default=Path('benchmarks/out/ros_sampled.png'))
    args = parser.parse_args(argv)
    if args.echo:
        _echo(args.echo)
        return 0
    os.environ.setdefault('ROS_DOMAIN_ID', str(90 + os.getpid() % 10))
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    from ucm_dynamics import scenarios
    from ucm_nodes.executors import DEFAULT_EXECUTOR

    print(f'ROS_DOMAIN_ID={os.environ["ROS_DOMAIN_ID"]}, default executor: {DEFAULT_EXECUTOR}')
    floors = {}
    print('1. rclpy floor: JointState(101) ping-pong between two processes, state QoS')
    for kind in ('events', 'single'):
        floors[kind] = ping_pong(kind, args.round_trips)
        f = floors[kind]
        print(
            f'  {kind:<7} median round trip {f["median_us"]:7.0f} us, '
            f'{f["round_trips_per_s"]:6.0f} round trips/s -> floor '
            f'{f["round_trips_per_s"] / 1.5:6.0f} ticks/s (3 hops per tick)',
            flush=True,
        )
    scenario = scenarios.load('ex1_homogeneous')
    period = 0.01
    phys = physics_cost(scenario, period)
    print(
        f'2. lockstep, Ex. 1 lattice (101 masses, DOP853), P = {period} s, '
        f'{args.rate_duration:g} s of sim time, recorder on'
    )
    print(
        f'  physics alone (law + advance_held): {1e3 * phys:.2f} ms/tick = {1 / phys:.0f} ticks/s'
    )
    with tempfile.TemporaryDirectory(prefix='ucm_bench_ros_') as tmp:
        for kind in ('events', 'single'):
            for single in (False, True):
                r = lockstep_rate(scenario, period, args.rate_duration, single, kind, tmp)
                floor_tick = 1 / (1 / (floors[kind]['round_trips_per_s'] / 1.5) + phys)
                where = 'one process ' if single else 'processes   '
                print(
                    f'  {kind:<7} {where} {r["ticks_per_s"]:6.0f} ticks/s   '
                    f'floor+physics {floor_tick:6.0f} ticks/s   '
                    f'ratio {r["ticks_per_s"] / floor_tick:.2f}',
                    flush=True,
                )
        r = lockstep_rate(scenario, period, args.rate_duration, False, 'events', tmp, False)
        floor_tick = 1 / (1 / (floors['events']['round_trips_per_s'] / 1.5) + phys)
        print(
            f'  events  processes, no recorder {r["ticks_per_s"]:6.0f} ticks/s   '
            f'ratio {r["ticks_per_s"] / floor_tick:.2f}',
            flush=True,
        )
        if not args.skip_study:
            periods = [float(p) for p in args.periods.split(',')]
            print(
                f'3. sampled-data study, Ex. 1, lockstep (processes), horizon {args.horizon:g} s '
                '(500 s at P = 1e-3 would be 500 000 ticks), error on a 0.1 s grid'
            )
            rows = sampled_study(periods, args.horizon, tmp, args.plot)
            ok = [r['period'] for r in rows if r['max_err'] <= 1e-6]
            ok_end = [r['period'] for r in rows if r['end_err'] <= 1e-6]
            best, best_end = max(ok, default='none'), max(ok_end, default='none')
            print(
                f'  largest P with max error <= 1e-6: {best}; '
                f'with error at t = {args.horizon:g} s <= 1e-6: {best_end}'
            )
            print(f'  plot: {args.plot}')
    return 0


if __name__ == '__main__':
    sys.exit(main())

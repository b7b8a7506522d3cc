"""ROS graph benchmark (``scripts/bench ros``): lockstep ticks/s against the rclpy floor,
start-up, recorder throughput against the bare-subscription floor, and the sampled-data
study of Ex. 1 (docs/ros_graph.md).

1. ``floor``: a JointState ping-pong between two processes (101 positions, velocities and
   efforts, like a lattice state), with the executor of `ucm_nodes.executors` and the
   state QoS, for both executor kinds (median round trip and round trips per second).
2. ``lockstep``: ticks/s of the 101-mass lattice (Ex. 1, P = 0.01 s), multi-process and
   single-process, against the ceiling ``1 / (median round trip + in-process work of a
   tick)``, both measured in this run: a tick's critical path is two hops (state ->
   controller, control -> plant; the clock's hop runs beside the controller's), and the
   work is the nodes' encodes, decodes, law and held interval (`physics_cost`).
3. ``startup``: ``--startup-runs`` (6) short lockstep runs with a recorder; min / median /
   max of launch -> every node built, built -> tick 0 sent (discovery, matching, the clock's
   settle), tick 0 sent -> complete (the clock's ``start_s``), the whole run
   (`RunSummary.ready_s`, ``first_tick_s``, ``start_s``, ``wall_s``).
4. ``throughput``: ``--tp-publishers`` (2) publisher processes, the topics split between
   them, send a lattice run's recorded topics at stepped rates (``--tp-rates``,
   ``--tp-step`` s each, every step started in all of them at once) to a real
   ``ucm_bringup.record`` process and, as the floors, to bare raw subscriptions with the same
   executor writing nothing (a Python callback per message, the old recorder's receiving;
   a list's ``append`` emptied on a 10 ms timer, the recorder's now); per step the messages
   in the MCAP (or received) per topic against those sent, and the catch-up time of the
   receiver's progress. Reports the highest sustained msg/s of each and the ratios, the
   receivers' and the publishers' CPU per message and the cores 50k msg/s would take
   (``UCM_BENCH_TARGETS=recorder`` runs only some sweeps, ``UCM_BENCH_PROFILE=FILE`` runs
   the recorder under cProfile).
5. ``study``: the energy of Ex. 1 run in lockstep with control periods 0.1 ... 0.001 s
   against the continuous embedded run, over ``--horizon`` seconds (the thesis's 500 s is
   too slow at P = 1e-3 s: 500 000 ticks), as a table and a PNG.

Usage: ``scripts/bench ros [--only floor,lockstep,startup,throughput,study] [--horizon 20]
[--periods 0.1,0.01,0.001] [--skip-study] [--plot benchmarks/out/ros_sampled.png]
[--round-trips 3000] [--startup-runs 6] [--tp-rates 5000,10000,...] [--tp-step 3]
[--tp-publishers 2] [--tp-clock from-state|subscribed]``
"""

from __future__ import annotations

import argparse
import contextlib
import itertools
import os
from pathlib import Path
import re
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
    from ucm_nodes.executors import make_executor, spin_slice

    rclpy.init()
    node = rclpy.create_node('ucm_bench_echo')
    pub = node.create_publisher(JointState, ECHO_OUT, qos.STATE_QOS)
    # raw bytes both ways, as the nodes send and read them: no rclpy (de)serialisation
    node.create_subscription(JointState, ECHO_IN, pub.publish, qos.STATE_QOS, raw=True)
    executor = make_executor(kind)
    executor.add_node(node)
    try:
        while rclpy.ok():
            spin_slice(executor, 0.5)
    except Exception:
        pass


def ping_pong(kind: str, round_trips: int) -> dict[str, float]:
    """Median round trip [us] and round trips/s between two processes: raw CDR bytes of a
    101-joint state both ways, each spun as the nodes spin (`spin_slice`)."""
    import rclpy
    from rclpy.task import Future
    from sensor_msgs.msg import JointState

    from ucm_msgs_py import qos
    from ucm_msgs_py.run_encoders import PlantEncoders
    from ucm_nodes.executors import make_executor, spin_slice

    child = subprocess.Popen([sys.executable, __file__, '--echo', kind])
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node('ucm_bench_ping', context=context)
        pub = node.create_publisher(JointState, ECHO_IN, qos.STATE_QOS)
        names = [f'm{i + 1}' for i in range(101)]
        msg = PlantEncoders(names, 'bench').state(0, np.ones(101), np.ones(101), np.zeros(101))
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

        sub = node.create_subscription(JointState, ECHO_OUT, on_pong, qos.STATE_QOS, raw=True)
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
            spin_slice(executor, 0.1, done)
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


def physics_cost(scenario, period: float, ticks: int = 200, rounds: int = 7) -> float:
    """Seconds per tick of the in-process work of a lockstep tick, as the nodes do it: the
    plant's state and energy encoded (`run_encoders`), the controller's decode, law and
    control and wrench encodes, the plant's decode of the control and its held interval
    (`advance_held`). Warmed up first (numba cache load, first dispatch); the best of
    `rounds` rounds of the same `ticks` ticks from the initial state: on this shared
    machine one round varies 0.29-0.57 ms per tick within a second, and the ceiling should
    not drop, nor the ratio rise, because a round was slow."""
    from ucm_dynamics.outputs import energy_table
    from ucm_dynamics.simulate import advance_held, prepare_held
    from ucm_msgs_py import cdr
    from ucm_msgs_py.run_encoders import ControllerEncoders, PlantEncoders

    sc, out = scenario, scenario.spec.outputs
    plant = PlantEncoders(sc.names, 'bench')
    controller = ControllerEncoders(sc.actuated_names, 'bench')
    state_in, control_in = cdr.Decoder(cdr.JOINT_STATE), cdr.Decoder(cdr.JOINT_STATE)
    prepare_held(sc.model, sc.integrator)

    def tick(k, q, v, applied):
        t_ns = round(k * period * 1e9)
        data = plant.state(t_ns, q, v, out.state_effort(sc, applied[None])[0])
        labels, values = energy_table(out.energies(sc, np.array([k * period]), q[None], v[None]))
        plant.energy(t_ns, labels, values[0])
        state = state_in.decode(data)
        u = np.asarray(sc.law(k * period, np.array(state.position), np.array(state.velocity)))
        answer = controller.control(t_ns, u[sc.actuated])
        frames, forces, torques = out.wrenches(sc, u[None])
        controller.wrenches(t_ns, frames, forces[0], torques[0])
        held = np.zeros(q.size)
        held[sc.actuated] = control_in.decode(answer).effort
        q, v, _ = advance_held(sc.model, held, k * period, (k + 1) * period, q, v, sc.integrator)
        return q, v, held

    tick(0, sc.q0.copy(), sc.v0.copy(), np.zeros(sc.q0.size))  # warm-up
    per_tick = []
    for _ in range(rounds):
        q, v, applied = sc.q0.copy(), sc.v0.copy(), np.zeros(sc.q0.size)
        t0 = time.perf_counter()
        for k in range(ticks):
            q, v, applied = tick(k, q, v, applied)
        per_tick.append((time.perf_counter() - t0) / ticks)
    return min(per_tick)


@contextlib.contextmanager
def _environment(name: str, value: str):
    """``os.environ[name] = value`` for the block, then as it was."""
    old = os.environ.get(name)
    os.environ[name] = value
    try:
        yield
    finally:
        if old is None:
            os.environ.pop(name, None)
        else:
            os.environ[name] = old


def _lockstep(scenario, **config):
    """`run_graph` in lockstep (watchdog 30 s); raises if the run failed."""
    from ucm_bringup.launch import run_graph

    summary = run_graph(scenario, mode='lockstep', participant_timeout=30.0, **config)
    if not summary.ok:
        raise RuntimeError(f'lockstep run failed: {summary.failed}: {summary.reason}')
    return summary


def lockstep_rate(scenario, period, duration, single, kind, workdir, record=True) -> dict:
    # single-process mode reads UCM_EXECUTOR in this process, the nodes from `env`
    with _environment('UCM_EXECUTOR', kind):
        summary = _lockstep(
            scenario,
            out=Path(workdir) / f'rate_{kind}_{int(single)}.mcap' if record else None,
            duration=duration,
            control_period=period,
            single_process=single,
            show_progress=False,
            env=dict(os.environ, UCM_EXECUTOR=kind),
        )
    return {'ticks': summary.ticks, 'ticks_per_s': summary.ticks_per_s}


class _TickLog:
    """The launcher's log stream: each progress line (``..., tick N, ...``) samples the CPU
    time of the run's node processes (`_child_cpu`) at that tick."""

    def __init__(self) -> None:
        self.samples: list[tuple[int, dict[str, float]]] = []

    def write(self, text: str) -> None:
        for line in text.splitlines():
            found = re.search(r'\[ucm\] t = .*, tick (\d+),', line)
            if found:
                cpu = _child_cpu()
                if cpu:  # the launcher is this process: its CPU (all threads) counts too
                    cpu[LAUNCHER] = {'cpu': time.process_time()}
                self.samples.append((int(found.group(1)), cpu))

    def flush(self) -> None:
        pass


def _child_cpu() -> dict[str, dict[str, float]]:
    """Per child process of this one started as ``python -m MODULE``, by module: ``cpu``,
    utime + stime [s] (``/proc/PID/stat`` fields 14, 15), and the voluntary context switches
    (wake-ups) of its threads by kind: ``main`` (the Python thread that runs the executor),
    ``dds.shm`` / ``dds.udp`` (Fast DDS receive threads), ``dds.ev`` (its timed events).
    """
    ticks = os.sysconf('SC_CLK_TCK')
    me = os.getpid()
    out = {}
    for entry in os.listdir('/proc'):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f'/proc/{entry}/stat').read_text()
            argv = Path(f'/proc/{entry}/cmdline').read_bytes().split(b'\0')
            fields = stat[stat.rindex(')') + 2 :].split()
            if int(fields[1]) != me or b'-m' not in argv:
                continue
            row = {'cpu': (int(fields[11]) + int(fields[12])) / ticks}
            tasks = os.listdir(f'/proc/{entry}/task')
        except (OSError, IndexError, ValueError):
            continue  # a process that just ended
        for task in tasks:
            try:
                comm = Path(f'/proc/{entry}/task/{task}/comm').read_text().strip()
                status = Path(f'/proc/{entry}/task/{task}/status').read_text()
            except OSError:
                continue  # a thread that just ended
            kind = 'main' if task == entry else comm.rsplit('.', 1)[0]
            if kind in WAKE_KINDS:
                row[(kind, task)] = int(status.split('voluntary_ctxt_switches:')[1].split()[0])
        out[argv[argv.index(b'-m') + 1].decode()] = row
    return out


#: thread kinds whose wake-ups `cpu_per_tick` counts
WAKE_KINDS = ('main', 'dds.shm', 'dds.udp', 'dds.ev')
#: shortest ``--cpu-duration`` [s of sim time]: `cpu_per_tick` skips the first 200 ticks (2 s)
CPU_MIN_DURATION = 5.0
#: `cpu_per_tick`'s row of the launcher (`run_graph` runs in this process)
LAUNCHER = 'launcher (this process)'


class TooShortError(RuntimeError):
    """`cpu_per_tick`'s run ended before two progress lines past the start-up."""


def cpu_per_tick(scenario, period: float, duration: float, workdir, skip: int = 200) -> dict:
    """CPU time per tick [s] of each node process of a lockstep run with a recorder, between
    the first progress line past tick `skip` (start-up excluded) and the last one."""
    log = _TickLog()
    with _environment('UCM_PROGRESS_INTERVAL', '0.5'):
        summary = _lockstep(
            scenario,
            out=Path(workdir) / 'cpu.mcap',
            duration=duration,
            control_period=period,
            show_progress=True,
            log=log,
        )
    samples = [(k, cpu) for k, cpu in log.samples if k > skip and cpu]
    if len(samples) < 2:
        raise TooShortError(
            f'{len(samples)} progress line(s) past tick {skip} (2 needed; ticks seen: '
            f'{[k for k, _ in log.samples]})'
        )
    # not the last line: the run's end, when the nodes' threads are already going away
    (k0, c0), (k1, c1) = samples[0], samples[-2 if len(samples) > 2 else -1]
    per_tick = {}
    for m in c1.keys() & c0.keys():  # a thread's wake-ups count if it lived through both
        row = per_tick[m] = {'cpu': (c1[m]['cpu'] - c0[m]['cpu']) / (k1 - k0)}
        for key in c1[m].keys() & c0[m].keys() - {'cpu'}:
            row[key[0]] = row.get(key[0], 0.0) + (c1[m][key] - c0[m][key]) / (k1 - k0)
    return {'ticks': k1 - k0, 'per_tick': per_tick, 'ticks_per_s': summary.ticks_per_s}


# -- 3. start-up ---------------------------------------------------------------------------
def startup_times(scenario, runs: int, workdir, record: bool = True) -> list[dict]:
    """`runs` short lockstep runs (0.2 s of sim time): the launcher's phases per run."""
    out = []
    for i in range(runs):
        summary = _lockstep(
            scenario,
            out=Path(workdir) / f'start_{i}.mcap' if record else None,
            duration=0.2,
            control_period=0.01,
            show_progress=False,
        )
        out.append(
            {
                'ready_s': summary.ready_s,
                'match_s': summary.first_tick_s - summary.ready_s,
                'start_s': summary.start_s,
                'wall_s': summary.wall_s,
            }
        )
    return out


def _spread(values) -> str:
    return (
        f'min {min(values):6.3f}  median {statistics.median(values):6.3f}  max {max(values):6.3f}'
    )


def sampled_study(periods, horizon, workdir, plot_path):
    """Energy error of lockstep runs vs the continuous embedded run, on a 0.1 s grid."""
    from ucm_bringup.launch import run_graph
    from ucm_bringup.mcap_reader import read_run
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


# -- 4. recorder throughput ------------------------------------------------------------------
# The topics of a lattice run the recorder receives, per tick (Ex. 1: state, control, energy,
# one wrench per actuated body = 2); `/clock` is written by the recorder from the state's
# stamps in lockstep (``clock_from``), or received as published (``--clock subscribed``).
TP_PLANT = 'lattice'
TP_WRENCHES = 2
TP_STEP_NS = 1000 * 1_000_000_000  # step s carries stamps in [s, s + 1) x 1000 s
TP_TICK_NS = 1_000_000  # 1 ms between the stamps of one step
# A step is sustained when nothing is lost and the receiver's progress reaches the step's
# last tick within TP_KEPT_UP x the step's duration after the last publication.
TP_KEPT_UP = 0.1
TP_CATCH_UP_LIMIT_S = 30.0


def _tp_messages(run_id: str, clock: bool) -> list[tuple[str, str, bytes]]:
    """(topic, type, CDR template) of one tick, in publication order; the stamp is patched."""
    from rclpy.serialization import serialize_message

    from ucm_msgs_py import codecs, topics

    n = 101
    names = [f'm{i + 1}' for i in range(n)]
    ones = np.ones(n)
    out = []
    if clock:
        out.append((topics.CLOCK, topics.CLOCK_TYPE, serialize_message(codecs.clock_msg(1))))
    out.append(
        (
            topics.state_topic(TP_PLANT),
            topics.JOINT_STATE_TYPE,
            serialize_message(codecs.state_msg(names, ones, ones, ones, 1, run_id)),
        )
    )
    out.append(
        (
            topics.control_topic(TP_PLANT),
            topics.JOINT_STATE_TYPE,
            serialize_message(codecs.control_msg(names, ones, 1, run_id)),
        )
    )
    energy = dict(zip(codecs.ENERGY_NAMES, (1.0, 2.0, 3.0, 4.0), strict=True))
    out.append(
        (
            topics.energy_topic(TP_PLANT),
            topics.JOINT_STATE_TYPE,
            serialize_message(codecs.energy_msg(1, energy, run_id)),
        )
    )
    frames = [f'm{i + 1}' for i in range(TP_WRENCHES)]
    wrenches = codecs.wrench_msgs(frames, np.ones((TP_WRENCHES, 3)), np.ones((TP_WRENCHES, 3)), 1)
    for w in wrenches:
        out.append((topics.wrench_topic(TP_PLANT), topics.WRENCH_TYPE, serialize_message(w)))
    return out


def _tp_publisher(spec: str) -> None:
    """Child: publish this process's share of the run's topics (``cfg['topics']``; the
    publishers of one sweep split the topics between them) one step at a time, as the parent
    says on stdin (a JSON line per step: ``step``, ``rate`` = the total offered msg/s,
    ``step_s``). After each step it waits until the receiver's progress
    (``/ucm/record/progress``: the lowest latest stamp of state and control) reaches the
    step's last tick, and prints one JSON line (sent per topic, monotonic start and end of
    the step, catch-up time after it). Prints ``matched`` once every publisher has a
    subscriber; stays until stdin closes (the writers keep their history)."""
    import json
    import struct

    import rclpy
    from rosgraph_msgs.msg import Clock

    from ucm_msgs_py import codecs, qos, schemas, topics
    from ucm_nodes.executors import make_executor

    cfg = json.loads(spec)
    rclpy.init()
    node = rclpy.create_node(f'ucm_bench_publisher_{cfg["index"]}')
    messages = _tp_messages(cfg['run_id'], cfg['clock'])
    per_tick = len(messages)  # of every publisher together: the offered rate's unit
    plan = []
    pubs = {}
    for topic, type_name, template in messages:
        if topic not in cfg['topics']:
            continue
        if topic not in pubs:
            profile = qos.offered_qos(topic, cfg['depth'])
            pubs[topic] = node.create_publisher(schemas.message_class(type_name), topic, profile)
        plan.append((topic, pubs[topic].publish, template))
    progress = [-1]
    node.create_subscription(
        Clock,
        topics.RECORD_PROGRESS,
        lambda m: progress.__setitem__(0, codecs.clock_from_msg(m)),
        qos.BARRIER_QOS,
    )
    executor = make_executor()
    executor.add_node(node)
    deadline = time.monotonic() + 60
    while any(p.get_subscription_count() < 1 for p in pubs.values()):
        if time.monotonic() > deadline:
            print('unmatched', flush=True)
            return
        executor.spin_once(timeout_sec=0.02)
    time.sleep(0.5)
    print('matched', flush=True)
    stamp = struct.Struct('<iI')
    for line in iter(sys.stdin.readline, ''):
        order = json.loads(line)
        s, rate, step_s = order['step'], order['rate'], order['step_s']
        tick_rate = rate / per_tick
        n_ticks = max(1, int(tick_rate * step_s))
        base = s * TP_STEP_NS
        bufs = [(publish, bytearray(template)) for _, publish, template in plan]
        k = 0
        start = time.monotonic()
        t0 = time.perf_counter()
        while k < n_ticks:
            due = min(n_ticks, int((time.perf_counter() - t0) * tick_rate) + 1)
            if due <= k:
                time.sleep(0.0005)
                continue
            for tick in range(k, due):
                sec, nsec = divmod(base + tick * TP_TICK_NS, 1_000_000_000)
                for publish, buf in bufs:
                    stamp.pack_into(buf, 4, sec, nsec)
                    publish(bytes(buf))
            k = due
        t1 = time.perf_counter()
        end = time.monotonic()
        last = base + (n_ticks - 1) * TP_TICK_NS
        while progress[0] < last and time.perf_counter() - t1 < cfg['catch_up_limit_s']:
            executor.spin_once(timeout_sec=0.01)
        catch_up = time.perf_counter() - t1 if progress[0] >= last else None
        sent = {topic: 0 for topic, _, _ in plan}
        for topic, _, _ in plan:
            sent[topic] += n_ticks
        row = {'step': s, 'ticks': n_ticks, 'sent': sent, 'start': start, 'end': end}
        print(json.dumps({**row, 'catch_up': catch_up}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


def _tp_bare(spec: str) -> None:
    """Child (the floor): bare raw subscriptions of the same topics, with the executor and
    spin loop of the recorder, writing nothing. ``cfg['take']``: ``callback`` (a Python
    callback per message keeps the stamp's 8 bytes: the floor of the recorder before its
    batches) or ``append`` (the recorder's receiving now: the callback is a list's own
    append, and the 10 ms timer takes the lists' messages, keeping their stamps' 8 bytes).
    Progress as the recorder reports it (a 10 ms wall timer: the lowest latest stamp of state
    and control). On SIGINT one JSON line: received per step and topic."""
    import json
    import signal

    import rclpy
    from rclpy.clock import Clock as RclpyClock
    from rclpy.clock import ClockType
    from rclpy.signals import SignalHandlerOptions
    from rosgraph_msgs.msg import Clock

    from ucm_bringup.record import spin_until_stopped
    from ucm_msgs_py import codecs, qos, schemas, topics

    cfg = json.loads(spec)
    append = cfg['take'] == 'append'
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('ucm_bench_bare')
    got: dict[str, list] = {}
    pending: dict[str, list] = {}
    for topic, type_name, _ in _tp_messages(cfg['run_id'], cfg['clock']):
        if topic in got:
            continue
        keep = got[topic] = []
        if append:
            callback = (pending.setdefault(topic, [])).append
        else:

            def callback(data, append=keep.append):
                append(data[4:12])

        node.create_subscription(
            schemas.message_class(type_name),
            topic,
            callback,
            qos.qos_for_topic(topic),
            raw=True,
        )
    watched = [got[topics.state_topic(TP_PLANT)], got[topics.control_topic(TP_PLANT)]]
    progress_pub = node.create_publisher(Clock, topics.RECORD_PROGRESS, qos.BARRIER_QOS)
    published = [-1]

    class Stop:
        stop_reason = None
        last_receive = time.monotonic()
        drain_timeout = 0.2

    stop = Stop()

    def report():
        for topic, batch in pending.items():
            if batch:
                got[topic].extend([data[4:12] for data in batch])
                del batch[:]
                stop.last_receive = time.monotonic()
        if not all(watched):
            return
        stamps = [codecs.stamp_from_cdr(b'\0\1\0\0' + w[-1]) for w in watched]
        if min(stamps) > published[0]:
            published[0] = min(stamps)
            progress_pub.publish(codecs.clock_msg(published[0]))

    node.create_timer(0.01, report, clock=RclpyClock(clock_type=ClockType.STEADY_TIME))
    signal.signal(signal.SIGINT, lambda *a: setattr(stop, 'stop_reason', 'SIGINT'))
    from ucm_nodes.executors import make_executor

    executor = make_executor()
    executor.add_node(node)
    print('ucm_node ready', flush=True)
    spin_until_stopped(stop, executor)
    report()
    per_step: dict[int, dict[str, int]] = {}
    for topic, stamps in got.items():
        secs = np.frombuffer(b''.join(stamps), '<i4')[::2]
        for sec in secs // (TP_STEP_NS // 1_000_000_000):
            row = per_step.setdefault(int(sec), {})
            row[topic] = row.get(topic, 0) + 1
    print(json.dumps({str(k): v for k, v in per_step.items()}), flush=True)


class _Proc:
    """A child process whose output lines are collected by a thread."""

    def __init__(self, argv: list[str], env: dict[str, str]) -> None:
        import threading

        self.proc = subprocess.Popen(
            argv,
            env=env,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            bufsize=1,
        )
        self.lines: list[str] = []
        self.seen = 0  # lines before this one were returned by `next_line`
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line.rstrip('\n'))

    def wait_line(self, prefix: str, timeout: float) -> str:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for line in self.lines:
                if line.startswith(prefix):
                    return line
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        tail = '\n'.join(self.lines[-15:])
        raise RuntimeError(
            f'no {prefix!r} from {self.proc.args[:4]} (exit {self.proc.poll()}):\n{tail}'
        )

    def next_line(self, prefix: str, timeout: float) -> str | None:
        """The next line after the last one returned that starts with `prefix`; None if
        none came within `timeout` [s] (or the process ended)."""
        deadline = time.monotonic() + timeout
        while True:
            while self.seen < len(self.lines):
                line = self.lines[self.seen]
                self.seen += 1
                if line.startswith(prefix):
                    return line
            if time.monotonic() > deadline or self.proc.poll() is not None:
                return None
            time.sleep(0.01)

    def send(self, line: str) -> None:
        self.proc.stdin.write(line + '\n')
        self.proc.stdin.flush()

    def cpu_s(self) -> float:
        """User + system CPU seconds of the process so far (/proc)."""
        fields = Path(f'/proc/{self.proc.pid}/stat').read_text().rsplit(')', 1)[1].split()
        return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')

    def stop(self, timeout: float = 60.0) -> None:
        import signal

        if self.proc.poll() is None:
            self.proc.stdin.close()  # the publisher waits for that
            self.proc.send_signal(signal.SIGINT)
        try:
            self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait(5)
        self.reader.join(5)


def _count_recording(path: Path) -> dict[int, dict[str, int]]:
    """Messages per step (stamp // TP_STEP_NS) and topic of a recording (log time = stamp)."""
    from mcap.reader import make_reader

    per_step: dict[int, dict[str, int]] = {}
    with open(path, 'rb') as f:
        reader = make_reader(f)
        channels = {}
        for _, channel, message in reader.iter_messages():
            topic = channels.setdefault(channel.id, channel.topic)
            row = per_step.setdefault(message.log_time // TP_STEP_NS, {})
            row[topic] = row.get(topic, 0) + 1
    return per_step


def _tp_split(topics_: list[str], publishers: int) -> list[list[str]]:
    """The topics of each publisher process: round robin in publication order."""
    return [topics_[i::publishers] for i in range(publishers) if topics_[i::publishers]]


def _tp_sweep(target, rates, step_s, pause_s, clock, env, workdir, depth, publishers) -> dict:
    """One receiver (`target`: 'recorder', or the floor 'bare' / 'bare-append', see
    `_tp_bare`) against the stepped publishers; every publisher runs each step at once."""
    import json

    from ucm_bringup.launch import write_params_file
    from ucm_msgs_py import topics

    run_id = f'ucm-bench-{os.getpid()}'
    cfg = {
        'run_id': run_id,
        'clock': clock,
        'depth': depth,
        'catch_up_limit_s': TP_CATCH_UP_LIMIT_S,
    }
    out = Path(workdir) / f'throughput_{int(clock)}.mcap'
    if target == 'recorder':
        recorded = sorted({t for t, _, _ in _tp_messages(run_id, clock)} | {topics.CLOCK})
        params = {
            'use_sim_time': False,
            'output': str(out),
            'topics': recorded,
            'clock_from': '' if clock else topics.state_topic(TP_PLANT),
            'run_id': run_id,
            'history_depth': depth,
        }
        params_file = write_params_file(
            {'/**/ucm_recorder': params}, Path(workdir) / 'recorder.yaml'
        )
        profile = os.environ.get('UCM_BENCH_PROFILE')  # cProfile output of the recorder
        prof = ['-m', 'cProfile', '-o', profile] if profile else []
        argv = [sys.executable, *prof, '-m', 'ucm_bringup.record', '--ros-args']
        receiver = _Proc([*argv, '--params-file', str(params_file)], env)
    else:
        take = 'append' if target == 'bare-append' else 'callback'
        receiver = _Proc(
            [sys.executable, __file__, '--tp-bare', json.dumps({**cfg, 'take': take})], env
        )
    ordered = list(dict.fromkeys(t for t, _, _ in _tp_messages(run_id, clock)))
    pubs: list[_Proc] = []
    steps = []
    try:
        receiver.wait_line('ucm_node ready', 60)
        cpu0 = receiver.cpu_s()
        for i, share in enumerate(_tp_split(ordered, publishers)):
            spec = json.dumps({**cfg, 'index': i, 'topics': share})
            pubs.append(_Proc([sys.executable, __file__, '--tp-publish', spec], env))
        for pub in pubs:
            pub.wait_line('matched', 60)
        pub_cpu0 = sum(pub.cpu_s() for pub in pubs)
        failed = 0
        # step 0 (not reported): 1 s at the lowest rate, so that the receiver's first
        # messages (channel creation, first chunk) do not count against the first step
        for s, rate in enumerate([min(rates), *rates]):
            order = json.dumps({'step': s, 'rate': rate, 'step_s': step_s if s else 1.0})
            for pub in pubs:
                pub.send(order)
            limit = 60 + 2 * step_s + TP_CATCH_UP_LIMIT_S
            rows = [pub.next_line('{', limit) for pub in pubs]
            if None in rows:
                raise RuntimeError(f'a publisher did not finish step {s}: {pubs[0].lines[-5:]}')
            rows = [json.loads(row) for row in rows]
            catch = [row['catch_up'] for row in rows]
            step = {
                'step': s,
                'rate': rate,
                'ticks': rows[0]['ticks'],
                'sent': {t: n for row in rows for t, n in row['sent'].items()},
                # from the first start to the last end of a publication (one clock: monotonic)
                'wall': max(row['end'] for row in rows) - min(row['start'] for row in rows),
                'catch_up': None if None in catch else max(catch),
            }
            if s == 0:
                warmup = sum(step['sent'].values())
                time.sleep(pause_s)
                continue
            steps.append(step)
            behind = step['catch_up'] is None or step['catch_up'] > TP_KEPT_UP * step['wall']
            failed = failed + 1 if behind else 0
            if failed == 2:
                break  # two steps in a row not kept up: higher rates will not be either
            time.sleep(pause_s)
        cpu = receiver.cpu_s() - cpu0
        pub_cpu = sum(pub.cpu_s() for pub in pubs) - pub_cpu0
    finally:
        receiver.stop()
        for pub in pubs:
            pub.stop(10)
    if target == 'recorder':
        got = _count_recording(out)
        out.unlink()
    else:
        last = next(line for line in reversed(receiver.lines) if line.startswith('{'))
        got = {int(k): v for k, v in json.loads(last).items()}
    rows = []
    for step in steps:
        have = got.get(step['step'], {})
        expected = dict(step['sent'])
        if target == 'recorder' and not clock:
            expected[topics.CLOCK] = step['ticks']  # written from the state's stamps
        lost = {t: n - have.get(t, 0) for t, n in expected.items() if have.get(t, 0) != n}
        received = sum(step['sent'].values())
        catch_up = step['catch_up']
        rows.append(
            {
                'rate': step['rate'],
                'sent_per_s': received / step['wall'],
                'lost': lost,
                'messages': received,
                'catch_up_s': catch_up,
                # kept up: nothing lost, and done within 10 % of the step after it ended
                'sustained': not lost
                and catch_up is not None
                and catch_up <= TP_KEPT_UP * step['wall'],
            }
        )
    total = warmup + sum(r['messages'] for r in rows)
    return {
        'rows': rows,
        'cpu_us_per_msg': 1e6 * cpu / max(total, 1),
        'publisher_cpu_us_per_msg': 1e6 * pub_cpu / max(total, 1),
    }


TP_TARGETS = ('bare', 'bare-append', 'recorder')


def recorder_throughput(rates, step_s, pause_s, clock, depth, publishers) -> dict:
    """Stepped rates against the recorder and against the bare-subscription floors."""
    from ucm_bringup.launch import lease_domain, node_env

    env0 = {k: v for k, v in os.environ.items() if k != 'ROS_DOMAIN_ID'}
    with lease_domain(env0, 'bench_ros recorder throughput') as lease:
        env = node_env(dict(env0, ROS_DOMAIN_ID=str(lease.domain_id)), 'localhost')
        with tempfile.TemporaryDirectory(prefix='ucm_bench_tp_') as tmp:
            return {
                target: _tp_sweep(
                    target, rates, step_s, pause_s, clock, env, tmp, depth, publishers
                )
                for target in os.environ.get('UCM_BENCH_TARGETS', ','.join(TP_TARGETS)).split(',')
            }


def _best(rows) -> float:
    """Highest sent msg/s of a sustained step (`_tp_sweep`); 0 if none. (The sweep ends
    after two steps in a row that were not: one alone can be another session's burst.)"""
    return max((row['sent_per_s'] for row in rows if row['sustained']), default=0.0)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='scripts/bench ros')
    parser.add_argument('--echo', help=argparse.SUPPRESS)
    parser.add_argument('--tp-publish', help=argparse.SUPPRESS)
    parser.add_argument('--tp-bare', help=argparse.SUPPRESS)
    parser.add_argument(
        '--only',
        default=','.join(SECTIONS),
        help=f'comma-separated sections to run, of {",".join(SECTIONS)} (default: all)',
    )
    parser.add_argument('--round-trips', type=int, default=3000)
    parser.add_argument(
        '--executors',
        default='events,single',
        help='executor kinds of the floor and lockstep sections (events,single)',
    )
    parser.add_argument('--cpu-duration', type=float, default=20.0, help='sim s of the cpu run')
    parser.add_argument('--rate-duration', type=float, default=10.0, help='sim s per rate run')
    parser.add_argument('--startup-runs', type=int, default=6)
    parser.add_argument(
        '--tp-rates',
        default='5000,10000,20000,30000,40000,50000,60000,80000',
        help='recorder throughput: offered msg/s per step',
    )
    parser.add_argument('--tp-step', type=float, default=3.0, help='seconds per rate step')
    parser.add_argument(
        '--tp-publishers',
        type=int,
        default=2,
        help='recorder throughput: publisher processes (the topics split between them)',
    )
    parser.add_argument(
        '--tp-clock',
        choices=('from-state', 'subscribed'),
        default='from-state',
        help="recorder's /clock: written from the state's stamps (lockstep) or received",
    )
    parser.add_argument('--horizon', type=float, default=20.0, help='study horizon [s]')
    parser.add_argument('--periods', default='0.1,0.05,0.02,0.01,0.005,0.002,0.001')
    parser.add_argument('--skip-study', action='store_true')
    parser.add_argument('--plot', type=Path, default=Path('benchmarks/out/ros_sampled.png'))
    args = parser.parse_args(argv)
    if args.echo:
        _echo(args.echo)
        return 0
    if args.tp_publish:
        _tp_publisher(args.tp_publish)
        return 0
    if args.tp_bare:
        _tp_bare(args.tp_bare)
        return 0
    sections = [x.strip() for x in args.only.split(',') if x.strip()]
    kinds = [x.strip() for x in args.executors.split(',') if x.strip()]
    if 'events' not in kinds or set(kinds) - {'events', 'single'}:
        parser.error(f'--executors: events and optionally single, got {args.executors!r}')
    unknown = sorted(set(sections) - set(SECTIONS))
    if unknown:
        parser.error(f'--only: unknown sections {unknown} (allowed: {",".join(SECTIONS)})')
    if args.tp_publishers < 1:
        parser.error(f'--tp-publishers: at least 1, got {args.tp_publishers}')
    if 'cpu' in sections and not args.cpu_duration >= CPU_MIN_DURATION:
        parser.error(
            f'--cpu-duration: at least {CPU_MIN_DURATION:g} s of sim time (its first 2 s are '
            f'start-up, not counted), got {args.cpu_duration:g}'
        )
    if args.skip_study and 'study' in sections:
        sections.remove('study')
    os.environ.setdefault('ROS_DOMAIN_ID', str(90 + os.getpid() % 10))
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    from ucm_dynamics import scenarios
    from ucm_nodes.executors import DEFAULT_EXECUTOR

    print(f'ROS_DOMAIN_ID={os.environ["ROS_DOMAIN_ID"]}, default executor: {DEFAULT_EXECUTOR}')
    print(f'load average {" ".join(f"{x:.2f}" for x in os.getloadavg())}')
    scenario = scenarios.load('ex1_homogeneous')
    period = 0.01
    floors = {}
    if 'floor' in sections or 'lockstep' in sections:
        print('1. rclpy floor: JointState(101) ping-pong between two processes, state QoS')
        for kind in kinds:
            floors[kind] = ping_pong(kind, args.round_trips)
            f = floors[kind]
            print(
                f'  {kind:<7} median round trip {f["median_us"]:7.0f} us, '
                f'{f["round_trips_per_s"]:6.0f} round trips/s',
                flush=True,
            )
    # the ceiling's in-process work: one measure for the lockstep and cpu sections
    uses_ceiling = floors and ('lockstep' in sections or 'cpu' in sections)
    phys = physics_cost(scenario, period) if uses_ceiling else None
    measured = True
    with tempfile.TemporaryDirectory(prefix='ucm_bench_ros_') as tmp:
        if 'lockstep' in sections:
            _lockstep_section(scenario, period, args.rate_duration, floors, phys, tmp)
        if 'cpu' in sections:
            measured = _cpu_section(scenario, period, args.cpu_duration, floors, phys, tmp)
        if 'startup' in sections:
            print(
                f'3. start-up, {args.startup_runs} lockstep runs of Ex. 1 with a recorder '
                '(0.2 s of sim time each) [s]'
            )
            runs = startup_times(scenario, args.startup_runs, tmp)
            labels = {
                'ready_s': 'launch -> every node built',
                'match_s': 'built -> tick 0 sent (discovery, matching, settle)',
                'start_s': "tick 0 sent -> complete (clock's start_s)",
                'wall_s': 'whole run (launch .. recording finalised)',
            }
            for key, label in labels.items():
                print(f'  {label:<52} {_spread([r[key] for r in runs])}', flush=True)
            each = ', '.join(f'{r["start_s"]:.3f}' for r in runs)
            print(f'  start_s per run: {each}')
        if 'throughput' in sections:
            _throughput_section(scenario, args)
        if 'study' in sections:
            periods = [float(p) for p in args.periods.split(',')]
            print(
                f'5. sampled-data study, Ex. 1, lockstep (processes), horizon {args.horizon:g} s '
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
    print(f'load average {" ".join(f"{x:.2f}" for x in os.getloadavg())}')
    return 0 if measured else 1


SECTIONS = ('floor', 'lockstep', 'cpu', 'startup', 'throughput', 'study')


def _lockstep_section(scenario, period, duration, floors, phys, tmp) -> None:
    print(
        f'2. lockstep, Ex. 1 lattice (101 masses, DOP853), P = {period} s, '
        f'{duration:g} s of sim time, recorder on'
    )
    print(
        '  in-process work of a tick (encodes, decodes, law, advance_held; best of 7 rounds): '
        f'{1e3 * phys:.3f} ms/tick = {1 / phys:.0f} ticks/s'
    )
    print(
        '  ceiling = 1 / (median 2-process round trip + that work): the critical path of a '
        'tick is state -> controller -> control -> plant'
    )
    for kind in floors:
        ceiling = _ceiling(floors[kind], phys)
        for single in (False, True):
            r = lockstep_rate(scenario, period, duration, single, kind, tmp)
            where = 'one process ' if single else 'processes   '
            print(
                f'  {kind:<7} {where} {r["ticks_per_s"]:6.0f} ticks/s   '
                f'ceiling {ceiling:6.0f} ticks/s   '
                f'ratio {r["ticks_per_s"] / ceiling:.2f}',
                flush=True,
            )
    r = lockstep_rate(scenario, period, duration, False, 'events', tmp, False)
    ceiling = _ceiling(floors['events'], phys)
    print(
        f'  events  processes, no recorder {r["ticks_per_s"]:6.0f} ticks/s   '
        f'ratio {r["ticks_per_s"] / ceiling:.2f}',
        flush=True,
    )


def _ceiling(floor: dict, phys: float) -> float:
    """The lockstep ceiling [ticks/s]: 1 / (median 2-process round trip + in-process work)."""
    return 1 / (floor['median_us'] * 1e-6 + phys)


def _cpu_section(scenario, period: float, duration: float, floors: dict, phys, tmp) -> bool:
    """Section 2b; False if the run was too short to sample (said in one line)."""
    print(
        f'2b. CPU time per tick of each process, lockstep Ex. 1 with a recorder, '
        f'{duration:g} s of sim time (/proc/PID/stat utime + stime between '
        'progress lines, start-up excluded)'
    )
    try:
        r = cpu_per_tick(scenario, period, duration, tmp)
    except TooShortError as exc:  # say so, and go on with the other sections
        print(f'  not measured: {exc}; give a longer --cpu-duration (now {duration:g} s)')
        return False
    rows = r['per_tick']
    print(f'  {"process":<24} {"CPU":>12}   wake-ups per tick: ' + ' '.join(WAKE_KINDS))
    for module, row in sorted(rows.items(), key=lambda x: -x[1]['cpu']):
        wakes = ' '.join(f'{row.get(k, 0):{len(k)}.2f}' for k in WAKE_KINDS)
        print(f'  {module:<24} {1e3 * row["cpu"]:6.3f} ms/tick   {wakes}')
    total = sum(row['cpu'] for row in rows.values())
    wakes = sum(row.get(k, 0) for row in rows.values() for k in WAKE_KINDS)
    print(
        f'  together {1e3 * total:6.3f} ms/tick, {wakes:.1f} wake-ups per tick, over '
        f'{r["ticks"]} ticks ({r["ticks_per_s"]:.0f} ticks/s)',
        flush=True,
    )
    # however well the processes overlap, the cores cannot run more ticks than this
    cores = len(os.sched_getaffinity(0))
    bound = cores / total
    line = (
        f'  CPU bound: {cores} cores / {1e3 * total:.3f} ms per tick = {bound:.0f} ticks/s; '
        f'this run reached {r["ticks_per_s"] / bound:.2f} of it'
    )
    if 'events' in floors:
        ceiling = _ceiling(floors['events'], phys)
        line += f'; the bound is {bound / ceiling:.2f} of the ceiling ({ceiling:.0f} ticks/s)'
    print(line, flush=True)
    return True


def _throughput_section(scenario, args) -> None:
    from ucm_bringup.launch import history_depth

    rates = [int(float(r)) for r in args.tp_rates.split(',')]
    clock = args.tp_clock == 'subscribed'
    depth = history_depth(scenario, 'realtime', 0)  # open loop: no flow control
    messages = _tp_messages('', clock)
    split = _tp_split(list(dict.fromkeys(t for t, _, _ in messages)), args.tp_publishers)
    print(
        f'4. recorder throughput: {len(split)} rclpy publisher processes '
        f'({"; ".join(", ".join(share) for share in split)}), {len(messages)} messages per '
        f'tick (JointState(101) state and control, energy, {TP_WRENCHES} WrenchStamped'
        f'{", /clock" if clock else "; /clock written from the state stamps"}), '
        f'{args.tp_step:g} s per step, writer depth {depth}; zero loss = every message '
        'sent is in the file (per topic)'
    )
    print(
        '  receivers: floor = bare raw subscriptions, same executor, writing nothing: '
        '"callback" a Python callback per message (the old recorder\'s receiving), '
        '"append" the callback is a list\'s append, emptied on a 10 ms timer (the '
        "recorder's receiving now); recorder = ucm_bringup.record"
    )
    result = recorder_throughput(rates, args.tp_step, 0.5, clock, depth, args.tp_publishers)
    empty = {'rows': [], 'cpu_us_per_msg': float('nan'), 'publisher_cpu_us_per_msg': 0.0}
    result = {target: result.get(target, empty) for target in TP_TARGETS}
    columns = [result[t]['rows'] for t in TP_TARGETS]
    print(
        '  offered msg/s | floor (callback): sent msg/s, lost, catch-up s | '
        'floor (append) | recorder'
    )
    for rows in itertools.zip_longest(*columns):
        rate = next(r for r in rows if r is not None)['rate']
        print(f'  {rate:>13} | ' + ' | '.join(_row(r) for r in rows), flush=True)
    best = {t: _best(result[t]['rows']) for t in TP_TARGETS}

    def ratio(floor: str) -> str:
        return f'{best["recorder"] / best[floor]:.2f}' if best[floor] else 'n/a (floor 0)'

    print(
        f'  highest sustained msg/s (no loss, caught up within {TP_KEPT_UP:.0%} of the step): '
        f'floor (callback) {best["bare"]:.0f}, floor (append) {best["bare-append"]:.0f}, '
        f'recorder {best["recorder"]:.0f}; ratio recorder / floor (append) '
        f'{ratio("bare-append")}, recorder / floor (callback) {ratio("bare")}; goal 50000'
    )
    cpu = {t: result[t]['cpu_us_per_msg'] for t in TP_TARGETS}
    pub = max(result[t]['publisher_cpu_us_per_msg'] for t in TP_TARGETS)
    print(
        f'  CPU per message: floor (callback) {cpu["bare"]:.1f} us, floor (append) '
        f'{cpu["bare-append"]:.1f} us, recorder {cpu["recorder"]:.1f} us; publishers '
        f'{pub:.1f} us (the most of the sweeps)'
    )
    need = 50000 * (pub + cpu['recorder']) * 1e-6
    print(
        f'  CPU to publish and record 50000 msg/s at these costs: {need:.2f} cores '
        f'(this machine: {os.cpu_count()}, shared)'
    )


def _row(row: dict | None) -> str:
    if row is None:
        return f'{"(not run)":>43}'
    lost = 'none' if not row['lost'] else f'{sum(row["lost"].values())} lost'
    if row['lost']:
        worst = max(row['lost'], key=row['lost'].get)
        print(f'    lost per topic: {row["lost"]} (most: {worst})')
    catch = '-' if row['catch_up_s'] is None else f'{row["catch_up_s"]:.2f}'
    mark = '' if row['sustained'] else ' (not sustained)'
    return f'{row["sent_per_s"]:8.0f} {lost:>11} {catch:>6}{mark:<16}'


if __name__ == '__main__':
    sys.exit(main())

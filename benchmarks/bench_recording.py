"""Recording benchmark (``scripts/bench recording``): CDR encoding, MCAP writing and
streaming reads against the rclpy paths, every ratio measured in the same run.

1. Per message, a 101-coordinate JointState (Ex. 1's state): rclpy ``serialize_message``
   of a prebuilt message, and the current recording path (``codecs.state_msg`` +
   ``serialize_message``), against ``cdr.JointStateEncoder.encode`` (one message) and
   ``encode_batch`` (1000 at a time, per message); rclpy ``deserialize_message`` (and + the
   numpy conversion ``codecs.state_from_msg``) against ``cdr.Decoder.decode`` on rclpy's
   bytes and on ours, and the vectorised ``cdr.StreamDecoder`` per message. Each time is
   the best of several interleaved repeats (robust to a shared machine).
2. Writing the messages of an embedded Ex. 1 run (per tick: /clock, a 101-name state, a
   2-name control, two wrenches, a 4-name energy; 6 messages) to MCAP: the path before this
   branch (codecs + ``serialize_message`` + ``mcap.writer.Writer``, zstd level 3), the
   same through ``RunWriter.write``, the encoders + ``RunWriter.write_raw``, and
   ``encode_batch`` + ``RunWriter.write_ticks`` (1000 ticks per call), zstd and
   uncompressed; messages per second of wall time.
3. Reading: a generated recording of ``--ticks`` ticks (Ex. 1 every 1 ms shape; the file is
   kept in ``--out-dir`` for the next run) is read in a fresh subprocess by
   ``read_columns`` (state decimated to ``--max-samples``, control and energy whole) and
   by an ``iter_batches`` reducing pass over every state; file MB/s and peak RSS (VmHWM)
   next to the RSS after imports. ``read_run`` (rclpy) and ``read_columns`` read the same
   small recording for the per-message ratio.

4. End to end: ``ucm run ex1_homogeneous --mode embedded`` (``--e2e-duration``, default the
   scenario's 500 s: run, recording and the summary, each a fresh process; wall time and
   peak RSS from ``wait4``) three ways: as shipped (a compiled run's segments recorded as
   blocks: batched views, ``encode_batch``, ``write_ticks``, markers through CDR), the same
   run recorded once (``--set run.record_period=<duration>``: start-up, physics and summary
   without the recording), and the path before (``LegacyWriter``: every sample through
   rclpy message objects and ``serialize_message``, the law evaluated twice, rclpy markers).

Usage: ``scripts/bench recording [--quick] [--json] [--ticks 120000] [--max-samples 20000]
[--out-dir benchmarks/out] [--skip-read] [--skip-e2e] [--e2e-duration 500]``
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import time
import timeit

import numpy as np

N = 101
NAMES = [f'q{i}' for i in range(N)]
ACTUATED = ['q74', 'q75']
FRAMES = ['m75', 'm76']
TOPICS = ['/clock', '/lattice/state', '/lattice/control', '/lattice/wrench', '/lattice/energy']
PERIOD_NS = 1_000_000  # 1 ms ticks


def best(fn, number: int, repeat: int) -> float:
    """Best time of one call [s] over `repeat` rounds of `number` calls."""
    return min(timeit.repeat(fn, number=number, repeat=repeat)) / number


# -- 1. per message -----------------------------------------------------------------------------
def per_message(quick: bool) -> dict:
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import JointState

    from ucm_msgs_py import cdr, codecs

    rng = np.random.default_rng(0)
    q, v, u = rng.standard_normal((3, N))
    t = 123_456_789_000
    msg = codecs.state_msg(NAMES, q, v, u, t)
    theirs = serialize_message(msg)
    enc = cdr.JointStateEncoder(NAMES)
    ours = enc.encode(t, q, v, u)
    dec = cdr.Decoder(cdr.JOINT_STATE)
    dec.decode(theirs), dec.decode(ours)
    layout = dec.layout_of(ours)
    k = 1000
    stamps = t + np.arange(k) * PERIOD_NS
    varied = [
        serialize_message(codecs.state_msg(NAMES, *rng.standard_normal((3, N)), t + i))
        for i in range(64)
    ]  # separately serialized: rclpy's padding bytes are whatever its buffer held
    cycle = itertools.cycle(varied)
    qs, vs, us = (np.tile(x, (k, 1)) for x in (q, v, u))
    rows = enc.encode_batch(stamps, qs, vs, us)
    buf = rows.reshape(-1)
    starts, sizes = np.arange(k) * enc.size, np.full(k, enc.size)
    stream = cdr.StreamDecoder(cdr.JOINT_STATE)
    stream.decode(buf, starts, sizes)
    # many short rounds, interleaved, best of each: robust to a loaded shared machine
    number, repeat = (300, 3) if quick else (300, 30)
    cases = {
        'rclpy_serialize': lambda: serialize_message(msg),
        'rclpy_build_and_serialize': lambda: serialize_message(
            codecs.state_msg(NAMES, q, v, u, t)
        ),
        'cdr_encode': lambda: enc.encode(t, q, v, u),
        'rclpy_deserialize': lambda: deserialize_message(theirs, JointState),
        'rclpy_deserialize_to_numpy': lambda: codecs.state_from_msg(
            deserialize_message(theirs, JointState)
        ),
        'cdr_decode_rclpy_bytes': lambda: dec.decode(theirs),
        'cdr_decode_rclpy_bytes_varied': lambda: dec.decode(next(cycle)),
        'rclpy_deserialize_varied': lambda: deserialize_message(next(cycle), JointState),
        'cdr_decode_own_bytes': lambda: dec.decode(ours),
        'cdr_layout_decode_unchecked': lambda: layout.decode(ours),
    }
    batch_cases = {
        'cdr_encode_batch': lambda: enc.encode_batch(stamps, qs, vs, us),
        'cdr_stream_decode': lambda: stream.decode(buf, starts, sizes),
    }
    times = {name: float('inf') for name in [*cases, *batch_cases]}
    for _ in range(repeat):  # interleaved, so load changes hit every case alike
        for name, fn in cases.items():
            times[name] = min(times[name], best(fn, number, 1))
        for name, fn in batch_cases.items():
            times[name] = min(times[name], best(fn, max(1, number // 500), 1) / k)
    us_ = {name: 1e6 * s for name, s in times.items()}
    ratios = {
        'encode_vs_serialize': times['rclpy_serialize'] / times['cdr_encode'],
        'encode_vs_build_and_serialize': times['rclpy_build_and_serialize'] / times['cdr_encode'],
        'encode_batch_vs_serialize': times['rclpy_serialize'] / times['cdr_encode_batch'],
        'decode_vs_deserialize (rclpy bytes)': times['rclpy_deserialize']
        / times['cdr_decode_rclpy_bytes'],
        'decode_vs_deserialize (own bytes)': times['rclpy_deserialize']
        / times['cdr_decode_own_bytes'],
        'decode_vs_deserialize (64 rclpy messages in turn)': times['rclpy_deserialize_varied']
        / times['cdr_decode_rclpy_bytes_varied'],
        'decode_vs_deserialize_to_numpy': times['rclpy_deserialize_to_numpy']
        / times['cdr_decode_rclpy_bytes'],
        'unchecked_layout_decode_vs_deserialize': times['rclpy_deserialize']
        / times['cdr_layout_decode_unchecked'],
        'stream_decode_vs_deserialize': times['rclpy_deserialize'] / times['cdr_stream_decode'],
    }
    return {'message_bytes': len(ours), 'us_per_message': us_, 'ratios': ratios}


# -- 2. writing ---------------------------------------------------------------------------------
def tick_data(ticks: int, rng) -> dict:
    """Smooth made-up states (a random walk in time) and controls, like a lattice run."""
    steps = rng.standard_normal((ticks, N)) * 1e-3
    q = np.cumsum(steps, axis=0)
    v = np.diff(q, axis=0, prepend=q[:1]) * 1e3
    u = np.zeros((ticks, N))
    u[:, 74:76] = rng.standard_normal((ticks, 2))
    energy = np.column_stack([np.einsum('ij,ij->i', v, v) / 2, np.abs(q).sum(1), np.zeros(ticks)])
    energy = np.column_stack(
        [energy[:, 0], energy[:, 1], energy[:, :2].sum(1), np.full(ticks, 150.0)]
    )
    return {
        't': np.arange(ticks, dtype=np.int64) * PERIOD_NS,
        'q': q,
        'v': v,
        'u': u,
        'energy': energy,
    }


def write_old_path(path: Path, data: dict) -> None:
    """codecs messages + serialize_message + mcap's Writer (zstd level 3), as before."""
    from mcap.writer import CompressionType, Writer
    from rclpy.serialization import serialize_message

    from ucm_msgs_py import cdr, codecs, schemas

    with open(path, 'wb') as stream:
        w = Writer(stream, compression=CompressionType.ZSTD)
        w.start(profile='ros2', library='bench')
        ids = {}
        for topic, type_name in zip(TOPICS, _types(cdr), strict=True):
            sid = w.register_schema(type_name, 'ros2msg', schemas.schema_text(type_name).encode())
            ids[topic] = w.register_channel(topic, 'cdr', sid, {})
        labels = list(codecs.ENERGY_NAMES)
        for i, ns in enumerate(data['t'].tolist()):
            q, v, u = data['q'][i], data['v'][i], data['u'][i]
            w.add_message(ids['/clock'], ns, serialize_message(codecs.clock_msg(ns)), ns)
            state = codecs.state_msg(NAMES, q, v, u, ns)
            w.add_message(ids['/lattice/state'], ns, serialize_message(state), ns)
            ctl = codecs.control_msg(ACTUATED, u[74:76], ns)
            w.add_message(ids['/lattice/control'], ns, serialize_message(ctl), ns)
            forces = np.zeros((2, 3))
            forces[:, 0] = u[74:76]
            for m in codecs.wrench_msgs(FRAMES, forces, np.zeros_like(forces), ns):
                w.add_message(ids['/lattice/wrench'], ns, serialize_message(m), ns)
            energy = dict(zip(labels, data['energy'][i].tolist(), strict=True))
            w.add_message(
                ids['/lattice/energy'], ns, serialize_message(codecs.energy_msg(ns, energy)), ns
            )
        w.finish()


def _types(cdr):
    return [cdr.CLOCK, cdr.JOINT_STATE, cdr.JOINT_STATE, cdr.WRENCH_STAMPED, cdr.JOINT_STATE]


def write_run_writer(path: Path, data: dict) -> None:
    """codecs messages through RunWriter.write (rclpy serialisation, new chunk writer)."""
    from ucm_bringup.mcap_writer import RunWriter
    from ucm_msgs_py import codecs

    labels = list(codecs.ENERGY_NAMES)
    with RunWriter(path) as w:
        for i, ns in enumerate(data['t'].tolist()):
            q, v, u = data['q'][i], data['v'][i], data['u'][i]
            w.write('/clock', codecs.clock_msg(ns), ns)
            w.write('/lattice/state', codecs.state_msg(NAMES, q, v, u, ns), ns)
            w.write('/lattice/control', codecs.control_msg(ACTUATED, u[74:76], ns), ns)
            forces = np.zeros((2, 3))
            forces[:, 0] = u[74:76]
            for m in codecs.wrench_msgs(FRAMES, forces, np.zeros_like(forces), ns):
                w.write('/lattice/wrench', m, ns)
            energy = dict(zip(labels, data['energy'][i].tolist(), strict=True))
            w.write('/lattice/energy', codecs.energy_msg(ns, energy), ns)


def write_raw(path: Path, data: dict) -> None:
    """The encoders, one message at a time, through RunWriter.write_raw."""
    from ucm_bringup.mcap_writer import RunWriter
    from ucm_msgs_py import cdr, codecs

    state, control = cdr.JointStateEncoder(NAMES), cdr.JointStateEncoder(ACTUATED)
    energy, wrench = cdr.JointStateEncoder(codecs.ENERGY_NAMES), cdr.WrenchEncoder(FRAMES)
    zeros2 = np.zeros(2)
    with RunWriter(path) as w:
        ids = [w.register(t, ty) for t, ty in zip(TOPICS, _types(cdr), strict=True)]
        write = w.write_raw
        forces = np.zeros((2, 3))
        for i, ns in enumerate(data['t'].tolist()):
            q, v, u = data['q'][i], data['v'][i], data['u'][i]
            write(ids[0], cdr.encode_clock(ns), ns)
            write(ids[1], state.encode(ns, q, v, u), ns)
            act = u[74:76]
            write(ids[2], control.encode(ns, zeros2, zeros2, act), ns)
            forces[:, 0] = act
            for m in wrench.encode(ns, forces):
                write(ids[3], m, ns)
            e = data['energy'][i]
            write(ids[4], energy.encode(ns, e, np.zeros(4), np.zeros(4)), ns)


def write_ticks(path: Path, data: dict, compression: str = 'zstd', per_call: int = 1000) -> None:
    """encode_batch for `per_call` ticks at once, through RunWriter.write_ticks."""
    from ucm_bringup.mcap_writer import RunWriter
    from ucm_msgs_py import cdr, codecs

    state, control = cdr.JointStateEncoder(NAMES), cdr.JointStateEncoder(ACTUATED)
    energy, wrench = cdr.JointStateEncoder(codecs.ENERGY_NAMES), cdr.WrenchEncoder(FRAMES)
    ticks = data['t'].size
    with RunWriter(path, compression=compression) as w:
        ids = [w.register(t, ty) for t, ty in zip(TOPICS, _types(cdr), strict=True)]
        for a in range(0, ticks, per_call):
            b = min(ticks, a + per_call)
            t = data['t'][a:b]
            u = data['u'][a:b]
            forces = np.zeros((b - a, 2, 3))
            forces[:, :, 0] = u[:, 74:76]
            w0, w1 = wrench.encode_batch(t, forces)
            w.write_ticks(
                t,
                [
                    (ids[0], cdr.encode_clock_batch(t)),
                    (ids[1], state.encode_batch(t, data['q'][a:b], data['v'][a:b], u)),
                    (ids[2], control.encode_batch(t, effort=u[:, 74:76])),
                    (ids[3], w0),
                    (ids[3], w1),
                    (ids[4], energy.encode_batch(t, data['energy'][a:b])),
                ],
            )


def writing(ticks: int, workdir: Path) -> dict:
    data = tick_data(ticks, np.random.default_rng(1))
    messages = 6 * ticks
    paths = {
        'before: codecs + serialize + mcap Writer (zstd 3)': write_old_path,
        'RunWriter.write (codecs + serialize)': write_run_writer,
        'encoders + RunWriter.write_raw': write_raw,
        'encode_batch + RunWriter.write_ticks': write_ticks,
        'encode_batch + write_ticks, uncompressed': lambda p, d: write_ticks(p, d, 'none'),
    }
    out = {}
    for name, fn in paths.items():
        path = workdir / 'write.mcap'
        wall, cpu = time.perf_counter(), time.process_time()
        fn(path, data)
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        out[name] = {
            'msg_per_s': messages / wall,
            'msg_per_s_cpu': messages / cpu,
            'file_MB': path.stat().st_size / 1e6,
        }
        path.unlink()
    base = out['before: codecs + serialize + mcap Writer (zstd 3)']['msg_per_s']
    for entry in out.values():
        entry['ratio_vs_before'] = entry['msg_per_s'] / base
    return {'ticks': ticks, 'messages': messages, 'paths': out}


# -- 3. reading ---------------------------------------------------------------------------------
READ_CHILD = r"""
import json, resource, sys, time
import numpy as np
def cpu():
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return ru.ru_utime + ru.ru_stime
def hwm():
    for line in open('/proc/self/status'):
        if line.startswith('VmHWM:'):
            return int(line.split()[1]) / 1024
from ucm_bringup.mcap_reader import iter_batches, read_columns
mode, path, max_samples = sys.argv[1], sys.argv[2], int(sys.argv[3])
np.zeros(1)
base = hwm()
t0, c0 = time.perf_counter(), cpu()
if mode == 'columns':
    cols = read_columns(path, ['/lattice/state', '/lattice/control', '/lattice/energy'],
                        max_samples={'/lattice/state': max_samples})
    rows = {t: len(c) for t, c in cols.items()}
    result = float(cols['/lattice/energy'].position[:, 2].max())
else:
    peak = np.zeros(101)
    rows = {'/lattice/state': 0}
    for b in iter_batches(path, ['/lattice/state'], fields=['position']):
        np.maximum(peak, np.abs(b.position).max(axis=0), out=peak)
        rows['/lattice/state'] += len(b)
    result = float(peak.max())
dt, dc = time.perf_counter() - t0, cpu() - c0
print(json.dumps({'seconds': dt, 'cpu_seconds': dc, 'rss_after_imports_MB': base,
                  'peak_rss_MB': hwm(), 'rows': rows, 'result': result}))
"""


def reading(ticks: int, max_samples: int, out_dir: Path, workdir: Path) -> dict:
    from ucm_bringup.mcap_reader import read_columns, read_run

    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f'bench_recording_{ticks}.mcap'
    if not path.exists():
        t0 = time.perf_counter()
        chunk = 20_000
        rng = np.random.default_rng(2)
        tmp = path.with_name(path.name + '.tmp.mcap')
        from ucm_bringup.mcap_writer import RunWriter
        from ucm_msgs_py import cdr, codecs

        state, control = cdr.JointStateEncoder(NAMES), cdr.JointStateEncoder(ACTUATED)
        energy, wrench = cdr.JointStateEncoder(codecs.ENERGY_NAMES), cdr.WrenchEncoder(FRAMES)
        with RunWriter(tmp) as w:
            ids = [w.register(t, ty) for t, ty in zip(TOPICS, _types(cdr), strict=True)]
            q0 = np.zeros(N)
            for a in range(0, ticks, chunk):
                d = tick_data(min(chunk, ticks - a), rng)
                d['q'] += q0
                q0 = d['q'][-1]
                t = d['t'] + a * PERIOD_NS
                for s in range(0, t.size, 1000):
                    sl = slice(s, s + 1000)
                    u = d['u'][sl]
                    forces = np.zeros((u.shape[0], 2, 3))
                    forces[:, :, 0] = u[:, 74:76]
                    w0, w1 = wrench.encode_batch(t[sl], forces)
                    w.write_ticks(
                        t[sl],
                        [
                            (ids[0], cdr.encode_clock_batch(t[sl])),
                            (ids[1], state.encode_batch(t[sl], d['q'][sl], d['v'][sl], u)),
                            (ids[2], control.encode_batch(t[sl], effort=u[:, 74:76])),
                            (ids[3], w0),
                            (ids[3], w1),
                            (ids[4], energy.encode_batch(t[sl], d['energy'][sl])),
                        ],
                    )
        tmp.replace(path)
        print(f'  generated {path} in {time.perf_counter() - t0:.1f} s', file=sys.stderr)
    size = path.stat().st_size
    out = {'file': str(path), 'file_MB': size / 1e6, 'ticks': ticks}
    for mode in ('columns', 'reduce'):
        proc = subprocess.run(
            [sys.executable, '-c', READ_CHILD, mode, str(path), str(max_samples)],
            capture_output=True,
            text=True,
            check=True,
        )
        res = json.loads(proc.stdout)
        res['file_MB_per_s'] = size / 1e6 / res['seconds']
        res['file_MB_per_cpu_s'] = size / 1e6 / res['cpu_seconds']
        out[mode] = res
    # rclpy read_run against read_columns on the same small file
    small = workdir / 'small.mcap'
    write_ticks(small, tick_data(1000, np.random.default_rng(3)))
    n_msgs = 6 * 1000
    t_run = best(lambda: read_run(small), 1, 3)
    t_cols = best(lambda: read_columns(small), 1, 3)
    out['small_file'] = {
        'messages': n_msgs,
        'read_run_us_per_msg': 1e6 * t_run / n_msgs,
        'read_columns_us_per_msg': 1e6 * t_cols / n_msgs,
        'ratio': t_run / t_cols,
    }
    return out


# -- 4. end to end --------------------------------------------------------------------------
LEGACY_CHILD = r"""
import sys
import numpy as np
import ucm_bringup.embedded as embedded
from ucm_bringup.cli import main


class LegacyWriter:
    # The path before: embedded.sample_messages (rclpy message objects, the law evaluated
    # again) and RunWriter.write (serialize_message), sample by sample.

    def __init__(self, scenario, writer, run_id):
        self.scenario, self.writer, self.run_id = scenario, writer, run_id

    def write(self, t, q, v, u, drawn):
        ns = round(t * 1e9)
        for topic, msg in embedded.sample_messages(self.scenario, t, q, v, u, drawn,
                                                   self.run_id):
            self.writer.write(topic, msg, ns)

    def write_block(self, t, q, v, u=None, drawn=None):
        # a compiled run's segment, sample by sample (u None: the law's answer, continuous)
        for i in range(len(t)):
            ui = np.asarray(self.scenario.law(t[i], q[i], v[i])) if u is None else u[i]
            self.write(float(t[i]), q[i], v[i], ui, drawn is not None and bool(drawn[i]))


embedded.SampleWriter = LegacyWriter  # run_embedded looks it up at call time
sys.exit(main(sys.argv[1:]))
"""


def _timed_child(argv: list[str]) -> dict:
    """Run `argv` (output discarded); its wall time [s], cpu [s], peak RSS [MB] (``wait4``)."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    err = proc.stderr.read().decode(errors='replace')  # until the child closes it
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    proc.stderr.close()
    if proc.returncode != 0:
        raise RuntimeError(f'{" ".join(argv[:4])} ... failed ({proc.returncode}): {err[-2000:]}')
    return {
        'wall_s': wall,
        'cpu_s': usage.ru_utime + usage.ru_stime,
        'peak_rss_MB': usage.ru_maxrss / 1024,
    }


def end_to_end(duration: float, workdir: Path, repeat: int = 1) -> dict:
    """Embedded Ex. 1 end to end: as shipped, recorded once, and the path before."""
    out = workdir / 'e2e.mcap'
    run = ['run', 'ex1_homogeneous', '--mode', 'embedded', '--out', str(out), '--force',
           '--duration', f'{duration:g}']  # fmt: skip
    py = [sys.executable]
    cases = {
        'shipped': [*py, '-m', 'ucm_bringup.cli', *run],
        'recorded_once': [
            *py,
            '-m',
            'ucm_bringup.cli',
            *run,
            '--set',
            f'run.record_period={duration:g}',
        ],
        'before (rclpy messages)': [*py, '-c', LEGACY_CHILD, *run],
    }
    results: dict = {}
    for _ in range(repeat):  # interleaved: load changes hit every case alike
        for name, argv in cases.items():
            r = _timed_child(argv)
            r['file_MB'] = out.stat().st_size / 1e6
            best = results.get(name)
            if best is None or r['wall_s'] < best['wall_s']:
                results[name] = r
    shipped, before = results['shipped'], results['before (rclpy messages)']
    ratios = {
        'shipped / recorded once (wall)': shipped['wall_s'] / results['recorded_once']['wall_s'],
        'shipped / recorded once (cpu)': shipped['cpu_s'] / results['recorded_once']['cpu_s'],
        'before / shipped (wall)': before['wall_s'] / shipped['wall_s'],
        'before / shipped (cpu)': before['cpu_s'] / shipped['cpu_s'],
    }
    return {'duration_s': duration, 'cases': results, 'ratios': ratios}


def report(results: dict) -> str:
    lines = []
    pm = results['per_message']
    lines.append(f'1. per message, 101-name JointState ({pm["message_bytes"]} bytes) [us]:')
    for name, value in pm['us_per_message'].items():
        lines.append(f'   {name:<32} {value:9.2f}')
    for name, value in pm['ratios'].items():
        lines.append(f'   ratio {name:<38} {value:6.1f}x')
    wr = results['writing']
    lines.append(f'2. writing {wr["ticks"]} ticks = {wr["messages"]} messages (6 per tick):')
    for name, e in wr['paths'].items():
        lines.append(
            f'   {name:<48} {e["msg_per_s"] / 1e3:7.1f}k msg/s '
            f'(cpu {e["msg_per_s_cpu"] / 1e3:6.1f}k)  {e["ratio_vs_before"]:5.1f}x  '
            f'{e["file_MB"]:6.1f} MB'
        )
    rd = results.get('reading')
    if rd:
        lines.append(f'3. reading {rd["file"]} ({rd["file_MB"]:.0f} MB, {rd["ticks"]} ticks):')
        for mode, label in (
            ('columns', 'read_columns (state decimated)'),
            ('reduce', 'iter_batches max|q|'),
        ):
            r = rd[mode]
            lines.append(
                f'   {label:<32} {r["seconds"]:6.2f} s  {r["file_MB_per_s"]:6.0f} MB/s '
                f'(per cpu s {r["file_MB_per_cpu_s"]:4.0f})  '
                f'peak RSS {r["peak_rss_MB"]:6.0f} MB '
                f'(after imports {r["rss_after_imports_MB"]:.0f})  rows {r["rows"]}'
            )
        s = rd['small_file']
        lines.append(
            f'   read_run {s["read_run_us_per_msg"]:.1f} us/msg vs read_columns '
            f'{s["read_columns_us_per_msg"]:.2f} us/msg: {s["ratio"]:.0f}x'
        )
    e2e = results.get('end_to_end')
    if e2e:
        lines.append(f'4. embedded ex1_homogeneous, {e2e["duration_s"]:g} s, end to end:')
        for name, r in e2e['cases'].items():
            lines.append(
                f'   {name:<28} {r["wall_s"]:7.2f} s wall  {r["cpu_s"]:7.2f} s cpu  '
                f'peak RSS {r["peak_rss_MB"]:5.0f} MB  file {r["file_MB"]:6.1f} MB'
            )
        for name, value in e2e['ratios'].items():
            lines.append(f'   ratio {name:<38} {value:6.2f}x')
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--quick', action='store_true', help='short smoke run')
    parser.add_argument('--json', action='store_true', help='print the results as JSON')
    parser.add_argument('--ticks', type=int, default=120_000, help='ticks of the read file')
    parser.add_argument('--write-ticks', type=int, default=10_000, help='ticks written per path')
    parser.add_argument('--max-samples', type=int, default=20_000, help='states kept when reading')
    parser.add_argument('--out-dir', type=Path, default=Path(__file__).parent / 'out')
    parser.add_argument('--skip-read', action='store_true', help='skip the large-file read')
    parser.add_argument('--skip-e2e', action='store_true', help='skip the end-to-end runs')
    parser.add_argument('--e2e-duration', type=float, default=500.0, help='sim time [s]')
    parser.add_argument('--e2e-repeat', type=int, default=1, help='rounds of the 3 runs')
    args = parser.parse_args(argv)
    if args.quick:
        args.ticks, args.write_ticks = 10_000, 1_000
    os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')
    with open('/proc/loadavg') as f:
        load = f.read().split()[:3]
    results = {'loadavg_at_start': load}
    with tempfile.TemporaryDirectory() as tmp:
        workdir = Path(tmp)
        results['per_message'] = per_message(args.quick)
        results['writing'] = writing(args.write_ticks, workdir)
        if not args.skip_read:
            results['reading'] = reading(args.ticks, args.max_samples, args.out_dir, workdir)
        if not args.skip_e2e:
            duration = 20.0 if args.quick else args.e2e_duration
            results['end_to_end'] = end_to_end(duration, workdir, args.e2e_repeat)
    if args.json:
        print(json.dumps(results, indent=2))
    else:
        print(f'load average at start: {" ".join(load)}')
        print(report(results))
    return 0


if __name__ == '__main__':
    sys.exit(main())

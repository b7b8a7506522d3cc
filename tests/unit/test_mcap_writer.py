"""ucm_bringup.mcap_writer: recordings that other readers decode, crash safety, flat memory."""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import textwrap

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import numpy as np
import pytest
from rclpy.serialization import serialize_message
from rosbags.highlevel import AnyReader
import yaml

from ucm_bringup.mcap_reader import read_channels, read_run
from ucm_bringup.mcap_writer import RunWriter
from ucm_msgs_py import codecs, qos, schemas

PY = sys.executable
NAMES = [f'q{i}' for i in range(7)]
FRAMES = ['m0', 'm6']


def bits(a) -> bytes:
    return np.ascontiguousarray(a, dtype=np.float64).tobytes()


def simulated_run(rng, ticks=50):
    """A made-up run: per tick a clock, a state, a control, two wrenches and an energy."""
    run = []
    for k in range(ticks):
        t = k * 10_000_000
        q, v = rng.standard_normal(7), rng.standard_normal(7)
        u = rng.standard_normal(2)
        run.append((t, q, v, u, {'kinetic': float(v @ v) / 2, 'total': float(q @ q)}))
    return run


def write_run(path, run, **kwargs):
    with RunWriter(path, {'ucm_scenario': {'name': 'test', 'seed': 7}}, **kwargs) as w:
        for t, q, v, u, energy in run:
            w.write('/clock', codecs.clock_msg(t), t)
            w.write('/lattice/state', codecs.state_msg(NAMES, q, v, np.zeros(7), t), t)
            w.write('/lattice/control', codecs.control_msg(FRAMES, u, t), t)
            forces = np.column_stack([u, np.zeros(2), np.zeros(2)])
            for msg in codecs.wrench_msgs(FRAMES, forces, None, t):
                w.write('/lattice/wrench', msg, t)
            w.write('/lattice/energy', codecs.energy_msg(t, energy), t)
        w.add_metadata('ucm_run', {'command': 'pytest', 'decimation': 'none'})
        assert w.part_path.exists() and not Path(path).exists()
    return w


@pytest.fixture
def rng():
    return np.random.default_rng(2015)


@pytest.mark.parametrize('compression', ['zstd', 'lz4'])
def test_rosbags_reads_what_was_written(tmp_path, rng, compression):
    path = tmp_path / 'run.mcap'
    run = simulated_run(rng)
    write_run(path, run, compression=compression)
    assert path.exists() and not (tmp_path / 'run.mcap.part').exists()
    states, wrenches = [], []
    with AnyReader([path]) as reader:
        for conn, stamp, raw in reader.messages():
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == '/lattice/state':
                states.append((stamp, msg))
            elif conn.topic == '/lattice/wrench':
                wrenches.append(msg)
        topics = {c.topic: c.msgtype for c in reader.connections}
    assert topics['/lattice/state'] == 'sensor_msgs/msg/JointState'
    assert topics['/lattice/wrench'] == 'geometry_msgs/msg/WrenchStamped'
    assert len(states) == len(run) and len(wrenches) == 2 * len(run)
    for (stamp, msg), (t, q, v, _, _) in zip(states, run, strict=True):
        assert stamp == t
        assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == t
        assert list(msg.name) == NAMES
        assert bits(msg.position) == bits(q) and bits(msg.velocity) == bits(v)
    for k, msg in enumerate(wrenches):
        assert msg.header.frame_id == FRAMES[k % 2]
        assert msg.wrench.force.x == run[k // 2][3][k % 2]


def test_mcap_ros2_decodes_what_was_written(tmp_path, rng):
    path = tmp_path / 'run.mcap'
    run = simulated_run(rng)
    write_run(path, run)
    controls, energies = [], []
    with open(path, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == 'ros2'
        for schema, channel, _message, decoded in reader.iter_decoded_messages():
            assert schema.encoding == 'ros2msg' and channel.message_encoding == 'cdr'
            if channel.topic == '/lattice/control':
                controls.append(decoded)
            elif channel.topic == '/lattice/energy':
                energies.append(decoded)
    assert len(controls) == len(run)
    for msg, (_, _, _, u, _) in zip(controls, run, strict=True):
        assert list(msg.name) == FRAMES and bits(msg.effort) == bits(u)
    for msg, (_, _, _, _, energy) in zip(energies, run, strict=True):
        assert dict(zip(msg.name, msg.position, strict=True)) == energy


def test_read_run_and_metadata(tmp_path, rng):
    path = tmp_path / 'run.mcap'
    run = simulated_run(rng, ticks=20)
    write_run(path, run)
    data = read_run(path)
    assert {t: len(m) for t, m in data.topics.items()} == {
        '/clock': 20,
        '/lattice/state': 20,
        '/lattice/control': 20,
        '/lattice/wrench': 40,
        '/lattice/energy': 20,
    }
    for (log_ns, msg), (t, q, v, _, _) in zip(data.topics['/lattice/state'], run, strict=True):
        stamp, q2, v2, _ = codecs.state_from_msg(msg)
        assert log_ns == stamp == t and bits(q2) == bits(q) and bits(v2) == bits(v)
    assert data.metadata['ucm_scenario'] == {'name': 'test', 'seed': '7'}
    assert data.metadata['ucm_run']['command'] == 'pytest'
    text = data.metadata['rosbag2']['serialized_metadata']
    bag = yaml.safe_load(text)
    # written by libyaml's dumper: the very text of PyYAML's pure-Python one
    assert text == yaml.safe_dump(bag, sort_keys=False, default_flow_style=False)
    assert bag['version'] == 9 and bag['storage_identifier'] == 'mcap'
    assert bag['message_count'] == 120
    counts = {
        x['topic_metadata']['name']: x['message_count'] for x in bag['topics_with_message_count']
    }
    assert counts['/lattice/wrench'] == 40
    assert bag['duration']['nanoseconds'] == run[-1][0]
    channel = data.channels['/lattice/state']
    assert channel.metadata['topic_type_hash'] == schemas.type_hash('sensor_msgs/msg/JointState')
    assert channel.metadata['offered_qos_profiles'] == qos.rosbag2_qos_yaml(
        qos.offered_qos('/lattice/state')
    )  # what the plant offers: transient local
    assert (
        yaml.safe_load(data.channels['/lattice/energy'].metadata['offered_qos_profiles'])[0][
            'reliability'
        ]
        == 'reliable'  # energy: every tick recorded (docs/reliability.md)
    )


def test_exception_inside_with_still_finalises(tmp_path):
    path = tmp_path / 'run.mcap'
    with pytest.raises(RuntimeError, match='boom'), RunWriter(path) as w:
        for k in range(1000):
            w.write('/clock', codecs.clock_msg(k), k)
        raise RuntimeError('boom')
    assert not w.part_path.exists()
    assert [t for t, _ in read_run(path).topics['/clock']] == list(range(1000))


def test_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match='`compression`'):
        RunWriter(tmp_path / 'a.mcap', compression='gzip')
    with pytest.raises(ValueError, match=r'metadata `m\.seed`'):
        RunWriter(tmp_path / 'c.mcap', {'m': {'seed': None}})
    assert list(tmp_path.iterdir()) == []  # bad input leaves no file behind
    with RunWriter(tmp_path / 'b.mcap') as w:
        with pytest.raises(ValueError, match=r'metadata `x\.k`'):
            w.add_metadata('x', {'k': [1, 2]})
        w.write('/clock', codecs.clock_msg(1), 1)
        with pytest.raises(ValueError, match='`type_name`'):
            w.register('/clock', 'sensor_msgs/msg/JointState')
    with pytest.raises(ValueError, match='closed'):
        w.write('/clock', codecs.clock_msg(2), 2)


CHILD = textwrap.dedent(
    """
    import sys, time
    from ucm_bringup.embedded import SignalGuard
    from ucm_bringup.mcap_writer import RunWriter
    from ucm_msgs_py import codecs
    path, mode = sys.argv[1], sys.argv[2]
    w = RunWriter(path)
    with SignalGuard(w) as signals, w:
        k = 0
        while True:
            w.write('/clock', codecs.clock_msg(k), k)
            signals.raise_pending()
            k += 1
            if k == 5000:
                print('ready', flush=True)
                if mode == 'idle':
                    while True:
                        time.sleep(0.01)
    """
)


@pytest.mark.parametrize('mode', ['idle', 'busy'])
@pytest.mark.parametrize('signum', [signal.SIGTERM, signal.SIGINT])
def test_signal_leaves_a_finalised_file_with_everything(tmp_path, mode, signum):
    path = tmp_path / 'run.mcap'
    child = subprocess.Popen([PY, '-c', CHILD, str(path), mode], stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline().strip() == 'ready'
        child.send_signal(signum)
        assert child.wait(timeout=30) == 128 + signum
    finally:
        child.kill()
    assert path.exists() and not (tmp_path / 'run.mcap.part').exists()
    stamps = [t for t, _ in read_run(path).topics['/clock']]
    # Every message written before the signal is there, in order, none missing.
    assert stamps == list(range(len(stamps)))
    assert len(stamps) == 5000 if mode == 'idle' else len(stamps) >= 5000
    assert read_channels(path)['/clock'].count == len(stamps)


def test_sigkill_never_leaves_a_half_written_file_at_path(tmp_path):
    path = tmp_path / 'run.mcap'
    child = subprocess.Popen(
        [PY, '-c', CHILD, str(path), 'busy'], stdout=subprocess.PIPE, text=True
    )
    try:
        assert child.stdout.readline().strip() == 'ready'
        child.kill()
        child.wait(timeout=30)
    finally:
        child.kill()
    assert not path.exists() and (tmp_path / 'run.mcap.part').exists()


RSS_CHILD = textwrap.dedent(
    """
    import resource, struct, sys, time
    import numpy as np
    from rclpy.serialization import serialize_message
    from ucm_bringup.mcap_writer import RunWriter
    from ucm_msgs_py import codecs
    path, total = sys.argv[1], int(sys.argv[2])
    JOINT_STATE = 'sensor_msgs/msg/JointState'
    names = [f'q{i}' for i in range(101)]
    rng = np.random.default_rng(0)
    # Pre-serialized states with distinct payloads; the stamp bytes are patched per message.
    def state(q, v, u):
        return bytearray(serialize_message(codecs.state_msg(names, q, v, u, 0)))
    pool = [state(*rng.standard_normal((3, 101))) for _ in range(64)]
    def rss_mb():
        return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    t0 = time.perf_counter()
    with RunWriter(path) as w:
        for k in range(total):
            data = pool[k % 64]
            struct.pack_into('<iI', data, 4, *divmod(k * 1000, 10**9))
            w.write_serialized('/lattice/state', JOINT_STATE, bytes(data), k * 1000)
            if k == total // 10:
                early = rss_mb()
    rate = total / (time.perf_counter() - t0)
    print(early, rss_mb(), rate, flush=True)
    """
)


@pytest.mark.slow
def test_memory_stays_flat_over_a_long_recording(tmp_path):
    path = tmp_path / 'long.mcap'
    total = 200_000
    out = subprocess.run(
        [PY, '-c', RSS_CHILD, str(path), str(total)], capture_output=True, text=True, timeout=600
    )
    assert out.returncode == 0, out.stderr
    early, peak, rate = map(float, out.stdout.split())
    print(f'peak RSS {peak:.1f} MB (at 10%: {early:.1f} MB), {rate:.0f} msg/s, '
          f'{path.stat().st_size / 1e6:.0f} MB file')  # fmt: skip
    # 200k states are ~550 MB of CDR; memory may not grow with them.
    assert peak - early < 16.0
    assert read_channels(path)['/lattice/state'].count == total
    os.remove(path)


@pytest.mark.parametrize('compression', ['zstd', 'lz4'])
def test_chunks_compressed_in_the_background_give_the_same_file(
    tmp_path, rng, compression, monkeypatch
):
    """A worker thread compresses closed chunks while the next fills; the file holds the
    chunks of packing each in line: same messages in the same order, same chunk bounds
    and sizes (the run's wall-clock metadata differs between any two files)."""
    from ucm_bringup import mcap_writer

    # serialised once: rclpy leaves CDR padding bytes uninitialised, so two serialisations
    # of one message may differ in them
    sent = []
    for t, q, v, _u, _energy in simulated_run(rng, ticks=400):
        state = codecs.state_msg(NAMES, q, v, np.zeros(7), t)
        sent += [('/clock', 'rosgraph_msgs/msg/Clock', codecs.clock_msg(t), t),
                     ('/lattice/state', 'sensor_msgs/msg/JointState', state, t)]  # fmt: skip
    sent = [(topic, kind, serialize_message(m), t) for topic, kind, m, t in sent]
    layouts = {}
    for in_flight in (0, 1, 3):
        monkeypatch.setattr(mcap_writer, 'CHUNKS_IN_FLIGHT', in_flight)
        path = tmp_path / f'run{in_flight}.mcap'
        with RunWriter(path, compression=compression, chunk_size=4096) as w:
            for i, (topic, kind, data, t) in enumerate(sent):
                w.write_serialized(topic, kind, data, t)
                if i == 300:
                    w.add_metadata('ucm_run', {'note': 'metadata between chunks'})
        with open(path, 'rb') as f:
            reader = make_reader(f)
            chunks = [
                (c.message_start_time, c.message_end_time, c.uncompressed_size,
                 c.compressed_size)
                for c in reader.get_summary().chunk_indexes
            ]  # fmt: skip
            messages = [
                (ch.topic, m.log_time, m.data)
                for _, ch, m in reader.iter_messages(log_time_order=False)
            ]
        layouts[in_flight] = (chunks, messages)
    assert len(layouts[0][0]) > 20  # many chunks, several in flight at once
    assert layouts[1] == layouts[0] and layouts[3] == layouts[0]
    assert len(read_run(tmp_path / 'run1.mcap').topics['/lattice/state']) == 400


def test_a_writer_left_open_is_finalised_at_exit(tmp_path):
    """Closed by atexit, after the interpreter stopped taking new threads: the last chunks
    are packed in line and the file holds every message."""
    path = tmp_path / 'run.mcap'
    child = textwrap.dedent(
        """
        import sys
        from ucm_bringup.mcap_writer import RunWriter
        from ucm_msgs_py import codecs
        w = RunWriter(sys.argv[1], chunk_size=2048)
        for k in range(3000):
            w.write('/clock', codecs.clock_msg(k), k)
        """
    )
    subprocess.run([PY, '-c', child, str(path)], check=True, timeout=60)
    stamps = [t for t, _ in read_run(path).topics['/clock']]
    assert stamps == list(range(3000))

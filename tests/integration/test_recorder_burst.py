"""The recorder's batches against a burst: a publisher process sends thousands of ticks
as fast as it can (no flow control), far more than one flush of the recorder takes (its
10 ms progress timer), with messages of another run, repeated states and two wrenches per
tick in between. Every message of this run must be in the file, per topic in publication
order and byte for byte, the foreign ones counted and not written, /clock written once
before each new state stamp, the wrenches decimated by stamp (docs/ros_graph.md, "Recorder
throughput")."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

from mcap.reader import make_reader
import numpy as np
import pytest

from ucm_bringup.mcap_reader import read_metadata
from ucm_msgs_py import cdr

pytestmark = pytest.mark.ros

PY = sys.executable
TICKS = 3000
TICK_NS = 1_000_000
WRENCH_PERIOD_NS = 5_000_000
RUN = 'run-a'

# Per tick k (stamp k ms): the state of this run (twice every 97th tick), a state of run
# 'run-b' (same id length) every 10th tick and of 'another-run' every 33rd, the control,
# two wrenches (frames m1, m2). Prints the stamps of this run's states it published and the
# bytes of its messages (the file must hold these: CDR padding is whatever the serializer
# left, so a second serialization is not byte-identical).
PUBLISHER = textwrap.dedent(
    """
    import json, struct, sys, time
    import numpy as np
    import rclpy
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock
    from std_srvs.srv import Trigger
    from ucm_msgs_py import codecs, qos, schemas, topics

    ticks, tick_ns, run = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
    rclpy.init()
    node = rclpy.create_node('burst_plant')
    names = [f'm{i}' for i in range(101)]
    ones = np.ones(101)
    def state(run_id):
        return serialize_message(codecs.state_msg(names, ones, ones, ones, 0, run_id))
    joint = schemas.message_class(topics.JOINT_STATE_TYPE)
    wrench = schemas.message_class(topics.WRENCH_TYPE)
    pub = {
        'state': node.create_publisher(joint, '/lattice/state', qos.offered_qos('/lattice/state')),
        'control': node.create_publisher(
            joint, '/lattice/control', qos.offered_qos('/lattice/control')),
        'wrench': node.create_publisher(
            wrench, '/lattice/wrench', qos.offered_qos('/lattice/wrench')),
    }
    own, run_b, other = state(run), state('run-b'), state('another-run')
    control = serialize_message(codecs.control_msg(names, ones, 0, run))
    w1, w2 = (serialize_message(w) for w in codecs.wrench_msgs(
        ['m1', 'm2'], np.ones((2, 3)), np.ones((2, 3)), 0, run))
    progress = [-1]
    node.create_subscription(
        Clock, topics.RECORD_PROGRESS,
        lambda m: progress.__setitem__(0, codecs.clock_from_msg(m)), qos.BARRIER_QOS)
    deadline = time.monotonic() + 30
    while any(p.get_subscription_count() < 1 for p in pub.values()):
        rclpy.spin_once(node, timeout_sec=0.01)
        if time.monotonic() > deadline:
            sys.exit('recorder never subscribed')
    stamp = struct.Struct('<iI')
    def stamped(template, t):
        buf = bytearray(template)
        stamp.pack_into(buf, 4, *divmod(t, 1_000_000_000))
        return bytes(buf)
    sent = []
    t0 = time.perf_counter()
    for k in range(ticks):
        t = k * tick_ns
        for _ in range(2 if k % 97 == 0 else 1):
            pub['state'].publish(stamped(own, t))
            sent.append(t)
        if k % 10 == 0:
            pub['state'].publish(stamped(run_b, t))
        if k % 33 == 0:
            pub['state'].publish(stamped(other, t))
        pub['control'].publish(stamped(control, t))
        pub['wrench'].publish(stamped(w1, t))
        pub['wrench'].publish(stamped(w2, t))
    print(f'published in {time.perf_counter() - t0:.3f} s', flush=True)
    last = (ticks - 1) * tick_ns
    deadline = time.monotonic() + 300  # a safety net: the recorder's confirmation decides
    while progress[0] < last and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.01)
    client = node.create_client(Trigger, topics.RECORD_STOP_SERVICE)
    assert client.wait_for_service(timeout_sec=10)
    future = client.call_async(Trigger.Request())
    rclpy.spin_until_future_complete(node, future, timeout_sec=10)
    print('stop answered', future.result().success, flush=True)
    templates = {'state': own, 'control': control, 'wrenches': [w1, w2]}
    print(json.dumps({'sent': sent, **{
        k: v.hex() if isinstance(v, bytes) else [w.hex() for w in v] for k, v in templates.items()
    }}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    """
)


def _at(template: bytes, t: int) -> bytes:
    """`template` with its leading stamp set to `t` [ns]."""
    return template[:4] + cdr.encode_clock(t)[4:] + template[12:]


def test_a_burst_is_recorded_whole_in_order_in_batches(tmp_path):
    out = tmp_path / 'burst.mcap'
    recorder = subprocess.Popen(
        [PY, '-m', 'ucm_bringup.record', '--ros-args',
         '-p', f'output:={out}', '-p', 'use_sim_time:=false', '-p', f'run_id:={RUN}',
         '-p', "topics:=['/clock', '/lattice/state', '/lattice/control', '/lattice/wrench']",
         '-p', 'clock_from:=/lattice/state',
         # progress over the wrenches too: the publisher stops the recorder (and exits) only
         # once every topic is recorded up to the last tick
         '-p', "progress_topics:=['/lattice/state', '/lattice/control', '/lattice/wrench']",
         '-p', f"record_periods:=['lattice/wrench:{WRENCH_PERIOD_NS * 1e-9}']"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )  # fmt: skip
    publisher = subprocess.Popen(
        [PY, '-c', PUBLISHER, str(TICKS), str(TICK_NS), RUN],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        pub_out, _ = publisher.communicate(timeout=400)
        rec_out, _ = recorder.communicate(timeout=60)
    finally:
        for proc in (recorder, publisher):
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert publisher.returncode == 0 and 'stop answered True' in pub_out, pub_out
    assert recorder.returncode == 0, rec_out
    published = json.loads(pub_out.strip().splitlines()[-1])
    sent_states = published['sent']
    state, control = bytes.fromhex(published['state']), bytes.fromhex(published['control'])
    wrenches = [bytes.fromhex(w) for w in published['wrenches']]
    at = _at

    with open(out, 'rb') as f:  # in file order, not sorted by log time
        records = [
            (channel.topic, message.log_time, message.data)
            for _, channel, message in make_reader(f).iter_messages(log_time_order=False)
        ]
    by_topic: dict[str, list[bytes]] = {}
    for topic, _, data in records:
        by_topic.setdefault(topic, []).append(data)
    ticks = [k * TICK_NS for k in range(TICKS)]
    assert len(sent_states) == TICKS + len(range(0, TICKS, 97))
    assert by_topic['/lattice/state'] == [at(state, t) for t in sent_states]
    assert by_topic['/lattice/control'] == [at(control, t) for t in ticks]
    kept = [t for t in ticks if t % WRENCH_PERIOD_NS == 0]
    assert by_topic['/lattice/wrench'] == [at(w, t) for t in kept for w in wrenches]
    assert by_topic['/clock'] == [cdr.encode_clock(t) for t in ticks]
    # each /clock record comes right before the first state of its stamp, at its log time
    clocks = 0
    for i, (topic, log, data) in enumerate(records):
        if topic == '/clock':
            clocks += 1
            nxt = next(r for r in records[i + 1 :] if r[0] == '/lattice/state')
            assert nxt[1] == log == cdr.decode_clock(data) and nxt[2][4:12] == data[4:12]
    assert clocks == TICKS

    counts = read_metadata(out)['ucm_recorder_counts']
    foreign = len(range(0, TICKS, 10)) + len(range(0, TICKS, 33))
    assert json.loads(counts['foreign']) == {'/lattice/state': foreign}
    assert json.loads(counts['received']) == {
        '/clock': TICKS,
        '/lattice/state': len(sent_states) + foreign,
        '/lattice/control': TICKS,
        '/lattice/wrench': 2 * TICKS,
    }
    # the burst came faster than the flushes: batches of many messages were written
    assert int(counts['largest_batch']) >= 20, counts
    decimation = json.loads(read_metadata(out)['ucm_decimation']['/lattice/wrench'])
    assert (decimation['kept'], decimation['dropped']) == (2 * len(kept), 2 * (TICKS - len(kept)))


def _recorded(path) -> list[tuple]:
    with open(path, 'rb') as f:
        return [
            (channel.topic, message.log_time, message.publish_time, message.data)
            for _, channel, message in make_reader(f).iter_messages(log_time_order=False)
        ]


def test_small_and_large_batches_write_the_same_records(tmp_path):
    """The same messages through flushes of one tick (each message on its own, below
    `SMALL_BATCH`) and through one flush of all (numpy): per topic the same records in the
    same order, log times and bytes, the same counts."""
    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.serialization import serialize_message

    from ucm_bringup.record import SMALL_BATCH, Recorder
    from ucm_msgs_py import codecs

    names = [f'm{i}' for i in range(7)]
    ones = np.ones(7)
    templates = {
        '/lattice/state': serialize_message(codecs.state_msg(names, ones, ones, ones, 0, RUN)),
        '/lattice/control': serialize_message(codecs.control_msg(names, ones, 0, RUN)),
        '/lattice/wrench': serialize_message(
            codecs.wrench_msgs(['m1'], np.ones((1, 3)), np.ones((1, 3)), 0, RUN)[0]
        ),
    }
    foreign = serialize_message(codecs.state_msg(names, ones, ones, ones, 0, 'run-b'))
    foreign_wrench = serialize_message(
        codecs.wrench_msgs(['m1'], np.ones((1, 3)), np.ones((1, 3)), 0, 'run-b')[0]
    )
    ticks = []
    for k in range(3 * SMALL_BATCH):
        t = k * TICK_NS
        tick = [('/lattice/state', _at(templates['/lattice/state'], t))]
        if k % 5 == 0:  # a repeated state, then one of another run
            tick += [tick[0], ('/lattice/state', _at(foreign, t))]
        tick += [(topic, _at(templates[topic], t)) for topic in templates if 'state' not in topic]
        if k % 5 == 1:  # a wrench of another run (same size: in the numpy batch)
            tick.append(('/lattice/wrench', _at(foreign_wrench, t)))
        ticks.append(tick)
    files = {}
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        for name, per_flush in (('small', 1), ('large', len(ticks))):
            out = tmp_path / f'{name}.mcap'
            params = {
                'output': str(out),
                'run_id': RUN,
                'clock_from': '/lattice/state',
                'topics': ['/clock', *templates],
                'record_periods': [f'lattice/wrench:{WRENCH_PERIOD_NS * 1e-9}'],
            }
            node = Recorder(
                context=context,
                parameter_overrides=[Parameter(k, value=v) for k, v in params.items()],
            )
            for i in range(0, len(ticks), per_flush):
                for tick in ticks[i : i + per_flush]:
                    for topic, data in tick:
                        node.pending[topic].append(data)
                node.flush()
            states = sum(topic == '/lattice/state' for tick in ticks for topic, _ in tick)
            assert node.largest_batch == (3 if name == 'small' else states)
            node.finish()
            node.destroy_node()
            files[name] = out
    finally:
        rclpy.shutdown(context=context)
    # per topic (the file interleaves the topics by flush: one tick or all of them)
    small, large = (sorted(_recorded(files[n]), key=lambda r: r[0]) for n in ('small', 'large'))
    fifth = len(range(0, len(ticks), 5))  # ticks with a repeated state and a kept wrench
    assert [r[0] for r in small].count('/lattice/state') == len(ticks) + fifth
    assert len(small) == 3 * len(ticks) + 2 * fifth  # + /clock, control; wrenches decimated
    # the same records; publish_time is the log time, the stamp (whatever the flush)
    assert small == large
    assert all(r[2] == r[1] for r in small)
    counts = [read_metadata(files[n])['ucm_recorder_counts'] for n in ('small', 'large')]
    foreign_counts = json.loads(counts[0]['foreign'])
    wrenches = len(range(1, len(ticks), 5))
    assert foreign_counts == {'/lattice/state': fifth, '/lattice/wrench': wrenches}
    assert [{k: v for k, v in c.items() if k != 'largest_batch'} for c in counts[1:]] == [
        {k: v for k, v in counts[0].items() if k != 'largest_batch'}
    ]

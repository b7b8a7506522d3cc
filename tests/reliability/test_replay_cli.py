"""Issue 11, item 2: ``scripts/ucm replay FILE`` replays into a subscriber.

The issue's probe: ``ucm replay`` always exited 2 (the argv handed to `replay.main` lost its
first element). Here the CLI replays a recording into a node that subscribes raw to every
recorded topic, and what arrives is the file, message for message and in order.
"""

from __future__ import annotations

import threading
import time

import pytest
from rclpy.serialization import deserialize_message
from reliability_helpers import SMALL, rogue_node, ucm

from ucm_bringup.embedded import run_embedded
from ucm_bringup.mcap_reader import iter_raw, read_channels
from ucm_dynamics import scenarios
from ucm_msgs_py import qos, schemas
from ucm_nodes.executors import make_executor

pytestmark = [pytest.mark.reliability, pytest.mark.ros]


def test_ucm_replay_publishes_the_recording_into_a_subscriber(tmp_path):
    sc = scenarios.load('ex1_homogeneous', {**SMALL, 'run.duration': 1.0})
    path = run_embedded(sc, tmp_path / 'run.mcap')
    # /tf (tf2_msgs has no wheel: no class to publish it with) is skipped, silently
    channels = {t: c for t, c in read_channels(path).items() if t != '/tf'}
    expected: dict[str, list[bytes]] = {}
    for topic, _type, _log, _pub, data in iter_raw(path):
        if topic in channels:
            expected.setdefault(topic, []).append(bytes(data))
    got: dict[str, list[bytes]] = {topic: [] for topic in channels}
    with rogue_node('replay_listener') as node:
        for topic, info in channels.items():
            offered = qos.qos_from_rosbag2_yaml(info.metadata['offered_qos_profiles'])[0]
            node.create_subscription(
                schemas.message_class(info.type_name),
                topic,
                lambda data, topic=topic: got[topic].append(bytes(data)),
                offered,
                raw=True,
            )
        executor = make_executor(context=node.context)
        executor.add_node(node)
        done = threading.Event()

        def spin():
            while not done.is_set():
                executor.spin_once(timeout_sec=0.05)

        spinner = threading.Thread(target=spin, daemon=True)
        spinner.start()
        try:
            proc = ucm('replay', path, '--rate', '0', '--wait-for-subscribers', timeout=120)
            deadline = time.monotonic() + 120  # a safety net: the count decides
            total = sum(len(v) for v in expected.values())
            while sum(len(v) for v in got.values()) < total and time.monotonic() < deadline:
                time.sleep(0.1)
        finally:
            done.set()
            spinner.join(5)
            executor.shutdown()
    assert proc.returncode == 0, proc.stderr
    assert 'skipping' not in proc.stderr, proc.stderr
    assert f'published {sum(len(v) for v in expected.values())} messages' in proc.stdout
    for topic, messages in expected.items():
        # CDR alignment padding is not initialised by rclpy's serializer: compare messages
        cls = schemas.message_class(channels[topic].type_name)
        sent = [deserialize_message(m, cls) for m in messages]
        arrived = [deserialize_message(m, cls) for m in got[topic]]
        assert arrived == sent, (topic, len(arrived), len(sent))


def test_ucm_replay_topics_replays_only_those(tmp_path):
    sc = scenarios.load('ex1_homogeneous', {**SMALL, 'run.duration': 0.5})
    path = run_embedded(sc, tmp_path / 'run.mcap')
    states = sum(1 for topic, *_ in iter_raw(path) if topic == '/lattice/state')
    proc = ucm('replay', path, '--rate', '0', '--topics', '/lattice/state', timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert f'published {states} messages' in proc.stdout, proc.stdout

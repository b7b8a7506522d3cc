"""Replay a recording: republish its messages, with /clock, at a chosen rate.

Usage::

    python -m ucm_bringup.replay RUN.mcap [--rate R] [--topics T ...] [--wait-for-subscribers]
        [--live [[HOST:]PORT]]

Messages are published in log-time order as the recorded CDR bytes (no deserialization),
each topic with the QoS its publishers offered (``offered_qos_profiles`` of the channel;
ucm conventions if absent). Sim time: if the recording has ``/clock``, its messages are
republished as recorded; otherwise a ``/clock`` message with the log time is published
before the first message of each new log time. Listeners run with ``use_sim_time: true``.

``--rate R`` plays R seconds of recorded time per wall second (``0``: as fast as
possible). ``--wait-for-subscribers`` waits (up to 30 s) until every publisher has a
subscriber before the first message, so that a recorder started alongside misses nothing.
``--live [PORT]`` also serves each message, as it is published, over the Foxglove WebSocket
protocol on 127.0.0.1:PORT (`ucm_bringup.live.LiveTee`, docs/live.md); a port that cannot
be bound ends the replay before it starts (one line, exit 2).

SIGINT or SIGTERM stops the replay at once (in the wait for subscribers, between two
messages or in the pacing sleep): one line ``ucm replay: interrupted (SIGINT) after N of M
messages`` on stderr and exit code 130, as ``ucm run`` (docs/ros_graph.md).

A file that is not a finalised ROS 2 MCAP (not MCAP, empty, truncated: ``ucm recover`` it
first) ends with one line and exit code 2; channels of types this installation cannot
publish (another encoding, an unknown message package) are skipped with a warning, but for
the types ucm writes without a wheel to publish them with (`ucm_msgs_py.schemas.VENDORED`:
the recording's ``/tf``), which are skipped silently: no ucm replay can publish them.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time

import rclpy
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args
from rosgraph_msgs.msg import Clock

from ucm_bringup.live import DEFAULT_PORT, LiveTee, check_free, url
from ucm_bringup.mcap_reader import iter_raw, read_channels
from ucm_msgs_py import codecs, schemas, topics
from ucm_msgs_py import qos as ucm_qos

_WAIT_FOR_SUBSCRIBERS_S = 30.0
EXIT_INTERRUPTED = 130
# Longest sleep between two looks at the stop flag [s]: a signal's handler runs during a
# sleep, but the sleep then goes on to its end (PEP 475).
_POLL_S = 0.02


def parse_args(argv: list[str]) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog='ucm replay', description=__doc__.splitlines()[0])
    parser.add_argument('recording', help='MCAP file written by ucm (or any rosbag2 MCAP)')
    parser.add_argument(
        '--rate', type=float, default=1.0, help='recorded seconds per wall second; 0 = no pacing'
    )
    parser.add_argument('--topics', nargs='+', help='replay only these topics')
    parser.add_argument(
        '--wait-for-subscribers',
        action='store_true',
        help='wait until every publisher is matched before the first message',
    )
    parser.add_argument(
        '--live', nargs='?', const=str(DEFAULT_PORT), metavar='PORT',
        help='serve the messages to Foxglove over WebSocket on [HOST:]PORT (docs/live.md)',
    )  # fmt: skip
    args = parser.parse_args(argv)
    if not args.rate >= 0 or args.rate == float('inf'):
        parser.error(f'`--rate` must be a finite number >= 0, got {args.rate}')
    return args


def _qos(topic: str, metadata: dict[str, str]):
    offered = ucm_qos.qos_from_rosbag2_yaml(metadata.get('offered_qos_profiles', ''))
    return offered[0] if offered else (ucm_qos.qos_for_topic(topic) or ucm_qos.STATE_QOS)


class Replayer(Node):
    """Publishers for the recorded topics, plus /clock."""

    def __init__(self, channels, wanted: list[str] | None):
        super().__init__('ucm_replay')
        self.publishers_by_topic = {}
        for topic, info in channels.items():
            if wanted and topic not in wanted:
                continue
            cls = replayable(info)
            if cls is None:
                continue
            self.publishers_by_topic[topic] = self.create_publisher(
                cls, topic, _qos(topic, info.metadata)
            )
        self.has_clock = topics.CLOCK in self.publishers_by_topic
        if not self.has_clock:
            self.clock_pub = self.create_publisher(Clock, topics.CLOCK, ucm_qos.CLOCK_QOS)

    def wait_for_delivery(self, timeout_s: float) -> None:
        """Block until reliable subscribers acknowledged everything (or `timeout_s`)."""
        pubs = list(self.publishers_by_topic.values())
        if not self.has_clock:
            pubs.append(self.clock_pub)
        for pub in pubs:
            if pub.qos_profile.reliability == ReliabilityPolicy.RELIABLE:
                pub.wait_for_all_acked(Duration(seconds=timeout_s))

    def wait_for_subscribers(self, timeout_s: float, stop: list[str]) -> bool:
        """Every publisher has a subscriber (True), or `timeout_s` passed or a stop came."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and not stop:
            if all(p.get_subscription_count() > 0 for p in self.publishers_by_topic.values()):
                return True
            time.sleep(_POLL_S)
        return False


def replayable(info):
    """The message class of a recorded channel, or None (warned) if it cannot be published."""
    try:
        if schemas.split_type_name(info.type_name) in schemas.VENDORED:
            return None  # ucm's own frames (module docstring): never publishable here
        return schemas.message_class(info.type_name)
    except (ValueError, ImportError, AttributeError) as exc:
        print(f'ucm replay: skipping {info.topic} ({info.type_name}): {exc}', file=sys.stderr)
        return None


def check_recording(path: str) -> dict:
    """The channels of a finalised ROS 2 MCAP; ValueError (one line) for anything else."""
    from pathlib import Path

    from ucm_bringup.mcap_recovery import is_finalised

    file = Path(path)
    if file.is_dir() or not file.is_file():
        raise ValueError('not a file')
    with open(file, 'rb') as stream:
        magic = stream.read(8)
    if not magic:
        raise ValueError('an empty file')
    if magic != b'\x89MCAP0\r\n':
        raise ValueError('not an MCAP file')
    if not is_finalised(file):
        raise ValueError(
            'not finalised (truncated, or its recorder crashed): '
            f'`ucm recover {path}` writes a finalised copy'
        )
    channels = read_channels(file)
    if not channels:
        raise ValueError('no topic in it')
    return channels


def _sleep_until(wall: float, stop: list[str]) -> None:
    """Sleep until monotonic time `wall` [s] or a stop, whichever comes first."""
    while not stop:
        left = wall - time.monotonic()
        if left <= 0:
            return
        time.sleep(min(left, _POLL_S))


def serve_live(address: str, node: Replayer, channels: dict) -> LiveTee:
    """A `LiveTee` on `address` with the replayed topics (keys: the topic names)."""
    return LiveTee(
        address, 'ucm replay', {t: channels[t].type_name for t in node.publishers_by_topic}
    )


def replay(
    node: Replayer, path: str, rate: float, stop: list[str], live: LiveTee | None = None
) -> int:
    """Publish the recording until its end or a stop (`stop` not empty), and send each
    message to `live`; return the number of messages published."""
    count = 0
    last_clock = -1
    wall0 = time.monotonic()
    t0 = None
    for topic, _type, log_ns, _pub_ns, data in iter_raw(path, list(node.publishers_by_topic)):
        if t0 is None:
            t0 = log_ns
        if rate > 0:
            _sleep_until(wall0 + (log_ns - t0) / 1e9 / rate, stop)
        if stop:
            break
        if not node.has_clock and log_ns > last_clock:
            node.clock_pub.publish(codecs.clock_msg(log_ns))
            last_clock = log_ns
        node.publishers_by_topic[topic].publish(data)
        if live is not None:
            live.log(topic, data, log_ns)
        count += 1
    return count


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv if argv is None else argv
    args = parse_args(remove_ros_args(argv)[1:])
    try:
        channels = check_recording(args.recording)
    except (OSError, ValueError) as exc:
        print(f'ucm replay: cannot replay {args.recording}: {exc}', file=sys.stderr)
        return 2
    if not any(replayable(info) for info in channels.values()):
        print(
            f'ucm replay: cannot replay {args.recording}: no topic of a ROS 2 type '
            f'({", ".join(f"{i.topic} [{i.type_name}]" for i in channels.values())})',
            file=sys.stderr,
        )
        return 2
    if args.live is not None:
        try:  # before any node: a port taken starts nothing
            args.live = check_free(args.live)
        except ValueError as exc:
            print(f'ucm replay: {exc}', file=sys.stderr)
            return 2
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    stop: list[str] = []  # the signals received

    def on_signal(signum, frame):
        stop.append(signal.Signals(signum).name)

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    node = Replayer(channels, args.topics)
    code = 0
    live = None
    try:
        if args.live is not None:  # the replayed topics, advertised before a viewer connects
            live = serve_live(args.live, node, channels)
            print(f'ucm replay: live: Foxglove, Open connection, {url(live.address)}', flush=True)
        if args.wait_for_subscribers:
            print(
                f'ucm replay: waiting for a subscriber of every topic (up to '
                f'{_WAIT_FOR_SUBSCRIBERS_S:g} s)',
                flush=True,
            )
            if not node.wait_for_subscribers(_WAIT_FOR_SUBSCRIBERS_S, stop) and not stop:
                print('ucm replay: not every topic has a subscriber; replaying anyway', flush=True)
        count = replay(node, args.recording, args.rate, stop, live) if not stop else 0
        if stop:
            total = sum(
                info.count for t, info in channels.items() if t in node.publishers_by_topic
            )
            print(
                f'ucm replay: interrupted ({stop[0]}) after {count} of {total} messages of '
                f'{args.recording}',
                file=sys.stderr,
                flush=True,
            )
            return EXIT_INTERRUPTED
        node.wait_for_delivery(_WAIT_FOR_SUBSCRIBERS_S)
        print(f'ucm replay: published {count} messages from {args.recording}', flush=True)
    except (OSError, ValueError) as exc:
        print(f'ucm replay: {exc}', file=sys.stderr)
        code = 1
    finally:
        if live is not None:
            live.close()
        node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    sys.exit(main())

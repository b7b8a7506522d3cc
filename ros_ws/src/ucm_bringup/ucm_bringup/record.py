"""Recorder node: every topic of a run into one rosbag2-compatible MCAP, losing nothing.

Usage::

    python -m ucm_bringup.record --ros-args -p output:=run.mcap -p use_sim_time:=true \\
        -p topics:="['/clock', '/lattice/state', '/lattice/control']" \\
        -p record_periods:="['lattice/state:0.01']"

Parameters (ROS; also ``--params-file``):

- ``output`` (string, required): the MCAP file; written as ``output.part`` until finalised.
- ``topics`` (string[]): topics to record; empty = every topic that appears in the graph
  (except ``/rosout`` and ``/parameter_events``). Relative names (``lattice/state``) are
  resolved in the recorder's namespace (``-r __ns:=/robot1`` records
  ``/robot1/lattice/state``); the file holds the resolved names.
- ``record_periods`` (string[]): ``'topic:period_s'`` entries. A listed topic keeps the first
  message of each period bucket ``floor(stamp / period)`` of its header stamp (sim time,
  integer ns), so with a control period that divides the record period the kept states are
  exactly those at t = k period. What was decimated goes to the ``ucm_decimation`` metadata.
- ``clock_from`` (string): a stamped topic (the plant's state) whose stamps give ``/clock``:
  the recorder does not read ``/clock`` (one delivery per tick saved, docs/ros_graph.md) but
  writes a ``/clock`` record before each kept message of that topic with a new stamp (the
  CDR bytes the clock publishes for that tick, `ucm_msgs_py.cdr.encode_clock`), and its own
  clock follows those stamps (`ucm_nodes.simtime`, set on the progress timer); empty =
  record ``/clock`` as published. The launcher sets it in lockstep, where the recorded
  ticks are exactly the states' stamps; in realtime (ticks and states differ) the recorder
  reads ``/clock``.
- ``run_id``: the run's id (docs/messages.md, "Run id"); a JointState, WrenchStamped or
  MarkerArray of another run is dropped and counted (``ucm_recorder_counts.foreign``).
- ``durable_topics`` (string[]): topics read transient local: a writer the run does not
  hold back until the recorder matched (a foreign controller, ``ucm run --controller
  external``) hands the recorder its first messages however late the two match.
- ``tf_from`` (string[]): ``'<state topic>=<scenario JSON>'`` entries (the plant's flat
  ROS parameters, `ucm_bringup.frames.tf_from_param`): with each kept message of that state
  topic the recorder writes a ``/tf`` record, the plant's body frames in that state, at
  its stamp (`ucm_bringup.frames.BodyFrames`: the embedded run's very bytes; tf2_msgs has
  no wheel, so no node publishes it). The launcher fills it for every controlled plant.
- ``compression`` (``zstd`` | ``lz4`` | ``none``), ``metadata_file`` (YAML mapping
  record name -> {key: value}, written into the file), ``drain_timeout`` [s].
- ``live`` (string, ``[HOST:]PORT``; empty = off): serve every recorded message, as it is
  written, over the Foxglove WebSocket protocol (`ucm_bringup.live.LiveTee`, docs/live.md);
  a port that cannot be bound stops the node before the file exists (exit 2).

How it records: subscriptions are ``raw=True`` (the CDR bytes go to the file without being
deserialized); types come from the ucm topic conventions (`ucm_msgs_py.topics`) or from the
graph; the subscription QoS is the ucm profile of the topic (reliable, volatile, deep
history) or, for other topics, adapted to the publishers' offers as rosbag2 does.

Offered QoS (the channel's ``offered_qos_profiles``, as rosbag2 writes it): the channel is
created when its first message arrives, when the publishers are known, with one profile per
publisher in the graph: reliability and durability as the graph reports them (DDS discovery
carries them), history and depth from the ucm definition of the topic
(`ucm_msgs_py.qos.offered_qos` with the run's ``history_depth``: discovery does not carry
history, rmw reports ``unknown``/0); a topic without ucm convention keeps what the graph
reports. ``/clock`` written from the state's stamps gets the clock's offer. A subscribed
topic that never had a message gets the definition at `Recorder.finish`.

Times (parameter ``log_time``): with ``stamp`` (default) ``log_time`` and ``publish_time`` are
both the header stamp of stamped types (sim time of the sample: the instant the plant or
controller published it, as the embedded run writes it; a MarkerArray: its markers' stamp),
so every topic of one instant has the same log time, a lockstep recording is deterministic
and Foxglove, which plays by log time, shows the 3-D markers and the plots of an instant
together (``publish_time <= log_time`` as in rosbag2, here equal). With ``receive``,
rosbag2's semantics: ``log_time`` is the receive time on this node's clock (sim time under
``use_sim_time``) and ``publish_time`` the stamp. Why not receive time by default: a
recorder that lags the loop reads a sim clock that has already moved on (rclpy's time source
keeps only the latest /clock); replaying 300 ticks of 1 ms as fast as possible gave receive
times up to 63 ms ahead of the stamps. Unstamped types always log the receive time (the
time of the flush that writes them, below: a decimated unstamped topic keeps all of a batch
or none).

Cost per message (docs/ros_graph.md, "Recorder throughput"): no recorder code per message.
Each subscription's callback is the ``append`` of the topic's pending list (a builtin the
executor calls without a Python frame); the progress timer (``progress_period``, 10 ms)
first writes each topic's pending messages as one batch (`Recorder.flush`): the batch
writer, built per topic with every branch decided at subscription, stacks messages of one
size into a numpy array and reads the stamps (`stamps_from_rows`), compares the run id's
bytes in place (`run_id_check`; only a mismatch is decoded; a MarkerArray, a few per
simulated second, is decoded whole and logged at its markers' stamp), decimates
(`Decimator.keep_many`), builds the ``/clock`` records (`ucm_msgs_py.cdr.encode_clock_batch`)
and, for a ``tf_from`` state, the ``/tf`` records (positions read in place, one numpy pass,
`ucm_bringup.frames.BodyFrames.from_states`: such a state always takes the batch path), and
appends the records to the open chunk in one call (`RunWriter.write_ticks`); per topic the
file keeps the order of arrival, a ``/clock`` record right before the first state of its
stamp and (log time ``stamp``) its ``/tf`` record right after it. A message reaches the
file within one progress period, and the progress published covers only what is written.
``publish_time`` of a message (``log_time`` with ``receive``) is this node's clock at the
flush that wrote it (for ``clock_from``'s topic, its own stamp: the clock follows it), not
per message. The executor runs in 0.1 s slices
(`spin_until_stopped`).

Reset (the sim clock's ``~/reset``, docs/ros_graph.md "Sim control"): the recorder writes
what arrived before the marker (a flush), records the marker
(`ucm_msgs_py.topics.SIM_RESET`, stamped with the time the next tick would have had) and
from then on writes ``log_time = stamp + offset``, the offset being the sum of those marker
stamps: the file's log time keeps increasing across resets (readers order by it) while the
header stamps are sim time, back at 0; ``/clock`` is written again from 0. The offsets go to
``ucm_recorder_counts.resets`` (one per reset).

Stopping: SIGINT, SIGTERM or a call of the ``/ucm/record/stop`` service (std_srvs/Trigger)
set a flag; the node keeps receiving until no message arrived for ``drain_timeout``, writes
what is pending, then `RunWriter.close` finalises the file and renames it, and one line with
the counts is printed. rclpy's own signal handlers are not installed, so the file is
finalised in the main thread after the executor returns, never from inside a callback.

A full file system (no space left, the file size limit, a quota: `RunWriter` raises
`ucm_bringup.mcap_writer.RecordingFullError`) stops the node at once: nothing more is written,
the ``.part`` ends at its last complete record, and the node exits with code 1 after one line
``ucm_recorder: FAILED <what was refused, the file, how much it holds>`` (`FAILED`), which
the launcher reports as the run's failure.
"""

from __future__ import annotations

from dataclasses import dataclass
import itertools
import json
import signal
import struct
import sys
import time

from diagnostic_msgs.msg import DiagnosticStatus
import numpy as np
from rcl_interfaces.msg import ParameterDescriptor
import rclpy
from rclpy.clock import Clock as RclpyClock
from rclpy.clock import ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger
import yaml

from ucm_bringup import frames, output_path
from ucm_bringup.live import LiveTee
from ucm_bringup.mcap_writer import RecordingFullError, RunWriter
from ucm_msgs_py import cdr, codecs, markers, schemas, tf, topics
from ucm_msgs_py import qos as ucm_qos
from ucm_nodes.dds import use_ucm_dds_profile
from ucm_nodes.executors import spin_slice
from ucm_nodes.fast_exit import run_main
from ucm_nodes.simtime import follow_sim_time

_IGNORED_TOPICS = frozenset({'/rosout', '/parameter_events'})
_NS = 1_000_000_000
_STAMP_LE = struct.Struct('<iI')
_LENGTH_LE = struct.Struct('<I')
# Batches of a topic with fewer messages are written one message at a time: numpy's fixed cost
# per batch is about that of 30 messages (docs/ros_graph.md, "Recorder throughput").
SMALL_BATCH = 32
# Longest time spent draining after a stop request, whatever the traffic [s].
_MAX_DRAIN_S = 10.0
#: how the recorder's last line says why it ended the run (the launcher reports the rest)
FAILED = 'ucm_recorder: FAILED '


@dataclass
class Decimator:
    """Keep the messages of the first stamp in each period bucket of the header stamp.

    ``keep(stamp)`` is True when ``stamp // period_ns`` differs from the bucket of the last
    kept message (so a backward jump of sim time starts a new bucket), and for every further
    message with that same stamp (one wrench per actuated body per tick stay together).
    """

    period_ns: int
    kept: int = 0
    dropped: int = 0
    _bucket: int | None = None
    _stamp: int | None = None

    def keep(self, stamp_ns: int) -> bool:
        bucket = stamp_ns // self.period_ns
        if stamp_ns == self._stamp:
            self.kept += 1
            return True
        if bucket == self._bucket:
            self.dropped += 1
            return False
        self._bucket = bucket
        self._stamp = stamp_ns
        self.kept += 1
        return True

    def keep_many(self, stamps_ns: np.ndarray) -> np.ndarray:
        """`keep` of each stamp of `stamps_ns` (int64, in order) at once: the mask of kept.

        After any message the last kept bucket is that message's bucket (kept or dropped), so
        message i starts a bucket where its bucket differs from message i - 1's; it is kept
        then, or when its stamp is the first stamp of the bucket run it belongs to.
        """
        n = len(stamps_ns)
        if not n:
            return np.zeros(0, bool)
        buckets = stamps_ns // self.period_ns
        prev = np.empty(n, np.int64)
        prev[1:] = buckets[:-1]
        starts = buckets != prev
        starts[0] = self._bucket is None or buckets[0] != self._bucket
        first = np.maximum.accumulate(np.where(starts, np.arange(n), -1))
        run_stamp = np.where(first >= 0, stamps_ns[np.maximum(first, 0)], self._stamp or 0)
        kept = starts | (stamps_ns == run_stamp)
        self.kept += int(kept.sum())
        self.dropped += n - int(kept.sum())
        self._bucket = int(buckets[-1])
        self._stamp = int(run_stamp[-1])
        return kept


def own_frame_id_cdr(run_id: str) -> bytes:
    """``header.frame_id == run_id`` as it follows the stamp in little-endian CDR (uint32
    length with the NUL, the bytes, the NUL): a JointState of this run has these bytes at
    offset 12."""
    raw = run_id.encode()
    return _LENGTH_LE.pack(len(raw) + 1) + raw + b'\0'


def run_id_check(type_name: str, run_id: str):
    """How the recorder tells a message of type `type_name` of run `run_id` from another
    run's (docs/messages.md, "Run id"): ``(offset, own_bytes, foreign_id)``, or None for a
    type that carries no run id (``/clock``, a foreign type) or a recorder of no run.

    A message is this run's if its CDR bytes at ``offset`` are ``own_bytes`` (compared in
    place, for a whole batch at once); otherwise ``foreign_id(data)`` decodes it: None if
    it is this run's after all (encoded otherwise), else the run id it carries, described
    for the log line. MarkerArray has no id at a fixed place (``own_bytes`` empty): every
    marker's ``ns`` is decoded.
    """
    if not run_id:
        return None
    if type_name == topics.JOINT_STATE_TYPE:

        def foreign_frame(data: bytes) -> str | None:
            got = codecs.frame_id_from_cdr(data)
            return None if got == run_id else f'header.frame_id {got!r}'

        return 12, own_frame_id_cdr(run_id), foreign_frame
    if type_name == topics.WRENCH_TYPE:

        def foreign_body(data: bytes) -> str | None:
            got = codecs.frame_id_from_cdr(data)
            return None if topics.run_id_of_scoped(got) == run_id else f'header.frame_id {got!r}'

        # after the stamp: the frame id's length, then '<run_id>/<body>'
        return 16, f'{run_id}/'.encode(), foreign_body
    if type_name == topics.MARKERS_TYPE:

        def foreign_markers(data: bytes) -> str | None:
            got = markers.run_ids_from_cdr(data)
            return None if got <= {run_id} else f'marker ns run ids {sorted(got)}'

        return 0, b'', foreign_markers
    return None


def stamps_from_rows(rows: np.ndarray) -> np.ndarray:
    """The leading stamps [ns] (int64) of messages of one size, `rows` (K, size) uint8, as
    `ucm_msgs_py.codecs.stamp_from_cdr` reads them (little-endian CDR at once, others one
    by one)."""
    if rows.shape[1] >= 12 and (rows[:, 0] == 0).all() and (rows[:, 1] == 1).all():
        times = np.ascontiguousarray(rows[:, 4:12]).view('<u4')
        return times[:, 0].view('<i4').astype(np.int64) * _NS + times[:, 1]
    return np.array([codecs.stamp_from_cdr(row.tobytes()) for row in rows], np.int64)


def parse_record_periods(entries: list[str]) -> dict[str, int]:
    """Parse ``['topic:period_s', ...]`` into ``{'topic': period_ns}`` (names as given; the
    recorder resolves them in its namespace)."""
    periods = {}
    for entry in entries:
        topic, sep, value = entry.rpartition(':')
        try:
            period = float(value)
        except ValueError:
            period = float('nan')
        if not sep or not topic.strip().strip('/') or not period > 0 or period == float('inf'):
            raise ValueError(
                f'`record_periods` entries must be "topic:period_s" with period_s > 0, '
                f'got {entry!r}'
            )
        periods[topic.strip()] = max(1, round(period * _NS))
    return periods


def adapted_qos(offers: list[QoSProfile]) -> QoSProfile:
    """Request that matches every offer (rosbag2 ``adapt_request_to_offers``), deep history."""
    reliable = bool(offers) and all(o.reliability == ReliabilityPolicy.RELIABLE for o in offers)
    transient = bool(offers) and all(
        o.durability == DurabilityPolicy.TRANSIENT_LOCAL for o in offers
    )
    return QoSProfile(
        depth=ucm_qos.LOSSLESS_DEPTH,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if transient else DurabilityPolicy.VOLATILE,
    )


class Recorder(Node):
    """Subscribes raw to the run's topics and streams them into a `RunWriter`."""

    def __init__(self, **node_kwargs):
        super().__init__('ucm_recorder', **node_kwargs)
        output = self._declare('output', '', 'MCAP file to write (required)')
        wanted = self._declare('topics', [''], 'topics to record; empty = all in the graph')
        periods = self._declare(
            'record_periods', [''], "'topic:period_s' entries: decimate by header stamp"
        )
        compression = self._declare('compression', 'zstd', 'chunk compression zstd|lz4|none')
        metadata_file = self._declare('metadata_file', '', 'YAML of extra metadata records')
        live = self._declare('live', '', "'[HOST:]PORT': serve the recording live; '' = off")
        self.run_id = self._declare(
            'run_id', '', "this run's id: messages of another run are dropped and counted"
        )
        self.foreign: dict[str, int] = {}
        self.clock_from = self._declare(
            'clock_from', '', 'stamped topic whose stamps give /clock (not subscribed then)'
        )
        self.drain_timeout = self._declare(
            'drain_timeout', 0.5, 'after a stop, wait this long for the last messages [s]'
        )
        self.history_depth = self._declare(
            'history_depth',
            ucm_qos.LOSSLESS_DEPTH,
            "the run's writer history depth, recorded as the offered depth",
        )
        discovery_period = self._declare(
            'discovery_period', 0.2, 'how often to look for new topics in the graph [s]'
        )
        log_time = self._declare(
            'log_time', 'stamp', "MCAP log_time: 'stamp' (header stamp) or 'receive' time"
        )
        if log_time not in ('stamp', 'receive'):
            raise ValueError(f"`log_time` must be 'stamp' or 'receive', got {log_time!r}")
        self.log_by_stamp = log_time == 'stamp'
        progress_period = self._declare(
            'progress_period', 0.01, 'wall period of /ucm/record/progress reports [s]'
        )
        progress = self._declare(
            'progress_topics',
            [''],
            'topics whose lowest latest stamp is published on /ucm/record/progress; '
            'empty = every recorded state and control topic',
        )
        durable = self._declare(
            'durable_topics', [''], 'topics read transient local (foreign lockstep writers)'
        )
        tf_from = self._declare(
            'tf_from', [''], "'state_topic=<scenario JSON>': /tf from each kept state"
        )
        # a bad entry: one line before any file exists
        self.tf_from = {
            self._resolve(t): f for t, f in frames.parse_tf_from(tf_from, self.run_id).items()
        }
        if not output:
            raise ValueError('`output` must be set (the MCAP file to write)')
        self.topics = [self._resolve(t) for t in wanted if t.strip()]
        durable = {self._resolve(t) for t in durable}
        self.periods = {
            self._resolve(t): p
            for t, p in parse_record_periods([p for p in periods if p.strip()]).items()
        }
        if self.clock_from:
            self.clock_from = self._resolve(self.clock_from)
        # the topic whose stamps are this node's sim time: the state's (lockstep), else /clock
        self.time_topic = self.clock_from or topics.CLOCK
        extra = {}
        if metadata_file:
            with open(metadata_file) as f:
                extra = yaml.safe_load(f) or {}
        # the server first (a port that cannot be bound leaves no file), with the channels
        # of the topics known now (`LiveTee`: a viewer is then told of them as it connects)
        known = {t: topics.type_for_topic(t) for t in self.topics}
        if self.clock_from:
            known[topics.CLOCK] = topics.CLOCK_TYPE
        if self.tf_from:
            known[tf.TF] = tf.TF_MESSAGE_TYPE
        known = {t: type_name for t, type_name in known.items() if type_name is not None}
        self.live = LiveTee(live, f'ucm {self.run_id}'.strip(), known) if live else None
        self.writer = RunWriter(output, compression=compression, tee=self.live)
        self.writer.add_metadata(
            'ucm_recorder',
            {
                'node': self.get_fully_qualified_name(),
                'topics': json.dumps(self.topics),
                'record_periods': json.dumps({t: p / _NS for t, p in self.periods.items()}),
                'log_time': log_time,
                'use_sim_time': str(self.get_parameter('use_sim_time').value),
            },
        )
        for name, data in extra.items():
            self.writer.add_metadata(str(name), {str(k): str(v) for k, v in data.items()})
        # the bodies' frames (`ucm_bringup.frames`: the embedded run's very bytes)
        self.tf_channel = frames.register(self.writer) if self.tf_from else None
        self.decimators = {t: Decimator(p) for t, p in self.periods.items()}
        self.received: dict[str, int] = {}
        self.subscriptions_by_topic: dict[str, object] = {}
        # topic -> the messages received since the last `flush` (in order), its batch writer
        self.pending: dict[str, list[bytes]] = {}
        self.batch_writers: dict[str, object] = {}
        self.largest_batch = 0  # most messages of one topic written by one flush
        self.stop_reason: str | None = None
        #: the write the file system refused: the recording ended there (module docstring)
        self.full: RecordingFullError | None = None
        self.last_receive = time.monotonic()
        # Explicit list, else every recorded state and control topic (added on subscription).
        self.progress_topics = [self._resolve(t) for t in progress]
        self.progress_auto = not self.progress_topics
        self.latest_stamp: dict[str, int] = {}
        self.progress_ns = -1
        self.published_progress_ns = -1
        self.progress_pub = self.create_publisher(
            Clock, topics.RECORD_PROGRESS, ucm_qos.BARRIER_QOS
        )
        # the same, per topic (the lockstep clock reads its plants' progress here)
        self.latest_pub = self.create_publisher(
            DiagnosticStatus, topics.RECORD_LATEST, ucm_qos.BARRIER_QOS
        )
        self.latest_sent: tuple = ()
        self.latest_sent_at = -float('inf')
        # Progress goes out on a wall timer, not per message: one report per tick would cost
        # the recorder a publish and every listener a callback per tick.
        # Both timers run on the steady clock: sim time may be paused or not started yet.
        steady = RclpyClock(clock_type=ClockType.STEADY_TIME)
        self.progress_timer = self.create_timer(
            progress_period, self._publish_progress, clock=steady
        )
        self.create_service(Trigger, topics.RECORD_STOP_SERVICE, self._stop_callback)
        # Reset marker of the sim clock: log time continues across a reset.
        self.log_offset_ns = 0
        self.reset_offsets: list[int] = []
        self.reset_topic = self.resolve_topic_name(topics.SIM_RESET)
        self.subscriptions_by_topic[self.reset_topic] = self.create_subscription(
            Clock, topics.SIM_RESET, self._reset_callback, ucm_qos.BARRIER_QOS
        )  # listed: `_discover` must not subscribe to it a second time
        self.clock_written_ns = -1
        # sim time of the last `clock_from` stamp: this node's clock (-1: none yet)
        self.sim_now_ns = -1
        self.followed_ns = -1
        self.use_sim_time = bool(self.get_parameter('use_sim_time').value)
        # topic -> full type of subscribed topics whose channel is not created yet
        self.unregistered: dict[str, str] = {}
        self.channel_ids: dict[str, int] = {}  # topic -> channel id, once created
        if self.clock_from:
            self.unregistered[topics.CLOCK] = topics.CLOCK_TYPE
            self.received[topics.CLOCK] = 0
        for topic in self.topics:
            type_name = topics.type_for_topic(topic)
            if type_name is not None and not (self.clock_from and topic == topics.CLOCK):
                qos = ucm_qos.qos_for_topic(topic)
                if topic in durable:
                    qos = ucm_qos.lockstep_qos(qos)
                self._subscribe(topic, type_name, qos)
        self.discovery_timer = self.create_timer(discovery_period, self._discover, clock=steady)

    def _resolve(self, topic: str) -> str:
        """A ``topics`` entry as recorded: resolved in this node's namespace."""
        topic = topic.strip()
        if not topic.strip('/'):
            raise ValueError('`topics` entries must be non-empty topic names')
        try:
            return self.resolve_topic_name(topic)
        except Exception as exc:  # rclpy's name validation errors are no ValueError
            raise ValueError(f'`topics`: {topic!r} is not a valid topic name ({exc})') from None

    def offered_profiles(self, topic: str) -> list[QoSProfile]:
        """What the publishers of `topic` offer (see the module docstring, "Offered QoS")."""
        defined = ucm_qos.offered_qos(topic, self.history_depth)
        profiles = []
        for info in self.get_publishers_info_by_topic(topic):
            seen = info.qos_profile
            if defined is None:
                profiles.append(seen)
                continue
            profile = ucm_qos.with_depth(defined, defined.depth)
            profile.reliability, profile.durability = seen.reliability, seen.durability
            profiles.append(profile)
        if profiles:
            return profiles
        return [defined] if defined is not None else []

    def _register(self, topic: str) -> int:
        """Create the channel of `topic` (at its first message) and return its id."""
        type_name = self.unregistered.pop(topic, None)
        if type_name is not None:
            self.channel_ids[topic] = self.writer.register(
                topic, type_name, self.offered_profiles(topic) or None
            )
        return self.channel_ids[topic]

    def _declare(self, name, default, description):
        value = self.declare_parameter(
            name, default, ParameterDescriptor(description=description)
        ).value
        return [v for v in value if v] if isinstance(value, list) else value

    # -- subscriptions -----------------------------------------------------------------
    def _subscribe(self, topic: str, type_name: str, qos: QoSProfile) -> None:
        cls = schemas.message_class(type_name)
        full = schemas.full_type_name(type_name)
        self.unregistered[topic] = full  # the channel is created at the first message
        self.received[topic] = 0
        if self.progress_auto and topic.rsplit('/', 1)[-1] in ('state', 'control'):
            self.progress_topics.append(topic)
        decimator = self.decimators.get(topic)
        if decimator is not None and full not in codecs.STAMP_FIRST_TYPES:
            self.get_logger().warning(
                f'{topic} ({full}) has no leading stamp: decimating by receive time'
            )
        pending = self.pending[topic] = []
        self.batch_writers[topic] = self._make_batch_writer(topic, full, decimator)
        # the callback is the list's own append: no Python frame per message
        self.subscriptions_by_topic[topic] = self.create_subscription(
            cls, topic, pending.append, qos, raw=True
        )
        self.get_logger().info(f'recording {topic} [{full}]')

    def _make_batch_writer(self, topic: str, type_name: str, decimator: Decimator | None):
        """The batch writer of `topic`: every branch decided here; per batch (the messages
        that arrived since the last flush, in order) numpy does the per-message work (see
        "Cost per message" in the module docstring)."""
        write_raw = self.writer.write_raw
        write_ticks = self.writer.write_ticks
        channel_ids = self.channel_ids
        received = self.received
        is_markers = type_name == topics.MARKERS_TYPE
        stamped = type_name in codecs.STAMP_FIRST_TYPES
        reports_progress = stamped and topic in self.progress_topics
        latest = self.latest_stamp
        by_stamp = self.log_by_stamp
        gives_clock = stamped and topic == self.clock_from
        sets_time = stamped and topic == self.time_topic
        follows = sets_time and self.use_sim_time
        run_check = run_id_check(type_name, self.run_id)
        run_id = self.run_id if run_check is not None else ''
        own_at, own_bytes, foreign_id = run_check or (12, b'', None)
        own_frame = np.frombuffer(own_bytes, np.uint8) if own_bytes else None
        frame_end = own_at + len(own_bytes)
        now_ns = self._now_ns
        encode_clock_batch = cdr.encode_clock_batch
        encode_clock = cdr.encode_clock
        unpack_stamp = _STAMP_LE.unpack_from
        # a plant's state: a /tf record after each kept one (`ucm_bringup.frames`)
        body = self.tf_from.get(topic) if stamped else None
        tf_channel = self.tf_channel

        def write_rows(rows: np.ndarray, batch: list[bytes]) -> None:
            """Messages of one size, `rows` (K, size) uint8 = `batch` as an array."""
            if own_frame is not None:  # messages of another run are counted, not written
                own = (
                    (rows[:, own_at:frame_end] == own_frame).all(axis=1)
                    if rows.shape[1] >= frame_end
                    else np.zeros(len(rows), bool)
                )
                if not own.all():
                    for i in np.flatnonzero(~own):
                        got = foreign_id(batch[i])
                        if got is None:
                            own[i] = True  # the same id, encoded otherwise
                        else:
                            self._drop_foreign(topic, got)
                    rows = rows[own]
                    if not len(rows):
                        return
            if stamped:
                stamps = stamps_from_rows(rows)
                last = int(stamps[-1])
                if sets_time:
                    self.sim_now_ns = last
                    if follows:
                        follow_sim_time(self, last)
                if reports_progress:
                    latest[topic] = last
            else:
                stamps = np.full(len(rows), now_ns(), np.int64)  # decimated by receive time
            if decimator is not None:
                kept = decimator.keep_many(stamps)
                if not kept.all():
                    rows, stamps = rows[kept], stamps[kept]
                    if not len(rows):
                        return
            if not stamped:
                write_ticks(stamps, [(channel, rows)])
                return
            log = stamps + self.log_offset_ns
            own_log = log  # a record the recorder makes (/clock, /tf): at its instant
            if by_stamp:  # published at the sim time of its stamp (module docstring, "Times")
                recv = log
            else:  # received at its own stamp (`time_topic`: the clock follows it) or now
                recv = stamps if sets_time else np.full(len(stamps), now_ns(), np.int64)
                log, recv = recv, stamps
            tf_ok, tf_rows = body.from_states(rows) if body is not None else (None, None)
            # the /tf records go with their states (same times), else in a block at their
            # own instants
            together = by_stamp and tf_ok is not None and tf_ok.all()
            tf_part = [(tf_channel, tf_rows)] if together else []
            if tf_ok is not None and not together:
                tf_log = own_log[tf_ok]
                write_ticks(tf_log, [(tf_channel, tf_rows)], tf_log)
            if not gives_clock:
                write_ticks(log, [(channel, rows), *tf_part], recv)
                return
            # /clock before each state with a new stamp (the sim clock's CDR bytes)
            before = np.maximum.accumulate(np.concatenate(([self.clock_written_ns], stamps)))
            new = stamps > before[:-1]
            self.clock_written_ns = int(before[-1])
            received[topics.CLOCK] += int(new.sum())
            clock_rows = encode_clock_batch(stamps)
            if new.all() and by_stamp and not self.log_offset_ns:  # clock and state: same times
                write_ticks(log, [(clock_channel, clock_rows), (channel, rows), *tf_part], recv)
                return
            for i in range(len(rows)):  # some stamps repeat: one record at a time
                if new[i]:
                    t = int(own_log[i])
                    write_raw(clock_channel, clock_rows[i].tobytes(), t, t)
                write_raw(channel, rows[i].tobytes(), int(log[i]), int(recv[i]))
                if together:
                    t = int(own_log[i])
                    write_raw(tf_channel, tf_rows[i].tobytes(), t, t)

        def write_one(data: bytes) -> None:
            """One message: `write_rows`'s rules without numpy (a small batch, markers)."""
            if run_id and (not own_bytes or data[own_at:frame_end] != own_bytes):
                got = foreign_id(data)
                if got is not None:
                    self._drop_foreign(topic, got)
                    return
            # markers: the sim time of their frame (their markers' stamp), none if empty
            stamp_ns = markers.stamp_from_cdr(data) if is_markers else None
            has_stamp = stamped or stamp_ns is not None
            if stamped:
                if data[1] == 1 and data[0] == 0 and len(data) >= 12:  # little-endian CDR
                    sec, nanosec = unpack_stamp(data, 4)
                    stamp_ns = sec * _NS + nanosec
                else:
                    stamp_ns = codecs.stamp_from_cdr(data)
                if sets_time:
                    self.sim_now_ns = stamp_ns
                    if follows:
                        follow_sim_time(self, stamp_ns)
                if reports_progress:
                    latest[topic] = stamp_ns
                recv_ns = stamp_ns if sets_time else now_ns()
            elif has_stamp:
                recv_ns = now_ns()
            else:
                recv_ns = stamp_ns = now_ns()
            if decimator is not None and not decimator.keep(stamp_ns):
                return
            log_ns = stamp_ns + self.log_offset_ns if has_stamp else recv_ns
            if gives_clock and stamp_ns > self.clock_written_ns:
                self.clock_written_ns = stamp_ns
                received[topics.CLOCK] += 1
                write_raw(clock_channel, encode_clock(stamp_ns), log_ns, log_ns)
            if not has_stamp:
                write_raw(channel, data, log_ns, recv_ns)
            elif by_stamp:
                write_raw(channel, data, log_ns, log_ns)
            else:
                write_raw(channel, data, recv_ns, stamp_ns)

        def write(batch: list[bytes]) -> None:
            nonlocal channel, clock_channel
            received[topic] += len(batch)
            if channel is None:
                channel = channel_ids.get(topic)
                if channel is None:
                    channel = self._register(topic)
                if gives_clock:
                    clock_channel = channel_ids.get(topics.CLOCK) or self._register(topics.CLOCK)
            # numpy's fixed cost per batch would be more (a state with frames pays it anyway:
            # its /tf is numpy); markers have no stamp at a fixed place
            if (len(batch) < SMALL_BATCH and body is None) or is_markers:
                for data in batch:
                    write_one(data)
                return
            size = len(batch[0])
            if all(len(data) == size for data in batch):
                runs = [batch]
            else:  # messages of one size at a time, in order
                runs = [list(run) for _, run in itertools.groupby(batch, len)]
            for run in runs:
                rows = np.frombuffer(b''.join(run), np.uint8).reshape(len(run), len(run[0]))
                write_rows(rows, run)

        channel = clock_channel = None
        return write

    def _now_ns(self) -> int:
        """This node's clock [ns], as ``get_clock().now()`` gives it (module docstring,
        "Times"), without building a `rclpy.time.Time` per message."""
        if self.use_sim_time:
            return self.get_clock().now().nanoseconds
        if self.sim_now_ns >= 0:
            return self.sim_now_ns
        if self.clock_from or topics.CLOCK in self.topics:
            return 0  # a recorder of sim time before the first stamp: never a wall time
        return time.time_ns()  # ROS time without an override is the system time

    def flush(self) -> int:
        """Write the messages received since the last flush, topic by topic (`time_topic`
        first: the others' receive time is its latest stamp); return how many. Once the file
        system refused a write (`full`), nothing more is written."""
        count = 0
        for topic in sorted(self.pending, key=lambda t: t != self.time_topic):
            pending = self.pending[topic]
            if pending and self.full is None:
                batch = pending.copy()
                del pending[:]  # the subscription keeps appending to this list
                try:
                    self.batch_writers[topic](batch)
                except RecordingFullError as exc:  # caught here: no traceback from the executor
                    self.full = exc
                    self.request_stop('recording full')
                    return count
                count += len(batch)
                self.largest_batch = max(self.largest_batch, len(batch))
            elif pending:
                del pending[:]
        if count:
            self.last_receive = time.monotonic()
        return count

    def _reset_callback(self, msg: Clock) -> None:
        """The sim clock was reset: later stamps restart at 0, the log time continues."""
        self.flush()  # what came before the marker belongs to the episode before it
        if self.full is not None:
            return
        self.log_offset_ns += codecs.clock_from_msg(msg)
        self.reset_offsets.append(self.log_offset_ns)
        self.clock_written_ns = -1
        self.latest_stamp.clear()
        self.progress_ns = self.published_progress_ns = -1
        self.writer.register(self.reset_topic, topics.CLOCK_TYPE, ucm_qos.BARRIER_QOS)
        self.writer.write(self.reset_topic, msg, self.log_offset_ns)
        self.get_logger().info(
            f'sim reset: stamps restart at 0, log time continues at {self.log_offset_ns} ns'
        )

    def _drop_foreign(self, topic: str, got: str) -> None:
        """A message of another run (docs/messages.md, "Run id"; `got`: the run id it carries,
        as `run_id_check` describes it): counted, never written."""
        self.foreign[topic] = self.foreign.get(topic, 0) + 1
        if self.foreign[topic] == 1:
            self.get_logger().warning(
                f'{topic}: dropping messages of another run ({got}, this run {self.run_id!r})'
            )

    def _publish_progress(self) -> None:
        """Wall timer: publish the lowest latest stamp of the progress topics (and, when one
        moved or `topics.LATEST_HEARTBEAT` after the last, each one's), and let this
        node's clock follow the sim time of the stamps (here, not per message). The
        messages received since the last report are written first (`flush`): the progress
        covers only what is in the file."""
        self.flush()
        if not self.use_sim_time and self.sim_now_ns != self.followed_ns:
            self.followed_ns = self.sim_now_ns
            follow_sim_time(self, self.sim_now_ns)
        latest = self.latest_stamp
        if latest and len(latest) >= len(self.progress_topics):
            self.progress_ns = min(latest.values())
        if self.progress_ns > self.published_progress_ns:
            self.published_progress_ns = self.progress_ns
            self.progress_pub.publish(codecs.clock_msg(self.progress_ns))
        report = {t: latest.get(t, -1) for t in self.progress_topics}
        stamps, now = tuple(report.values()), time.monotonic()
        if stamps != self.latest_sent or now - self.latest_sent_at >= topics.LATEST_HEARTBEAT:
            self.latest_sent, self.latest_sent_at = stamps, now
            self.latest_pub.publish(codecs.latest_msg(len(self.reset_offsets), report))

    def _discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self.subscriptions_by_topic or topic in _IGNORED_TOPICS:
                continue
            if self.clock_from and topic == topics.CLOCK:
                continue
            if self.topics and topic not in self.topics:
                continue
            if not types:
                continue
            type_name = topics.type_for_topic(topic) or types[0]
            qos = ucm_qos.qos_for_topic(topic)
            if qos is None:
                qos = adapted_qos(
                    [info.qos_profile for info in self.get_publishers_info_by_topic(topic)]
                )
            try:
                self._subscribe(topic, type_name, qos)
            except ValueError as exc:
                self.get_logger().warning(f'not recording {topic}: {exc}')
                self.subscriptions_by_topic[topic] = None

    # -- stopping ------------------------------------------------------------------------
    def request_stop(self, reason: str) -> None:
        if self.stop_reason is None:
            self.stop_reason = reason

    def _stop_callback(self, request, response):
        self.request_stop('service')
        response.success = True
        response.message = json.dumps(self.writer.counts)
        return response

    def finish(self) -> dict[str, int]:
        """Write what is pending, destroy the subscriptions, write the decimation and count
        metadata, close. Raises the `RecordingFullError` that ended the recording, if any."""
        self.flush()
        if self.full is not None:
            raise self.full
        for sub in self.subscriptions_by_topic.values():
            if sub is not None:
                self.destroy_subscription(sub)
        self.subscriptions_by_topic.clear()
        for topic in list(self.unregistered):  # no message came: the channel still exists
            self._register(topic)
        written = self.writer.counts
        if self.decimators:
            self.writer.add_metadata(
                'ucm_decimation',
                {
                    topic: json.dumps(
                        {
                            'period_s': d.period_ns / _NS,
                            'period_ns': d.period_ns,
                            'kept': d.kept,
                            'dropped': d.dropped,
                            'rule': 'first message of each floor(header.stamp / period) bucket',
                        }
                    )
                    for topic, d in self.decimators.items()
                },
            )
        self.writer.add_metadata(
            'ucm_recorder_counts',
            {
                'received': json.dumps(self.received),
                'written': json.dumps(written),
                'foreign': json.dumps(self.foreign),
                'resets': json.dumps(self.reset_offsets),
                'largest_batch': str(self.largest_batch),
                'stop_reason': self.stop_reason or 'shutdown',
            },
        )
        self.writer.close()
        return written

    def destroy_node(self) -> None:
        if self.live is not None:  # after `finish`: the viewers get every message written
            self.live.close()
        super().destroy_node()


def spin_until_stopped(node: Recorder, executor) -> None:
    """Spin until a stop is requested, then drain until `drain_timeout` of silence.

    The executor runs in slices of 0.1 s (``spin_until_future_complete`` on a future that
    never completes) instead of one ``spin_once`` per message: the EventsExecutor then runs
    every callback of a slice without returning to this loop (docs/ros_graph.md, "Recorder
    throughput"); a stop request is seen within one slice. Unlike its ``spin()``, this does
    deliver messages from other processes in this rclpy (7.1.6).
    """
    while node.stop_reason is None and rclpy.ok():
        spin_slice(executor, 0.1)
    if node.full is not None:  # nothing more can be written: no drain
        return
    started = time.monotonic()
    node.last_receive = max(node.last_receive, started)
    while rclpy.ok():
        now = time.monotonic()
        if now - node.last_receive > node.drain_timeout or now - started > _MAX_DRAIN_S:
            break
        spin_slice(executor, 0.02)


def main(args: list[str] | None = None) -> int:
    use_ucm_dds_profile()  # before the participant exists (ucm_nodes.dds: why)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    code = 0
    try:
        node = Recorder()
    except (ValueError, OSError) as exc:
        print(f'ucm_recorder: {exc}', file=sys.stderr)
        rclpy.try_shutdown()
        return 2

    def on_signal(signum, frame):
        node.request_stop(signal.Signals(signum).name)

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    print('ucm_node ready', flush=True)  # ucm_nodes.main.READY_LINE: the launcher waits for it
    from ucm_nodes.executors import make_executor

    executor = make_executor()
    executor.add_node(node)
    try:
        spin_until_stopped(node, executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        node.request_stop('shutdown')
    finally:
        try:
            written = node.finish()
            total = sum(written.values())
            per_topic = ', '.join(f'{t}: {n}' for t, n in written.items())
            # a launcher's staging file: the launcher names the file the run ends up in
            staged = output_path.is_recording_path(node.writer.path, node.run_id)
            where = '' if staged else f' to {node.writer.path}'
            print(
                f'ucm_recorder: wrote {total} messages{where} '
                f'({per_topic}); stop: {node.stop_reason}',
                flush=True,
            )
        except RecordingFullError as exc:
            print(f'{FAILED}{exc.describe()}', file=sys.stderr, flush=True)
            code = 1
        except Exception as exc:  # report, never a traceback; the .part file stays
            print(f'ucm_recorder: could not finalise {node.writer.path}: {exc}', file=sys.stderr)
            code = 1
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == '__main__':
    run_main(main)

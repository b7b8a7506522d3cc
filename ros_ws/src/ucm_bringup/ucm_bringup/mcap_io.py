"""Run recordings: a streaming rosbag2-compatible MCAP writer and a reader.

File layout (docs/messages.md, "MCAP layout"): header profile ``ros2``; one schema per
message type, encoding ``ros2msg`` with the complete definition (`ucm_msgs_py.schemas`);
one channel per topic, message encoding ``cdr``, channel metadata ``offered_qos_profiles``
(rosbag2 YAML) and ``topic_type_hash`` (RIHS01); messages in zstd (or lz4) chunks of
`chunk_size` bytes, with message, chunk and metadata indexes; metadata records of our own
(``ucm_run``, ``ucm_scenario``, ``ucm_decimation``, ...) and, at close, the ``rosbag2`` record
with ``serialized_metadata`` as rosbag2 (Jazzy, version 9) writes it.

Crash safety: the writer streams into ``<path>.part`` and renames it to ``<path>`` only after
the summary and footer are written, so ``<path>`` is never a half-written file. `close` runs
on normal exit of a ``with`` block, on any exception through it, at interpreter exit
(atexit), and on SIGINT/SIGTERM after `finalise_on_signals`; messages buffered in the open
chunk are flushed by it, so the file holds everything written before the interruption.
Memory stays flat: only the open chunk (<= `chunk_size`) and one index entry per chunk are
kept.
"""

from __future__ import annotations

import atexit
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
import os
from pathlib import Path
import signal
import threading
from typing import Any

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message, serialize_message
import yaml

from ucm_msgs_py import qos as ucm_qos
from ucm_msgs_py import schemas

_COMPRESSION = {
    'zstd': CompressionType.ZSTD,
    'lz4': CompressionType.LZ4,
    'none': CompressionType.NONE,
}
_LIBRARY = 'ucm_bringup.mcap_io'

# QoS recorded for a topic that follows no ucm convention and whose offer is unknown:
# rclpy's default (reliable, keep_last 10, volatile).
DEFAULT_QOS = QoSProfile(depth=10)


class RunInterrupted(SystemExit):
    """Raised in the main thread by `finalise_on_signals` handlers; exit code 128 + signum."""

    def __init__(self, signum: int):
        super().__init__(128 + signum)
        self.signum = signum


def _metadata_strings(name: str, data: Mapping[str, Any]) -> dict[str, str]:
    if not isinstance(name, str) or not name:
        raise ValueError(f'metadata `name` must be a non-empty string, got {name!r}')
    if not isinstance(data, Mapping):
        raise ValueError(f'metadata `{name}` must be a mapping str -> str')
    out = {}
    for key, value in data.items():
        if not isinstance(key, str):
            raise ValueError(f'metadata `{name}` keys must be strings, got {key!r}')
        if isinstance(value, str):
            out[key] = value
        elif isinstance(value, bool | int | float):
            out[key] = str(value)  # str(float) is the shortest exact repr
        else:
            raise ValueError(
                f'metadata `{name}.{key}` must be str, int, float or bool, '
                f'got {type(value).__name__}'
            )
    return out


@dataclass
class _Channel:
    id: int
    type_name: str
    qos_yaml: str
    type_hash: str
    count: int = 0


class RunWriter:
    """Streaming writer of one run's rosbag2-compatible MCAP file.

    Parameters
    ----------
    path : str or Path
        Final file name; data go to ``path + '.part'`` until `close` renames it.
    metadata : mapping name -> mapping str -> str, optional
        Metadata records written right away (scenario YAML, seed, command line, ...).
    compression : {'zstd', 'lz4', 'none'}
        Chunk compression.
    chunk_size : int
        Uncompressed chunk size [bytes]; bounds the writer's memory.

    Examples
    --------
    >>> with RunWriter('run.mcap', {'ucm_run': {'seed': '3'}}) as w:  # doctest: +SKIP
    ...     w.write('/clock', codecs.clock_msg(t_ns), t_ns)
    """

    def __init__(
        self,
        path: str | os.PathLike,
        metadata: Mapping[str, Mapping[str, Any]] | None = None,
        *,
        compression: str = 'zstd',
        chunk_size: int = 1 << 20,
    ):
        if compression not in _COMPRESSION:
            raise ValueError(f'`compression` must be one of {sorted(_COMPRESSION)}')
        if int(chunk_size) < 1024:
            raise ValueError(f'`chunk_size` must be >= 1024 bytes, got {chunk_size}')
        # Validate the metadata before a file exists, so bad input leaves nothing behind.
        records = {name: _metadata_strings(name, data) for name, data in (metadata or {}).items()}
        self.path = Path(path)
        if self.path.is_dir():
            raise ValueError(f'`path` {self.path} is a directory')
        self.part_path = self.path.with_name(self.path.name + '.part')
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._stream = open(self.part_path, 'wb')  # noqa: SIM115 (closed in close())
        self._writer = Writer(
            self._stream, chunk_size=int(chunk_size), compression=_COMPRESSION[compression]
        )
        self._writer.start(profile='ros2', library=_LIBRARY)
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, _Channel] = {}
        self._start_ns: int | None = None
        self._end_ns = 0
        self._count = 0
        self._closed = False
        self._lock = threading.RLock()
        self._busy = False
        self._pending_signal: int | None = None
        self._old_handlers: dict[int, Any] = {}
        atexit.register(self.close)
        for name, data in records.items():
            self.add_metadata(name, data)

    # -- registration -------------------------------------------------------------------
    def register(
        self,
        topic: str,
        type_name: str,
        qos: QoSProfile | list[QoSProfile] | None = None,
    ) -> int:
        """Create the channel of `topic` (idempotent) and return its id.

        `qos` is what the publishers offered (recorded as ``offered_qos_profiles``); default:
        the ucm convention for the topic (`ucm_msgs_py.qos.qos_for_topic`), else rclpy's
        default profile.
        """
        with self._lock:
            channel = self._channels.get(topic)
            if channel is not None:
                if channel.type_name != schemas.full_type_name(type_name):
                    raise ValueError(
                        f'`type_name` {type_name} for {topic}: already recorded as '
                        f'{channel.type_name}'
                    )
                return channel.id
            self._check_open()
            full = schemas.full_type_name(type_name)
            if full not in self._schemas:
                text = schemas.schema_text(full).encode()
                self._schemas[full] = self._writer.register_schema(full, 'ros2msg', text)
            if qos is None:
                qos = ucm_qos.qos_for_topic(topic) or DEFAULT_QOS
            qos_yaml = ucm_qos.rosbag2_qos_yaml(qos)
            type_hash = schemas.type_hash(full)
            channel_id = self._writer.register_channel(
                topic,
                'cdr',
                self._schemas[full],
                {'offered_qos_profiles': qos_yaml, 'topic_type_hash': type_hash},
            )
            self._channels[topic] = _Channel(channel_id, full, qos_yaml, type_hash)
            return channel_id

    # -- messages -------------------------------------------------------------------------
    def write(
        self,
        topic: str,
        msg: Any,
        log_time_ns: int,
        publish_time_ns: int | None = None,
    ) -> None:
        """Serialize `msg` (CDR) and append it to `topic` at `log_time_ns` [ns]."""
        self.write_serialized(
            topic, schemas.type_name_of(msg), serialize_message(msg), log_time_ns, publish_time_ns
        )

    def write_serialized(
        self,
        topic: str,
        type_name: str,
        data: bytes,
        log_time_ns: int,
        publish_time_ns: int | None = None,
        sequence: int = 0,
    ) -> None:
        """Append already-serialized CDR `data` of type `type_name` to `topic`.

        Parameters
        ----------
        log_time_ns : int
            Receive (or simulation) time [ns]; readers order messages by it.
        publish_time_ns : int, optional
            Send time [ns]; default `log_time_ns`.
        sequence : int
            Publisher sequence number if known (0 = unknown).
        """
        channel = self._channels.get(topic)
        if channel is None:
            self.register(topic, type_name)
            channel = self._channels[topic]
        log_ns = int(log_time_ns)
        if log_ns < 0:
            raise ValueError(f'`log_time_ns` must be >= 0, got {log_time_ns}')
        pub_ns = log_ns if publish_time_ns is None else int(publish_time_ns)
        with self._lock:
            self._check_open()
            self._busy = True
            try:
                self._writer.add_message(channel.id, log_ns, data, pub_ns, sequence)
            finally:
                self._busy = False
            channel.count += 1
            self._count += 1
            if self._start_ns is None or log_ns < self._start_ns:
                self._start_ns = log_ns
            self._end_ns = max(self._end_ns, log_ns)
        if self._pending_signal is not None:
            self._raise_pending()

    def add_metadata(self, name: str, data: Mapping[str, Any]) -> None:
        """Write a metadata record `name` with string values (numbers are converted)."""
        record = _metadata_strings(name, data)
        with self._lock:
            self._check_open()
            self._writer.add_metadata(name, record)

    # -- state ----------------------------------------------------------------------------
    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic so far."""
        return {topic: ch.count for topic, ch in self._channels.items()}

    @property
    def message_count(self) -> int:
        return self._count

    @property
    def closed(self) -> bool:
        return self._closed

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f'RunWriter for {self.path} is closed')

    def rosbag2_metadata(self) -> str:
        """The ``serialized_metadata`` YAML of the ``rosbag2`` record (BagMetadata, v9)."""
        start = self._start_ns or 0
        duration = max(0, self._end_ns - start)
        topics = []
        for topic, ch in self._channels.items():
            topics.append(
                {
                    'topic_metadata': {
                        'name': topic,
                        'type': ch.type_name,
                        'serialization_format': 'cdr',
                        'offered_qos_profiles': yaml.safe_load(ch.qos_yaml) or [],
                        'type_description_hash': ch.type_hash,
                    },
                    'message_count': ch.count,
                }
            )
        bag = {
            'version': 9,
            'storage_identifier': 'mcap',
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': self._count,
            'topics_with_message_count': topics,
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [self.path.name],
            'files': [
                {
                    'path': self.path.name,
                    'starting_time': {'nanoseconds_since_epoch': start},
                    'duration': {'nanoseconds': duration},
                    'message_count': self._count,
                }
            ],
            'custom_data': {},
            'ros_distro': 'jazzy',
        }
        return yaml.safe_dump(bag, sort_keys=False, default_flow_style=False)

    def close(self) -> None:
        """Finalise the file (rosbag2 record, indexes, footer), fsync, rename to `path`.

        Idempotent. If finalising fails, ``<path>.part`` is left and `path` is untouched.
        """
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._busy = True  # a signal now is deferred until the file is complete
            atexit.unregister(self.close)
            self._writer.add_metadata('rosbag2', {'serialized_metadata': self.rosbag2_metadata()})
            self._writer.finish()
            self._stream.flush()
            os.fsync(self._stream.fileno())
            self._stream.close()
            os.replace(self.part_path, self.path)
            self._busy = False
            self._restore_signals()
        if self._pending_signal is not None:
            self._raise_pending()

    def __enter__(self) -> RunWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        # Finalise on success and on any exception: an interrupted run keeps its data.
        self.close()

    # -- signals --------------------------------------------------------------------------
    def finalise_on_signals(self, signums=(signal.SIGINT, signal.SIGTERM)) -> None:
        """Turn `signums` into `RunInterrupted` in the main thread, after any write in
        progress, so that the ``with`` block (or atexit) finalises the file.

        Call from the main thread. The previous handlers are restored by `close`.
        """

        def handler(signum, frame):
            self._pending_signal = signum
            if not self._busy:
                self._raise_pending()

        for signum in signums:
            self._old_handlers[signum] = signal.signal(signum, handler)

    def _raise_pending(self) -> None:
        signum, self._pending_signal = self._pending_signal, None
        raise RunInterrupted(signum)

    def _restore_signals(self) -> None:
        if threading.current_thread() is not threading.main_thread():
            return
        for signum, old in self._old_handlers.items():
            signal.signal(signum, old)
        self._old_handlers.clear()


# -- reading ------------------------------------------------------------------------------
@dataclass
class ChannelInfo:
    """What a recording says about one topic."""

    topic: str
    type_name: str
    metadata: dict[str, str]
    count: int = 0


@dataclass
class RunData:
    """A recording read into memory.

    topics : topic -> list of (log_time_ns, message), in log-time order.
    metadata : record name -> {key: value}.
    channels : topic -> ChannelInfo.
    """

    topics: dict[str, list[tuple[int, Any]]]
    metadata: dict[str, dict[str, str]]
    channels: dict[str, ChannelInfo] = field(default_factory=dict)


def iter_raw(
    path: str | os.PathLike, topics: list[str] | None = None
) -> Iterator[tuple[str, str, int, int, bytes]]:
    """Stream ``(topic, type_name, log_ns, publish_ns, cdr_bytes)`` in log-time order."""
    with open(path, 'rb') as stream:
        reader = make_reader(stream)
        for schema, channel, message in reader.iter_messages(topics=topics, log_time_order=True):
            yield channel.topic, schema.name, message.log_time, message.publish_time, message.data


def read_metadata(path: str | os.PathLike) -> dict[str, dict[str, str]]:
    """Return the metadata records of a recording (name -> dict)."""
    with open(path, 'rb') as stream:
        return {m.name: dict(m.metadata) for m in make_reader(stream).iter_metadata()}


def read_channels(path: str | os.PathLike) -> dict[str, ChannelInfo]:
    """Return topic -> ChannelInfo from the summary of a recording."""
    with open(path, 'rb') as stream:
        summary = make_reader(stream).get_summary()
    if summary is None:
        raise ValueError(f'`path` {path}: MCAP file has no summary (not finalised)')
    counts = summary.statistics.channel_message_counts if summary.statistics else {}
    out = {}
    for cid, ch in summary.channels.items():
        out[ch.topic] = ChannelInfo(
            ch.topic, summary.schemas[ch.schema_id].name, dict(ch.metadata), counts.get(cid, 0)
        )
    return out


def read_run(path: str | os.PathLike, topics: list[str] | None = None) -> RunData:
    """Read a recording, deserializing every message with ``rclpy.serialization``.

    Message classes come from the schema names by import (``sensor_msgs/msg/JointState`` ->
    ``sensor_msgs.msg.JointState``).
    """
    data: dict[str, list[tuple[int, Any]]] = {}
    for topic, type_name, log_ns, _pub_ns, raw in iter_raw(path, topics):
        cls = schemas.message_class(type_name)
        data.setdefault(topic, []).append((log_ns, deserialize_message(raw, cls)))
    return RunData(topics=data, metadata=read_metadata(path), channels=read_channels(path))

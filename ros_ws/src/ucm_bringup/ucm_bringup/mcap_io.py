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

from array import array
import atexit
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
import os
from pathlib import Path
import signal
import struct
import threading
from typing import Any
import zlib

from mcap import records as mcap_records
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.reader import make_reader
import numpy as np
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message, serialize_message
import yaml

from ucm_msgs_py import qos as ucm_qos
from ucm_msgs_py import schemas

_COMPRESSION = ('zstd', 'lz4', 'none')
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


# -- the MCAP stream ------------------------------------------------------------------------
_MAGIC = b'\x89MCAP0\r\n'
_OP_MESSAGE, _OP_CHUNK, _OP_MESSAGE_INDEX = 0x05, 0x06, 0x07
# Message record header: opcode, record length, channel id, sequence, log time, publish time.
_MSG_HEADER = struct.Struct('<BQHIQQ')
_MSG_HEADER_SIZE = _MSG_HEADER.size  # 31
_MSG_HEADER_DTYPE = np.dtype(
    [('op', 'u1'), ('length', '<u8'), ('channel', '<u2'), ('sequence', '<u4'),
     ('log', '<u8'), ('publish', '<u8')]
)  # fmt: skip
_U64_MAX = 2**64 - 1


class _ChunkedMcap:
    """The MCAP records of one file, written by us for speed; the records that are not
    messages are built with `mcap.records` (the same bytes `mcap.writer.Writer` writes).

    Layout as `mcap.writer.Writer` (ALL indexes, repeated schemas and channels, statistics,
    summary offsets, chunk CRCs): schema and channel records go into the open chunk,
    metadata records between chunks, a chunk is closed when its records exceed
    `chunk_size`, and each chunk is followed by one message index per channel. Messages are
    appended to the open chunk as raw record bytes (one ``struct.pack`` per message, or one
    numpy array per batch) and their index entries to ``array('Q')`` columns.
    """

    def __init__(self, stream, chunk_size: int, compression: str, level: int | None) -> None:
        self.stream = stream
        self.chunk_size = chunk_size
        self.compression = '' if compression == 'none' else compression
        if compression == 'zstd':
            import zstandard

            self._compress = zstandard.ZstdCompressor(level=3 if level is None else level).compress
        elif compression == 'lz4':
            import lz4.frame

            def lz4_compress(data, _level=0 if level is None else level):
                return lz4.frame.compress(data, compression_level=_level)

            self._compress = lz4_compress
        else:
            self._compress = bytes
        self.pos = 0
        self.chunk: list = []  # the open chunk's records, joined when it is closed
        self.chunk_len = 0
        self.chunk_messages = 0
        self.chunk_start = _U64_MAX
        self.chunk_end = 0
        self.index: dict[int, tuple[array, array]] = {}  # channel -> (log times, offsets)
        self.schemas: list[mcap_records.Schema] = []
        self.channels: list[mcap_records.Channel] = []
        self.channel_counts: dict[int, int] = {}
        self.chunk_indexes: list[mcap_records.ChunkIndex] = []
        self.metadata_indexes: list[mcap_records.MetadataIndex] = []
        self.message_count = 0
        self.start_time = _U64_MAX
        self.end_time = 0

    def _write(self, data) -> None:
        self.stream.write(data)
        self.pos += len(data)

    def _record_bytes(self, record) -> bytes:
        builder = RecordBuilder()
        record.write(builder)
        return builder.end()

    def _append(self, data: bytes) -> None:
        self.chunk.append(data)
        self.chunk_len += len(data)

    def start(self, profile: str, library: str) -> None:
        self._write(_MAGIC)
        self._write(self._record_bytes(mcap_records.Header(profile=profile, library=library)))

    def register_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema = mcap_records.Schema(
            id=len(self.schemas) + 1, data=data, encoding=encoding, name=name
        )
        self.schemas.append(schema)
        self._append(self._record_bytes(schema))
        return schema.id

    def register_channel(self, topic: str, encoding: str, schema_id: int, metadata) -> int:
        channel = mcap_records.Channel(
            id=len(self.channels) + 1,
            topic=topic,
            message_encoding=encoding,
            metadata=metadata,
            schema_id=schema_id,
        )
        self.channels.append(channel)
        self.channel_counts[channel.id] = 0
        self._append(self._record_bytes(channel))
        return channel.id

    def add_message(self, channel_id: int, log: int, data, publish: int, sequence: int) -> None:
        if type(data) is not bytes:
            data = bytes(data)  # the caller may reuse a mutable buffer
        offset = self.chunk_len
        self.chunk.append(
            _MSG_HEADER.pack(_OP_MESSAGE, 22 + len(data), channel_id, sequence, log, publish)
        )
        self.chunk.append(data)
        self.chunk_len = offset + _MSG_HEADER_SIZE + len(data)
        index = self.index.get(channel_id)
        if index is None:
            index = self.index[channel_id] = (array('Q'), array('Q'))
        index[0].append(log)
        index[1].append(offset)
        if log < self.chunk_start:
            self.chunk_start = log
        if log > self.chunk_end:
            self.chunk_end = log
        self.chunk_messages += 1
        self.channel_counts[channel_id] += 1
        if self.chunk_len > self.chunk_size:
            self.finish_chunk()

    def add_records(self, records: np.ndarray, parts, log: np.ndarray) -> None:
        """Append ticks of message records: `records` (K, T) uint8, row i = the records of
        tick i; `parts` = [(channel_id, column of the record in a row)]; `log` (K,) uint64."""
        k_total, width = records.shape
        i = 0
        while i < k_total:
            room = self.chunk_size - self.chunk_len
            n = min(k_total - i, max(1, room // width + 1))
            base = self.chunk_len
            self._append(records[i : i + n].tobytes())
            ticks = log[i : i + n]
            rows = base + width * np.arange(n, dtype=np.uint64)
            for channel_id, column in parts:
                index = self.index.get(channel_id)
                if index is None:
                    index = self.index[channel_id] = (array('Q'), array('Q'))
                index[0].frombytes(ticks.tobytes())
                index[1].frombytes((rows + np.uint64(column)).tobytes())
                self.channel_counts[channel_id] += n
            self.chunk_start = min(self.chunk_start, int(ticks.min()))
            self.chunk_end = max(self.chunk_end, int(ticks.max()))
            self.chunk_messages += n * len(parts)
            i += n
            if self.chunk_len > self.chunk_size:
                self.finish_chunk()

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        offset = self.pos
        record = self._record_bytes(mcap_records.Metadata(name=name, metadata=data))
        self._write(record)
        self.metadata_indexes.append(mcap_records.MetadataIndex(offset, len(record), name))

    def finish_chunk(self) -> None:
        if self.chunk_messages == 0:
            return
        data = b''.join(self.chunk)
        compressed = self._compress(data)
        name = self.compression.encode()
        body = 8 + 8 + 8 + 4 + 4 + len(name) + 8 + len(compressed)
        start = self.pos
        self._write(
            struct.pack('<BQQQQI', _OP_CHUNK, body, self.chunk_start, self.chunk_end, len(data),
                        zlib.crc32(data))
            + struct.pack('<I', len(name)) + name + struct.pack('<Q', len(compressed))
        )  # fmt: skip
        self._write(compressed)
        chunk_length = self.pos - start
        index_start = self.pos
        offsets = {}
        for channel_id, (logs, positions) in self.index.items():
            pairs = np.empty((len(logs), 2), '<u8')
            pairs[:, 0] = np.frombuffer(logs, np.uint64)
            pairs[:, 1] = np.frombuffer(positions, np.uint64)
            if len(logs) > 1 and (np.diff(pairs[:, 1].astype(np.int64)) < 0).any():
                pairs = pairs[np.argsort(pairs[:, 1], kind='stable')]
            offsets[channel_id] = self.pos
            self._write(
                struct.pack('<BQHI', _OP_MESSAGE_INDEX, 6 + pairs.nbytes, channel_id, pairs.nbytes)
            )
            self._write(pairs.tobytes())
        self.chunk_indexes.append(
            mcap_records.ChunkIndex(
                message_start_time=self.chunk_start,
                message_end_time=self.chunk_end,
                chunk_start_offset=start,
                chunk_length=chunk_length,
                message_index_offsets=offsets,
                message_index_length=self.pos - index_start,
                compression=self.compression,
                compressed_size=len(compressed),
                uncompressed_size=len(data),
            )
        )
        self.message_count += self.chunk_messages
        self.start_time = min(self.start_time, self.chunk_start)
        self.end_time = max(self.end_time, self.chunk_end)
        self.chunk = []
        self.chunk_len = 0
        self.chunk_messages = 0
        self.chunk_start, self.chunk_end = _U64_MAX, 0
        self.index = {}

    def finish(self) -> None:
        """Close the open chunk, write DataEnd, the summary, the footer and the magic."""
        self.finish_chunk()
        self._write(self._record_bytes(mcap_records.DataEnd(0)))
        summary_start = self.pos
        builder = RecordBuilder()
        offsets = []

        def group(opcode, records) -> None:
            begin = builder.count
            for record in records:
                record.write(builder)
            offsets.append(
                mcap_records.SummaryOffset(opcode, summary_start + begin, builder.count - begin)
            )

        statistics = mcap_records.Statistics(
            attachment_count=0,
            channel_count=len(self.channels),
            channel_message_counts=dict(self.channel_counts),
            chunk_count=len(self.chunk_indexes),
            message_count=self.message_count,
            message_end_time=self.end_time if self.message_count else 0,
            message_start_time=self.start_time if self.message_count else 0,
            metadata_count=len(self.metadata_indexes),
            schema_count=len(self.schemas),
        )
        group(Opcode.SCHEMA, self.schemas)
        group(Opcode.CHANNEL, self.channels)
        group(Opcode.STATISTICS, [statistics])
        group(Opcode.CHUNK_INDEX, self.chunk_indexes)
        group(Opcode.ATTACHMENT_INDEX, [])
        group(Opcode.METADATA_INDEX, self.metadata_indexes)
        offset_start = summary_start + builder.count
        for offset in offsets:
            offset.write(builder)
        summary = builder.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(struct.pack('<BQQQ', Opcode.FOOTER, 20, summary_start, offset_start), crc)
        self._write(summary)
        self._write(self._record_bytes(mcap_records.Footer(summary_start, offset_start, crc)))
        self._write(_MAGIC)


def _check_time(value, what: str) -> int:
    out = int(value)
    if out != value or not 0 <= out <= _U64_MAX:
        raise ValueError(f'`{what}` must be an integer number of ns >= 0, got {value!r}')
    return out


def _check_times(values, what: str) -> np.ndarray:
    arr = np.asarray(values)
    if arr.ndim != 1 or (arr.size and arr.dtype.kind not in 'iu'):
        raise ValueError(f'`{what}` must be a 1-D integer array [ns], got {arr.dtype} {arr.shape}')
    arr = arr.astype(np.int64)
    if arr.size and arr.min() < 0:
        raise ValueError(f'`{what}` must be >= 0')
    return arr


@dataclass
class _Channel:
    id: int
    type_name: str
    qos_yaml: str
    type_hash: str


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
    compression_level : int, optional
        zstd level (default 1: on float64 states it compresses as well as level 3 at twice
        the speed) or lz4 level (default 0).

    Three ways in, from the most convenient to the fastest (docs/messages.md, "Fast CDR
    encoding and streaming reads"): `write` (an rclpy message), `write_serialized` /
    `write_raw` (CDR bytes, e.g. from `ucm_msgs_py.cdr` encoders; `write_raw` takes the
    channel id from `register` and costs about 1 us), and `write_ticks` / `write_batch`
    (many messages as numpy rows, written as one block: about 0.1 us per message).

    Examples
    --------
    >>> with RunWriter('run.mcap', {'ucm_run': {'seed': '3'}}) as w:  # doctest: +SKIP
    ...     w.write('/clock', codecs.clock_msg(t_ns), t_ns)
    ...     state = w.register('/lattice/state', 'sensor_msgs/msg/JointState')
    ...     w.write_raw(state, encoder.encode(t_ns, q, v, u), t_ns)
    """

    def __init__(
        self,
        path: str | os.PathLike,
        metadata: Mapping[str, Mapping[str, Any]] | None = None,
        *,
        compression: str = 'zstd',
        chunk_size: int = 1 << 20,
        compression_level: int | None = None,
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
        if compression == 'zstd' and compression_level is None:
            compression_level = 1
        self._mcap = _ChunkedMcap(self._stream, int(chunk_size), compression, compression_level)
        self._mcap.start(profile='ros2', library=_LIBRARY)
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, _Channel] = {}
        self._channel_ids: set[int] = set()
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
                self._schemas[full] = self._mcap.register_schema(full, 'ros2msg', text)
            if qos is None:
                qos = ucm_qos.qos_for_topic(topic) or DEFAULT_QOS
            qos_yaml = ucm_qos.rosbag2_qos_yaml(qos)
            type_hash = schemas.type_hash(full)
            channel_id = self._mcap.register_channel(
                topic,
                'cdr',
                self._schemas[full],
                {'offered_qos_profiles': qos_yaml, 'topic_type_hash': type_hash},
            )
            self._channels[topic] = _Channel(channel_id, full, qos_yaml, type_hash)
            self._channel_ids.add(channel_id)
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
        self.write_raw(channel.id, data, log_time_ns, publish_time_ns, sequence)

    def write_raw(
        self,
        channel_id: int,
        data: bytes,
        log_time_ns: int,
        publish_time_ns: int | None = None,
        sequence: int = 0,
    ) -> None:
        """Append CDR `data` to the channel `channel_id` (from `register`): the fast path.

        Parameters as `write_serialized`; `data` is any bytes-like object.
        """
        if type(log_time_ns) is not int or not 0 <= log_time_ns <= _U64_MAX:
            log_time_ns = _check_time(log_time_ns, 'log_time_ns')
        publish = log_time_ns if publish_time_ns is None else publish_time_ns
        if type(publish) is not int or not 0 <= publish <= _U64_MAX:
            publish = _check_time(publish, 'publish_time_ns')
        with self._lock:
            if self._closed or channel_id not in self._channel_ids:
                self._check_channel(channel_id)
            self._busy = True
            try:
                self._mcap.add_message(channel_id, log_time_ns, data, publish, sequence)
            finally:
                self._busy = False
        if self._pending_signal is not None:
            self._raise_pending()

    def write_ticks(
        self,
        log_times_ns,
        parts: Sequence[tuple[int, np.ndarray]],
        publish_times_ns=None,
    ) -> None:
        """Append K ticks of messages at once, interleaved tick by tick.

        The file holds, for tick i = 0 .. K-1, message i of each part in the order of
        `parts`: the same records as K rounds of `write_raw` over the parts.

        Parameters
        ----------
        log_times_ns : array_like of int, shape (K,)
            Log time of each tick [ns] (all messages of a tick share it).
        parts : sequence of (channel_id, rows)
            `rows`: uint8 array of shape (K, size), row i = the CDR message of tick i (e.g.
            `ucm_msgs_py.cdr.JointStateEncoder.encode_batch`); a channel may appear more
            than once (one part per wrench frame).
        publish_times_ns : array_like of int, shape (K,), optional
            Default: the log times.
        """
        log = _check_times(log_times_ns, 'log_times_ns')
        k = log.size
        publish = (
            log if publish_times_ns is None else _check_times(publish_times_ns, 'publish_times_ns')
        )
        if publish.shape != log.shape:
            raise ValueError(f'`publish_times_ns` must have shape ({k},), got {publish.shape}')
        checked = []
        for channel_id, rows in parts:
            rows = np.asarray(rows)
            if rows.dtype != np.uint8 or rows.ndim != 2 or rows.shape[0] != k:
                raise ValueError(
                    f'`parts` rows must be uint8 arrays of shape ({k}, size), got '
                    f'{rows.dtype} {rows.shape}'
                )
            checked.append((channel_id, rows))
        if k == 0 or not checked:
            return
        width = sum(_MSG_HEADER_SIZE + rows.shape[1] for _, rows in checked)
        records = np.empty((k, width), np.uint8)
        header = np.empty(k, _MSG_HEADER_DTYPE)
        header['op'] = _OP_MESSAGE
        header['sequence'] = 0
        header['log'] = log
        header['publish'] = publish
        columns = []
        col = 0
        for channel_id, rows in checked:
            header['length'] = 22 + rows.shape[1]
            header['channel'] = channel_id
            records[:, col : col + _MSG_HEADER_SIZE] = header.view(np.uint8).reshape(k, -1)
            records[:, col + _MSG_HEADER_SIZE : col + _MSG_HEADER_SIZE + rows.shape[1]] = rows
            columns.append((channel_id, col))
            col += _MSG_HEADER_SIZE + rows.shape[1]
        with self._lock:
            for channel_id, _ in checked:
                self._check_channel(channel_id)
            self._busy = True
            try:
                self._mcap.add_records(records, columns, log.astype(np.uint64))
            finally:
                self._busy = False
        if self._pending_signal is not None:
            self._raise_pending()

    def write_batch(
        self, channel_id: int, rows: np.ndarray, log_times_ns, publish_times_ns=None
    ) -> None:
        """Append K messages of one channel: `rows` (K, size) uint8, one message per row
        (`write_ticks` with one part)."""
        self.write_ticks(log_times_ns, [(channel_id, rows)], publish_times_ns)

    def _check_channel(self, channel_id: int) -> None:
        self._check_open()
        if channel_id not in self._channel_ids:
            raise ValueError(
                f'`channel_id` {channel_id} is not a registered channel '
                f'(ids: {sorted(self._channel_ids)}; use register(topic, type_name))'
            )

    def add_metadata(self, name: str, data: Mapping[str, Any]) -> None:
        """Write a metadata record `name` with string values (numbers are converted)."""
        record = _metadata_strings(name, data)
        with self._lock:
            self._check_open()
            self._mcap.add_metadata(name, record)

    # -- state ----------------------------------------------------------------------------
    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic so far."""
        counts = self._mcap.channel_counts
        return {topic: counts[ch.id] for topic, ch in self._channels.items()}

    @property
    def message_count(self) -> int:
        return self._mcap.message_count + self._mcap.chunk_messages

    @property
    def closed(self) -> bool:
        return self._closed

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f'RunWriter for {self.path} is closed')

    def rosbag2_metadata(self) -> str:
        """The ``serialized_metadata`` YAML of the ``rosbag2`` record (BagMetadata, v9)."""
        core = self._mcap
        first = min(core.start_time, core.chunk_start)
        start = 0 if first == _U64_MAX else first
        duration = max(0, max(core.end_time, core.chunk_end) - start)
        counts = core.channel_counts
        count = self.message_count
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
                    'message_count': counts[ch.id],
                }
            )
        bag = {
            'version': 9,
            'storage_identifier': 'mcap',
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': count,
            'topics_with_message_count': topics,
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [self.path.name],
            'files': [
                {
                    'path': self.path.name,
                    'starting_time': {'nanoseconds_since_epoch': start},
                    'duration': {'nanoseconds': duration},
                    'message_count': count,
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
            self._mcap.finish_chunk()  # the rosbag2 record follows the last chunk, as before
            self._mcap.add_metadata('rosbag2', {'serialized_metadata': self.rosbag2_metadata()})
            self._mcap.finish()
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

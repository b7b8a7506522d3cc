"""Run recordings: a streaming rosbag2-compatible MCAP writer.

File layout (docs/messages.md, "MCAP layout"): header profile ``ros2``; one schema per
message type, encoding ``ros2msg`` with the complete definition (`ucm_msgs_py.schemas`);
one channel per topic, message encoding ``cdr``, channel metadata ``offered_qos_profiles``
(rosbag2 YAML) and ``topic_type_hash`` (RIHS01); messages in zstd (or lz4) chunks of
`chunk_size` bytes, with message, chunk and metadata indexes; metadata records of our own
(``ucm_run``, ``ucm_scenario``, ``ucm_decimation``, ...) and, at close, the ``rosbag2`` record
with ``serialized_metadata`` as rosbag2 (Jazzy, version 9) writes it. Reading:
`ucm_bringup.mcap_reader`; salvaging a cut or damaged file: `ucm_bringup.mcap_recovery`.

Crash safety: the writer streams into ``<path>.part`` and renames it to ``<path>`` only after
the summary and footer are written, so ``<path>`` is never a half-written file. `close` runs
on normal exit of a ``with`` block, on any exception through it and at interpreter exit
(atexit); messages buffered in the open chunk are flushed by it, so the file holds
everything written before the interruption. Signals are the caller's: a handler that raises
must not do so while `RunWriter.writing` (a record would be cut in two;
`ucm_bringup.embedded.SignalGuard` waits for the write to end). A write the file system
refuses for want of room (no space left, the file size limit, a quota) stops the recording:
``<path>.part`` is cut back to its last complete record, so ``ucm recover`` salvages every
chunk before it, and `RecordingFullError` says how much it holds. Memory stays flat: only the
open chunk (<= `chunk_size`) and one index entry per chunk are kept.
"""

from __future__ import annotations

from array import array
import atexit
from collections import deque
from collections.abc import Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
import errno
import os
from pathlib import Path
import struct
import threading
from typing import TYPE_CHECKING, Any
import zlib

from mcap import records as mcap_records
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
import numpy as np
import yaml

from ucm_bringup.mcap_layout import (
    MAGIC,
    MESSAGE_HEADER,
    MESSAGE_HEADER_DTYPE,
    MESSAGE_HEADER_SIZE,
    OP_CHUNK,
    OP_MESSAGE,
    OP_MESSAGE_INDEX,
    U64_MAX,
)
from ucm_msgs_py import qos as ucm_qos
from ucm_msgs_py import schemas

if TYPE_CHECKING:
    from rclpy.qos import QoSProfile

    from ucm_bringup.live import LiveTee

_COMPRESSION = ('zstd', 'lz4', 'none')
# libyaml's loader and dumper when PyYAML has them: the same text, faster (the rosbag2
# record written at every close; docs/messages.md, "Numbers")
_YAML_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)
_YAML_DUMPER = getattr(yaml, 'CSafeDumper', yaml.SafeDumper)
_LIBRARY = 'ucm_bringup.mcap_writer'

# QoS recorded for a topic that follows no ucm convention and whose offer is unknown:
# rclpy's default (reliable, keep_last 10, volatile).
DEFAULT_QOS = ucm_qos.DEFAULT


#: errors of a write refused for want of room: the recording stops there (`RecordingFullError`)
FULL_ERRNOS = frozenset({errno.ENOSPC, errno.EFBIG, errno.EDQUOT})
#: how `RecordingFullError.describe` says that the file holds no message
NO_MESSAGE = 'no message recorded'


class RecordingFullError(OSError):
    """The file system refused a write of a recording for want of room (`FULL_ERRNOS`).

    The writer stopped: `part` ends at its last complete record (``ucm recover`` salvages
    it) and holds `size` bytes, messages of log times `first_ns` .. `last_ns` (None, None:
    no message).
    """

    def __init__(
        self, cause: OSError, part: Path, size: int, first_ns: int | None, last_ns: int | None
    ):
        super().__init__(cause.errno, cause.strerror, str(part))
        self.part, self.size, self.first_ns, self.last_ns = part, size, first_ns, last_ns

    def describe(self) -> str:
        """One line: what was refused, the file, how much it holds."""
        what = (self.strerror or 'write refused').lower()
        held = (
            NO_MESSAGE
            if self.first_ns is None
            else f'sim time t = {self.first_ns * 1e-9:.6g} .. {self.last_ns * 1e-9:.6g} s recorded'
        )
        return f'{what} writing {self.part} after {self.size / 1e6:.1f} MB ({held})'

    def __str__(self) -> str:
        return self.describe()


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


#: closed chunks that may still be compressing while the next one fills (memory: one chunk)
CHUNKS_IN_FLIGHT = 1


class _ChunkedMcap:
    """The MCAP records of one file, written by us for speed; the records that are not
    messages are built with `mcap.records` (the same bytes `mcap.writer.Writer` writes).

    Layout as `mcap.writer.Writer` (ALL indexes, repeated schemas and channels, statistics,
    summary offsets, chunk and summary CRCs) plus the data section CRC of the DataEnd
    record (``enable_data_crcs``): every byte but the closing records is covered, so a reader
    can tell a damaged file from an intact one. Schema and channel records go into the open
    chunk, metadata records between chunks, a chunk is closed when its records exceed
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
        #: file offset after the last complete record (a chunk with its message indexes, a
        #: metadata record): where a refused write leaves the file readable
        self.complete = 0
        #: CRC-32 of every byte written before the DataEnd record (its ``data_section_crc``)
        self.data_crc = 0
        self.chunk: list = []  # the open chunk's records, joined when it is closed
        self.chunk_len = 0
        # per channel of the open chunk: (log times, offsets); the chunk's message count and
        # time range are computed from them when it closes (less work per message)
        self.index: dict[int, tuple[array, array]] = {}
        self.schemas: list[mcap_records.Schema] = []
        self.channels: list[mcap_records.Channel] = []
        self.channel_counts: dict[int, int] = {}
        self.chunk_indexes: list[mcap_records.ChunkIndex] = []
        self.metadata_indexes: list[mcap_records.MetadataIndex] = []
        self.message_count = 0
        self.start_time = U64_MAX
        self.end_time = 0
        self._packer: ThreadPoolExecutor | None = None  # compresses closed chunks
        self._pending: deque = deque()  # closed chunks not yet written, oldest first

    def _write(self, data) -> None:
        # the stream is unbuffered: a short write (the file system filling up) is retried
        # here, so an error leaves no bytes in a buffer that a later close would flush
        view = memoryview(data).cast('B')
        while view:
            view = view[self.stream.write(view) :]
        self.pos += len(data)
        if self.data_crc is not None:
            self.data_crc = zlib.crc32(data, self.data_crc)

    def _record_bytes(self, record) -> bytes:
        builder = RecordBuilder()
        record.write(builder)
        return builder.end()

    def _append(self, data: bytes) -> None:
        self.chunk.append(data)
        self.chunk_len += len(data)

    def start(self, profile: str, library: str) -> None:
        self._write(MAGIC)
        self._write(self._record_bytes(mcap_records.Header(profile=profile, library=library)))
        self.complete = self.pos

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
            MESSAGE_HEADER.pack(OP_MESSAGE, 22 + len(data), channel_id, sequence, log, publish)
        )
        self.chunk.append(data)
        self.chunk_len = offset + MESSAGE_HEADER_SIZE + len(data)
        index = self.index.get(channel_id)
        if index is None:
            index = self.index[channel_id] = (array('Q'), array('Q'))
        index[0].append(log)
        index[1].append(offset)
        if self.chunk_len > self.chunk_size:
            self.finish_chunk()

    def add_records(
        self, records: np.ndarray, parts, log: np.ndarray, publish: np.ndarray, after=()
    ) -> None:
        """Append ticks of message records: `records` (K, T) uint8, row i = the records of
        tick i; `parts` = [(channel_id, column of the record in a row)]; `log`, `publish`
        (K,) uint64; `after` = [(row, channel_id, data)] by row: one more message right
        after the records of that row, stamped with its times. The open chunk keeps views
        of `records`: the caller must not change it afterwards."""
        start = 0
        for row, channel_id, data in after:
            self._add_rows(records[start : row + 1], parts, log[start : row + 1])
            self.add_message(channel_id, int(log[row]), data, int(publish[row]), 0)
            start = row + 1
        self._add_rows(records[start:], parts, log[start:])

    def _add_rows(self, records: np.ndarray, parts, log: np.ndarray) -> None:
        k_total, width = records.shape
        i = 0
        while i < k_total:
            room = self.chunk_size - self.chunk_len
            n = min(k_total - i, max(1, room // width + 1))
            base = self.chunk_len
            # a view, not a copy: `records` is this call's own array, and a chunk that one
            # view fills is compressed straight from it (`finish_chunk`)
            self._append(memoryview(records[i : i + n]).cast('B'))
            ticks = log[i : i + n]
            rows = base + width * np.arange(n, dtype=np.uint64)
            for channel_id, column in parts:
                index = self.index.get(channel_id)
                if index is None:
                    index = self.index[channel_id] = (array('Q'), array('Q'))
                index[0].frombytes(ticks.tobytes())
                index[1].frombytes((rows + np.uint64(column)).tobytes())
            i += n
            if self.chunk_len > self.chunk_size:
                self.finish_chunk()

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self.flush()  # metadata follows the chunks closed before it
        offset = self.pos
        record = self._record_bytes(mcap_records.Metadata(name=name, metadata=data))
        self._write(record)
        self.complete = self.pos
        self.metadata_indexes.append(mcap_records.MetadataIndex(offset, len(record), name))

    def open_chunk_stats(self) -> tuple[int, int, int, dict[int, int]]:
        """(messages, first log time, last log time, messages per channel) of the open
        chunk (``U64_MAX, 0`` as the times of an empty chunk)."""
        counts = {cid: len(logs) for cid, (logs, _) in self.index.items()}
        first, last = U64_MAX, 0
        for logs, _ in self.index.values():
            if len(logs):
                times = np.frombuffer(logs, np.uint64)
                first, last = min(first, int(times.min())), max(last, int(times.max()))
        return sum(counts.values()), first, last, counts

    def counts(self) -> dict[int, int]:
        """Messages per channel so far, the open chunk included."""
        out = dict(self.channel_counts)
        for cid, (logs, _) in self.index.items():
            out[cid] += len(logs)
        return out

    def finish_chunk(self) -> None:
        """Close the open chunk: its counts now, its bytes once compressed (`flush`)."""
        messages, chunk_start, chunk_end, counts = self.open_chunk_stats()
        if messages == 0:
            return
        data = self.chunk[0] if len(self.chunk) == 1 else b''.join(self.chunk)
        index = self.index
        self.chunk = []
        self.chunk_len = 0
        self.index = {}
        self.message_count += messages
        for cid, n in counts.items():
            self.channel_counts[cid] += n
        self.start_time = min(self.start_time, chunk_start)
        self.end_time = max(self.end_time, chunk_end)
        # Compression (and the CRC) release the GIL: a worker thread packs this chunk while
        # the caller fills the next one. Chunks are written in order, at most
        # CHUNKS_IN_FLIGHT behind, so the file's bytes do not depend on the timing.
        job = self._submit(data)
        if job is None:
            self.flush()
            self._write_chunk(self._pack(data), len(data), chunk_start, chunk_end, index)
            return
        self._pending.append((job, len(data), chunk_start, chunk_end, index))
        while len(self._pending) > CHUNKS_IN_FLIGHT:
            self._write_pending()

    def _submit(self, data: bytes):
        """The worker's future packing `data`; None: pack here (nothing to compress, or the
        interpreter is exiting and takes no new threads: a close from atexit)."""
        if self._compress is bytes:
            return None
        try:
            if self._packer is None:
                self._packer = ThreadPoolExecutor(1, thread_name_prefix='mcap-compress')
            return self._packer.submit(self._pack, data)
        except RuntimeError:
            return None

    def _pack(self, data: bytes) -> tuple[bytes, int]:
        return self._compress(data), zlib.crc32(data)

    def _write_pending(self) -> None:
        job, size, chunk_start, chunk_end, index = self._pending.popleft()
        self._write_chunk(job.result(), size, chunk_start, chunk_end, index)

    def flush(self) -> None:
        """Write every chunk still being compressed (in order)."""
        while self._pending:
            self._write_pending()

    def _write_chunk(self, packed, size: int, chunk_start: int, chunk_end: int, index) -> None:
        compressed, crc = packed
        name = self.compression.encode()
        body = 8 + 8 + 8 + 4 + 4 + len(name) + 8 + len(compressed)
        start = self.pos
        self._write(
            struct.pack('<BQQQQI', OP_CHUNK, body, chunk_start, chunk_end, size, crc)
            + struct.pack('<I', len(name)) + name + struct.pack('<Q', len(compressed))
        )  # fmt: skip
        self._write(compressed)
        chunk_length = self.pos - start
        index_start = self.pos
        offsets = {}
        for channel_id, (logs, positions) in index.items():
            pairs = np.empty((len(logs), 2), '<u8')
            pairs[:, 0] = np.frombuffer(logs, np.uint64)
            pairs[:, 1] = np.frombuffer(positions, np.uint64)
            if len(logs) > 1 and (np.diff(pairs[:, 1].astype(np.int64)) < 0).any():
                pairs = pairs[np.argsort(pairs[:, 1], kind='stable')]
            offsets[channel_id] = self.pos
            self._write(
                struct.pack('<BQHI', OP_MESSAGE_INDEX, 6 + pairs.nbytes, channel_id, pairs.nbytes)
            )
            self._write(pairs.tobytes())
        self.complete = self.pos
        self.chunk_indexes.append(
            mcap_records.ChunkIndex(
                message_start_time=chunk_start,
                message_end_time=chunk_end,
                chunk_start_offset=start,
                chunk_length=chunk_length,
                message_index_offsets=offsets,
                message_index_length=self.pos - index_start,
                compression=self.compression,
                compressed_size=len(compressed),
                uncompressed_size=size,
            )
        )

    def finish(self) -> None:
        """Close the open chunk, write DataEnd, the summary, the footer and the magic."""
        self.finish_chunk()
        self.flush()
        if self._packer is not None:
            self._packer.shutdown()
        data_crc, self.data_crc = self.data_crc, None  # the summary is not in the data section
        self._write(self._record_bytes(mcap_records.DataEnd(data_crc)))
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
        self._write(MAGIC)


def _check_time(value, what: str) -> int:
    out = int(value)
    if out != value or not 0 <= out <= U64_MAX:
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
        zstd level (default 1: on float64 states it compresses as well as level 3, and
        faster; docs/messages.md) or lz4 level (default 0).
    tee : ucm_bringup.live.LiveTee, optional
        A second destination of every channel and message (docs/live.md): told of each
        channel when it is created, handed each message after the file has it (the file's
        bytes do not depend on it).

    Three ways in, from the most convenient to the fastest (docs/messages.md, "Fast CDR
    encoding and streaming reads"): `write` (an rclpy message), `write_serialized` /
    `write_raw` (CDR bytes, e.g. from `ucm_msgs_py.cdr` encoders; `write_raw` takes the
    channel id from `register`), and `write_ticks` / `write_batch` (many messages as numpy
    rows, written as one block); their costs: docs/messages.md, "Numbers".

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
        tee: LiveTee | None = None,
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
        # unbuffered (`_ChunkedMcap._write`): chunks are written whole, a few calls each
        self._stream = open(self.part_path, 'wb', buffering=0)  # noqa: SIM115 (see close())
        if compression == 'zstd' and compression_level is None:
            compression_level = 1
        self._mcap = _ChunkedMcap(self._stream, int(chunk_size), compression, compression_level)
        self._mcap.start(profile='ros2', library=_LIBRARY)
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, _Channel] = {}
        self._channel_ids: set[int] = set()
        self._closed = False
        self._lock = threading.RLock()
        self._writing = False
        self.tee = tee
        atexit.register(self.close)
        for name, data in records.items():
            self.add_metadata(name, data)

    # -- registration -------------------------------------------------------------------
    def register(
        self,
        topic: str,
        type_name: str,
        qos: QoSProfile | list[QoSProfile] | ucm_qos.QosPolicy | None = None,
    ) -> int:
        """Create the channel of `topic` (idempotent) and return its id.

        `qos` is what the publishers offered (recorded as ``offered_qos_profiles``); default:
        what the ucm publishers offer (`ucm_msgs_py.qos.offered_qos`), else rclpy's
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
                qos = ucm_qos.offered_policy(topic) or DEFAULT_QOS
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
            if self.tee is not None:
                schema = self._mcap.schemas[self._schemas[full] - 1]  # ids count from 1
                self.tee.add_channel(channel_id, topic, full, schema.data)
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
        from rclpy.serialization import serialize_message  # rclpy only for its messages

        channel = self._channels.get(topic)
        if channel is None:  # the type is checked when the channel is created, as before
            self.write_serialized(
                topic, schemas.type_name_of(msg), serialize_message(msg), log_time_ns,
                publish_time_ns,
            )  # fmt: skip
        else:
            self.write_raw(channel.id, serialize_message(msg), log_time_ns, publish_time_ns)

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
        if type(log_time_ns) is not int or not 0 <= log_time_ns <= U64_MAX:
            log_time_ns = _check_time(log_time_ns, 'log_time_ns')
        publish = log_time_ns if publish_time_ns is None else publish_time_ns
        if type(publish) is not int or not 0 <= publish <= U64_MAX:
            publish = _check_time(publish, 'publish_time_ns')
        with self._lock:
            if self._closed or channel_id not in self._channel_ids:
                self._check_channel(channel_id)
            self._writing = True
            try:
                self._mcap.add_message(channel_id, log_time_ns, data, publish, sequence)
            except OSError as exc:
                self._refused(exc)
            finally:
                self._writing = False
        if self.tee is not None:
            self.tee.log(channel_id, data, log_time_ns)

    def write_ticks(
        self,
        log_times_ns,
        parts: Sequence[tuple[int, np.ndarray]],
        publish_times_ns=None,
        after: Sequence[tuple[int, int, bytes]] = (),
    ) -> None:
        """Append K ticks of messages at once, interleaved tick by tick.

        The file holds, for tick i = 0 .. K-1, message i of each part in the order of
        `parts` (then the messages `after` gives for tick i): the same records as K rounds
        of `write_raw` over the parts.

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
        after : sequence of (row, channel_id, data), optional
            Sparse messages (e.g. the markers of the drawn ticks), increasing rows in
            ``[0, K)``: each is written right after the records of its row, with that
            row's times (one `write_raw` after that round).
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
        extra = []
        for row, channel_id, data in after:
            if not (0 <= row < k) or (extra and row < extra[-1][0]):
                raise ValueError(f'`after` rows must increase within [0, {k}), got {row}')
            extra.append((int(row), channel_id, data if type(data) is bytes else bytes(data)))
        if k == 0 or not checked:
            for row, channel_id, data in extra:  # pragma: no cover - no parts: plain writes
                self.write_raw(channel_id, data, int(log[row]), int(publish[row]))
            return
        width = sum(MESSAGE_HEADER_SIZE + rows.shape[1] for _, rows in checked)
        records = np.empty((k, width), np.uint8)
        header = np.empty(k, MESSAGE_HEADER_DTYPE)
        header['op'] = OP_MESSAGE
        header['sequence'] = 0
        header['log'] = log
        header['publish'] = publish
        columns = []
        col = 0
        for channel_id, rows in checked:
            header['length'] = 22 + rows.shape[1]
            header['channel'] = channel_id
            data = col + MESSAGE_HEADER_SIZE
            records[:, col:data] = header.view(np.uint8).reshape(k, -1)
            records[:, data : data + rows.shape[1]] = rows
            columns.append((channel_id, col))
            col += MESSAGE_HEADER_SIZE + rows.shape[1]
        with self._lock:
            for channel_id in {c for c, _ in checked} | {c for _, c, _ in extra}:
                self._check_channel(channel_id)
            self._writing = True
            try:
                self._mcap.add_records(
                    records, columns, log.astype(np.uint64), publish.astype(np.uint64), extra
                )
            except OSError as exc:
                self._refused(exc)
            finally:
                self._writing = False
        if self.tee is not None:
            self.tee.log_ticks(log, checked, extra)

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
            self._writing = True
            try:
                self._mcap.add_metadata(name, record)
            except OSError as exc:
                self._refused(exc)
            finally:
                self._writing = False

    # -- state ----------------------------------------------------------------------------
    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic so far."""
        counts = self._mcap.counts()
        return {topic: counts[ch.id] for topic, ch in self._channels.items()}

    @property
    def message_count(self) -> int:
        core = self._mcap
        return core.message_count + sum(len(logs) for logs, _ in core.index.values())

    @property
    def closed(self) -> bool:
        return self._closed

    @property
    def writing(self) -> bool:
        """True while a call (a write, `close`) is changing the file, in any thread: an
        exception raised into it then, by a signal handler, would cut a record in two."""
        return self._writing

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f'RunWriter for {self.path} is closed')

    def rosbag2_metadata(self) -> str:
        """The ``serialized_metadata`` YAML of the ``rosbag2`` record (BagMetadata, v9)."""
        core = self._mcap
        _, open_first, open_last, _ = core.open_chunk_stats()
        first = min(core.start_time, open_first)
        start = 0 if first == U64_MAX else first
        duration = max(0, max(core.end_time, open_last) - start)
        counts = core.counts()
        count = self.message_count
        topics = []
        for topic, ch in self._channels.items():
            topics.append(
                {
                    'topic_metadata': {
                        'name': topic,
                        'type': ch.type_name,
                        'serialization_format': 'cdr',
                        'offered_qos_profiles': yaml.load(ch.qos_yaml, _YAML_LOADER) or [],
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
        return yaml.dump(bag, Dumper=_YAML_DUMPER, sort_keys=False, default_flow_style=False)

    def close(self) -> None:
        """Finalise the file (rosbag2 record, indexes, footer), fsync, rename to `path`.

        Idempotent. If finalising fails, ``<path>.part`` is left and `path` is untouched.
        """
        with self._lock:
            if self._closed:
                return
            self._writing = True  # before `closed`: the file is not complete until the end
            self._closed = True
            atexit.unregister(self.close)
            try:
                self._mcap.finish_chunk()  # the rosbag2 record follows the last chunk
                self._mcap.add_metadata(
                    'rosbag2', {'serialized_metadata': self.rosbag2_metadata()}
                )
                self._mcap.finish()
                os.fsync(self._stream.fileno())
            except OSError as exc:
                self._refused(exc)
            self._stream.close()
            os.replace(self.part_path, self.path)
            self._writing = False

    def _refused(self, exc: OSError) -> None:
        """A write failed: re-raise `exc`, or, if the file system refused it for want of
        room (`FULL_ERRNOS`), stop writing and raise `RecordingFullError`. The ``.part`` is
        then cut back to its last complete record and closed; the writer is closed (`close`
        does nothing more), its open chunk is lost."""
        if exc.errno not in FULL_ERRNOS:
            raise exc
        core = self._mcap
        self._closed = True
        atexit.unregister(self.close)
        if core._packer is not None:
            core._packer.shutdown(wait=False, cancel_futures=True)
        # cutting back always succeeds on a full disk or at the size limit: it frees room
        os.ftruncate(self._stream.fileno(), core.complete)
        self._stream.close()
        self._writing = False
        chunks = core.chunk_indexes
        first = min((c.message_start_time for c in chunks), default=None)
        last = max((c.message_end_time for c in chunks), default=None)
        raise RecordingFullError(exc, self.part_path, core.complete, first, last) from None

    def __enter__(self) -> RunWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        # Finalise on success and on any exception: an interrupted run keeps its data.
        self.close()

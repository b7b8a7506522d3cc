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
chunk are flushed by it, so the file holds everything written before the interruption. A
write the file system refuses for want of room (no space left, the file size limit, a quota)
stops the recording: ``<path>.part`` is cut back to its last complete record, so ``ucm
recover`` salvages every chunk before it, and `RecordingFullError` says how much it holds.
Memory stays flat: only the open chunk (<= `chunk_size`) and one index entry per chunk are
kept.
"""

from __future__ import annotations

from array import array
import atexit
from collections import deque
from collections.abc import Iterator, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
import errno
import os
from pathlib import Path
import signal
import struct
import threading
from typing import TYPE_CHECKING, Any
import zlib

from mcap import records as mcap_records
from mcap.data_stream import RecordBuilder
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import make_reader
import numpy as np
import yaml

from ucm_msgs_py import cdr, schemas
from ucm_msgs_py import qos as ucm_qos

if TYPE_CHECKING:
    from rclpy.qos import QoSProfile

_COMPRESSION = ('zstd', 'lz4', 'none')
# libyaml's loader and dumper when PyYAML has them: the same text ~10x faster (the rosbag2
# record at the end of a run: ~25 ms of pure-Python YAML for four channels)
_YAML_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)
_YAML_DUMPER = getattr(yaml, 'CSafeDumper', yaml.SafeDumper)
_LIBRARY = 'ucm_bringup.mcap_io'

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
        self.start_time = _U64_MAX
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
        self._write(_MAGIC)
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
            _MSG_HEADER.pack(_OP_MESSAGE, 22 + len(data), channel_id, sequence, log, publish)
        )
        self.chunk.append(data)
        self.chunk_len = offset + _MSG_HEADER_SIZE + len(data)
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
        chunk (``_U64_MAX, 0`` as the times of an empty chunk)."""
        counts = {cid: len(logs) for cid, (logs, _) in self.index.items()}
        first, last = _U64_MAX, 0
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
            struct.pack('<BQQQQI', _OP_CHUNK, body, chunk_start, chunk_end, size, crc)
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
                struct.pack('<BQHI', _OP_MESSAGE_INDEX, 6 + pairs.nbytes, channel_id, pairs.nbytes)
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
    channel id from `register`: ~3 us per message here), and `write_ticks` / `write_batch`
    (many messages as numpy rows, written as one block: ~0.25 us per message).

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
            except OSError as exc:
                self._refused(exc)
            finally:
                self._busy = False
        self.raise_deferred_signal()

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
            for channel_id in {c for c, _ in checked} | {c for _, c, _ in extra}:
                self._check_channel(channel_id)
            self._busy = True
            try:
                self._mcap.add_records(
                    records, columns, log.astype(np.uint64), publish.astype(np.uint64), extra
                )
            except OSError as exc:
                self._refused(exc)
            finally:
                self._busy = False
        self.raise_deferred_signal()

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
            try:
                self._mcap.add_metadata(name, record)
            except OSError as exc:
                self._refused(exc)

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

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f'RunWriter for {self.path} is closed')

    def rosbag2_metadata(self) -> str:
        """The ``serialized_metadata`` YAML of the ``rosbag2`` record (BagMetadata, v9)."""
        core = self._mcap
        _, open_first, open_last, _ = core.open_chunk_stats()
        first = min(core.start_time, open_first)
        start = 0 if first == _U64_MAX else first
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
            self._closed = True
            self._busy = True  # a signal now is deferred until the file is complete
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
            self._busy = False
            self._restore_signals()
        if self._pending_signal is not None:
            self._raise_pending()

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
        self._busy = False
        self._restore_signals()
        chunks = core.chunk_indexes
        first = min((c.message_start_time for c in chunks), default=None)
        last = max((c.message_end_time for c in chunks), default=None)
        raise RecordingFullError(exc, self.part_path, core.complete, first, last) from None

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

    def raise_deferred_signal(self) -> None:
        """Raise `RunInterrupted` for a signal that arrived during a write, in the main thread
        only: a write from a worker thread (`ucm_bringup.embedded.BlockThread`) leaves it to
        the main thread's next call."""
        if (
            self._pending_signal is not None
            and threading.current_thread() is threading.main_thread()
        ):
            self._raise_pending()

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
class DamagedRecordingError(ValueError):
    """A recording whose bytes are not those that were written: a CRC (chunk, data section,
    summary) does not match, or its records do not parse. `what` says where, in one line."""

    def __init__(self, path: str | os.PathLike, what: str):
        super().__init__(f'{path} is damaged: {what}')
        self.path = Path(path)
        self.what = what


#: the Footer record: opcode, length, summary start, summary offset start, summary CRC
_FOOTER = struct.Struct('<BQQQI')


def ends_with_magic(stream) -> bool:
    """True if the file open in `stream` ends with the MCAP magic (as a finalised one does)."""
    size = stream.seek(0, os.SEEK_END)
    stream.seek(max(0, size - len(_MAGIC)))
    return size >= 2 * len(_MAGIC) and stream.read() == _MAGIC


def check_summary(stream, path: str | os.PathLike) -> None:
    """Raise `DamagedRecordingError` unless the summary section and the footer of the finalised
    recording open in `stream` match the footer's summary CRC (0: none written)."""
    size = stream.seek(0, os.SEEK_END)
    if size < len(_MAGIC) + _FOOTER.size + len(_MAGIC):
        raise DamagedRecordingError(path, f'{size} bytes: too short for a finalised MCAP file')
    stream.seek(size - len(_MAGIC) - _FOOTER.size)
    footer = stream.read(_FOOTER.size)
    op, length, summary_start, _offsets, crc = _FOOTER.unpack(footer)
    footer_at = size - len(_MAGIC) - _FOOTER.size
    if op != Opcode.FOOTER or length != _FOOTER.size - 9 or summary_start > footer_at:
        raise DamagedRecordingError(path, f'the footer at byte {footer_at} does not parse')
    if crc == 0:
        return
    stream.seek(summary_start)
    got = zlib.crc32(footer[:-4], zlib.crc32(stream.read(footer_at - summary_start)))
    if got != crc:
        raise DamagedRecordingError(
            path, f'the summary section (bytes {summary_start} .. {footer_at}) fails its CRC'
        )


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
        if ends_with_magic(stream):  # a finalised file: its summary must be intact
            check_summary(stream, path)
        stream.seek(0)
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
    from rclpy.serialization import deserialize_message

    data: dict[str, list[tuple[int, Any]]] = {}
    for topic, type_name, log_ns, _pub_ns, raw in iter_raw(path, topics):
        cls = schemas.message_class(type_name)
        data.setdefault(topic, []).append((log_ns, deserialize_message(raw, cls)))
    return RunData(topics=data, metadata=read_metadata(path), channels=read_channels(path))


# -- streaming column reads (no rclpy) ----------------------------------------------------
_OP_SCHEMA, _OP_CHANNEL, _OP_METADATA, _OP_DATA_END, _OP_FOOTER = 0x03, 0x04, 0x0C, 0x0F, 0x02
_OP_LEN = struct.Struct('<BQ')
_CHUNK_HEAD = struct.Struct('<QQQII')
#: a chunk header giving more uncompressed bytes than this is damaged (ours: ~`chunk_size`)
_LARGEST_CHUNK = 1 << 32


@dataclass
class Columns:
    """One topic of a recording as column arrays, one row per message kept.

    Rows are in log-time order (file order, stably sorted by log time if the file is not in
    order). JointState: `names` are the decoded columns of `position`, `velocity`, `effort`
    (shape (k, n); None for a field not requested). WrenchStamped: `names` are the frames
    seen, `frame` (k,) indexes them, `force` [N] and `torque` [N m] have shape (k, 3).
    Clock: `t_ns` is the clock.

    Attributes
    ----------
    log_ns, t_ns : ndarray of int64, shape (k,)
        MCAP log time and header stamp [ns].
    count : int
        Messages of the topic in the part of the file read, before decimation.
    """

    topic: str
    type_name: str
    log_ns: np.ndarray
    t_ns: np.ndarray
    names: tuple[str, ...] = ()
    position: np.ndarray | None = None
    velocity: np.ndarray | None = None
    effort: np.ndarray | None = None
    frame: np.ndarray | None = None
    force: np.ndarray | None = None
    torque: np.ndarray | None = None
    count: int = 0

    @property
    def t(self) -> np.ndarray:
        """Header stamps [s]."""
        return self.t_ns * 1e-9

    def __len__(self) -> int:
        return int(self.t_ns.size)

    def arrays(self) -> dict[str, np.ndarray]:
        """The row arrays that are present, by field name."""
        names = ('log_ns', 't_ns', 'position', 'velocity', 'effort', 'frame', 'force', 'torque')
        return {n: getattr(self, n) for n in names if getattr(self, n) is not None}


class RunColumns(dict):
    """``{topic: Columns}`` of `read_columns`, with what the pass found.

    Attributes
    ----------
    complete : bool
        The file was finalised (the reader reached its DataEnd record).
    stop_reason : str
        Why reading stopped (``'finalised'``, or where a truncated file ends).
    bytes_read : int
        End of the last complete record read [bytes from the start of the file].
    metadata : dict
        The metadata records met in the data section (name -> dict).
    """

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.complete = False
        self.stop_reason = ''
        self.bytes_read = 0
        self.metadata: dict[str, dict[str, str]] = {}


@dataclass
class Recovery:
    """What a (possibly truncated or unfinalised) recording holds; see `recover_summary`."""

    path: Path
    complete: bool
    stop_reason: str
    bytes_read: int
    file_size: int
    messages: dict[str, int]
    channels: dict[str, str]  # topic -> type name

    @property
    def total(self) -> int:
        return sum(self.messages.values())


class _Scan:
    """One sequential, non-seeking pass over an MCAP file's data section.

    Chunks are decompressed straight into a reused block buffer of about 8 MiB; each full
    block is yielded with the offsets and channel ids of its message records, so the
    decoders downstream run a few large numpy operations per block. Message offsets come
    from the message indexes that follow each chunk (checked against the records); the
    records between indexed messages (schemas, channels) and chunks without indexes are
    walked. Schema, channel and metadata records are collected on the way. A truncated file
    ends the pass at its last complete record; with `allow_truncated` the complete records
    of a cut chunk are recovered too (zstd and lz4 frames decode up to the cut).
    """

    def __init__(self, path: str | os.PathLike, allow_truncated: bool) -> None:
        self.path = Path(path)
        if not self.path.is_file():
            raise ValueError(f'`path` {self.path} does not exist or is not a file')
        self.allow_truncated = allow_truncated
        self.schemas: dict[int, str] = {}
        self.channels: dict[int, tuple[str, int]] = {}
        self.metadata: dict[str, dict[str, str]] = {}
        self.complete = False
        self.stop_reason = ''
        self.bytes_read = 0
        self.file_size = self.path.stat().st_size
        if not allow_truncated:
            with open(self.path, 'rb') as stream:
                stream.seek(max(0, self.file_size - len(_MAGIC)))
                if self.file_size < 2 * len(_MAGIC) or stream.read() != _MAGIC:
                    raise ValueError(
                        f'`path` {self.path} is truncated or not finalised (no closing MCAP '
                        'magic); read what it holds with allow_truncated=True'
                    )

    def type_of(self, channel_id: int) -> str:
        return self.schemas.get(self.channels[channel_id][1], '')

    def blocks(self, size: int = 8 << 20) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """``(buffer, message record offsets, channel ids)`` per block of decompressed
        chunks. The buffer is reused for the next block: copy what you keep."""
        block = np.empty(size, np.uint8)
        used, pieces = 0, []
        for kind, body, extra in self._records_of_file():
            need = _chunk_size(body) if kind == 'chunk' else len(body)
            if need is None or need > _LARGEST_CHUNK:
                if extra['partial']:
                    continue
                raise DamagedRecordingError(
                    self.path, f'the chunk at byte {extra["at"]} has no readable header'
                )
            if pieces and used + need > block.size:
                yield _joined(block[:used], pieces)
                used, pieces = 0, []
            target = block[used : used + need] if need <= block.size else np.empty(need, np.uint8)
            if kind == 'chunk':
                buf = self._chunk_into(body, target, extra)
            else:  # a message record outside any chunk
                target[:] = np.frombuffer(body, np.uint8)
                buf = target
            offsets = None
            if kind == 'chunk' and extra['indexed'] and not extra['partial']:
                offsets = self._indexed(buf, extra['indexed'])
            if offsets is None:
                offsets = np.array(self._walk(buf, 0, buf.size, extra['partial']), np.int64)
            if target.base is not block and target is not block:
                if pieces:
                    yield _joined(block[:used], pieces)
                    used, pieces = 0, []
                yield _joined(buf, [(0, offsets)])
                continue
            pieces.append((used, offsets))
            used += buf.size
        if pieces:
            yield _joined(block[:used], pieces)

    def _records_of_file(self):
        """('chunk', body, {'indexed': [offsets], 'partial': bool, 'at': byte}) or
        ('message', record, {'partial': False}); checks the data section CRC at DataEnd."""
        with open(self.path, 'rb') as stream:
            if stream.read(len(_MAGIC)) != _MAGIC:
                raise ValueError(f'`path` {self.path} is not an MCAP file')
            pos = len(_MAGIC)
            self.bytes_read = pos
            read = stream.read
            crc = zlib.crc32(_MAGIC)
            pending = None  # a chunk waits for the message indexes that follow it
            while True:
                head = read(9)
                if len(head) < 9:
                    self.stop_reason = f'end of file at byte {pos + len(head)}, no DataEnd record'
                    self._check_ended(pos)
                    break
                op, length = _OP_LEN.unpack(head)
                body = read(min(length, self.file_size))
                if len(body) < length:
                    self.stop_reason = (
                        f'end of file inside a record (opcode 0x{op:02x}) at byte {pos}'
                    )
                    self._check_ended(pos)
                    if pending is not None:
                        yield pending
                        pending = None
                    if op == _OP_CHUNK and self.allow_truncated:
                        yield ('chunk', body, {'indexed': [], 'partial': True, 'at': pos})
                    break
                if op == _OP_FOOTER or (op == _OP_DATA_END and length != 4):
                    self._check_ended(pos)  # a finalised file's data end with DataEnd
                if op == _OP_DATA_END:
                    self._check_data_crc(body, crc, pos)
                else:
                    crc = zlib.crc32(body, zlib.crc32(head, crc))
                at, pos = pos, pos + 9 + length
                if op == _OP_MESSAGE_INDEX:
                    if pending is not None and length >= 6:
                        pairs = np.frombuffer(body, '<u8', (length - 6) // 8, 6)
                        pending[2]['indexed'].append(pairs[1::2])
                    self.bytes_read = pos
                    continue
                if pending is not None:
                    yield pending
                    pending = None
                if op == _OP_CHUNK:
                    pending = ('chunk', body, {'indexed': [], 'partial': False, 'at': at})
                elif op == _OP_MESSAGE:
                    yield ('message', head + body, {'partial': False})
                elif op in (_OP_SCHEMA, _OP_CHANNEL, _OP_METADATA):
                    self._parse_outside_chunks(op, body, at)
                self.bytes_read = pos
                if op in (_OP_DATA_END, _OP_FOOTER):
                    self.complete = True
                    self.stop_reason = 'finalised'
                    break
            if pending is not None:
                yield pending

    def _check_ended(self, pos: int) -> None:
        """A finalised file (closing magic found) must reach its DataEnd record."""
        if not self.allow_truncated:
            raise DamagedRecordingError(
                self.path, f'its records end at byte {pos}, before DataEnd'
            )

    def _check_data_crc(self, body: bytes, crc: int, pos: int) -> None:
        (expected,) = struct.unpack_from('<I', body) if len(body) >= 4 else (0,)
        if expected and expected != crc:
            raise DamagedRecordingError(
                self.path, f'the data section (bytes 0 .. {pos}) fails its CRC (DataEnd)'
            )

    def _parse_outside_chunks(self, op: int, body, at: int) -> None:
        """Take in a schema, channel or metadata record met between chunks."""
        try:
            if op == _OP_METADATA:
                record = mcap_records.Metadata.read(_stream_of(body))
                self.metadata[record.name] = dict(record.metadata)
            else:
                self._definition(op, body)
        except (McapError, ValueError, EOFError, struct.error) as exc:
            raise DamagedRecordingError(
                self.path, f'the record at byte {at} does not parse ({type(exc).__name__})'
            ) from None

    def _definition(self, op: int, body) -> None:
        if op == _OP_SCHEMA:
            schema = mcap_records.Schema.read(_stream_of(body))
            self.schemas[schema.id] = schema.name
        else:
            channel = mcap_records.Channel.read(_stream_of(body))
            self.channels[channel.id] = (channel.topic, channel.schema_id)

    def _chunk_into(self, body: bytes, target: np.ndarray, extra: dict) -> np.ndarray:
        """Decompress a chunk record's records into `target`; return the filled part."""
        _start, _end, size, crc, name_len = _CHUNK_HEAD.unpack_from(body, 0)
        name = bytes(body[_CHUNK_HEAD.size : _CHUNK_HEAD.size + name_len])
        begin = _CHUNK_HEAD.size + name_len + 8
        (records_len,) = struct.unpack_from('<Q', body, begin - 8)
        data = memoryview(body)[begin : begin + records_len]
        partial = extra['partial']
        chunk = f'the chunk at byte {extra["at"]}'
        try:
            n = _decompress_into(name.decode(), data, target, partial)
        except Exception as exc:  # a cut frame may not decode at all
            if partial:
                return target[:0]
            raise DamagedRecordingError(
                self.path, f'{chunk} does not decompress ({exc})'
            ) from None
        if partial:
            return target[:n]
        if n != size or begin + records_len != len(body):
            raise DamagedRecordingError(
                self.path, f'{chunk} holds {n} bytes, its header says {size}'
            )
        if crc and zlib.crc32(target[:n]) != crc:
            raise DamagedRecordingError(self.path, f'{chunk} fails its CRC')
        return target[:n]

    def _indexed(self, buf: np.ndarray, indexed: list) -> np.ndarray | None:
        """Message offsets from the chunk's message indexes, checked against the records
        (opcode, lengths that tile the chunk); the gaps between messages (schema and
        channel records, anything not indexed) are walked. None if the indexes do not fit.
        """
        offsets = np.sort(np.concatenate(indexed))  # uint64: a damaged entry sorts last
        if offsets.size == 0 or int(offsets[-1]) + _MSG_HEADER_SIZE > buf.size:
            return None
        offsets = offsets.astype(np.int64)
        if (buf[offsets] != _OP_MESSAGE).any():
            return None
        lengths = cdr.gather_rows(buf, offsets + 1, 8).view('<u8')[:, 0].astype(np.int64)
        ends = offsets + 9 + lengths
        if (ends[:-1] > offsets[1:]).any() or ends[-1] > buf.size:
            return None
        previous = np.concatenate(([0], ends[:-1]))
        extra = []
        for gap in np.flatnonzero(previous != offsets).tolist():
            extra += self._walk(buf, int(previous[gap]), int(offsets[gap]), False)
        extra += self._walk(buf, int(ends[-1]), buf.size, False)
        if extra:
            offsets = np.sort(np.concatenate([offsets, np.array(extra, np.int64)]))
        return offsets

    def _walk(self, buf: np.ndarray, pos: int, end: int, partial: bool) -> list[int]:
        """Walk the records in ``buf[pos:end]``: offsets of the messages; schema and
        channel records are taken in."""
        starts = []
        unpack = _OP_LEN.unpack_from
        while pos + 9 <= end:
            op, length = unpack(buf, pos)
            nxt = pos + 9 + length
            if nxt > end:
                if not partial:
                    raise DamagedRecordingError(self.path, 'a record overruns its chunk')
                break
            if op == _OP_MESSAGE:
                starts.append(pos)
            elif op in (_OP_SCHEMA, _OP_CHANNEL):
                self._definition(op, buf[pos + 9 : nxt].tobytes())
            pos = nxt
        return starts


def _chunk_size(body: bytes) -> int | None:
    """Uncompressed size of a chunk record's records (None if its header is cut)."""
    if len(body) < _CHUNK_HEAD.size:
        return None
    _start, _end, size, _crc, name_len = _CHUNK_HEAD.unpack_from(body, 0)
    if len(body) < _CHUNK_HEAD.size + name_len + 8:
        return None
    return size


def _joined(buf: np.ndarray, pieces: list) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    offsets = np.concatenate([shift + offs for shift, offs in pieces]).astype(np.int64)
    channels = buf[offsets + 9].astype(np.int64) | (buf[offsets + 10].astype(np.int64) << 8)
    return buf, offsets, channels


def _stream_of(body):
    import io

    from mcap.data_stream import ReadDataStream

    return ReadDataStream(io.BytesIO(bytes(body)))


def _decompress_into(name: str, data, target: np.ndarray, partial: bool) -> int:
    """Decompress `data` into `target` (uint8); return the number of bytes written."""
    if name == 'zstd':
        import zstandard

        if not partial:
            out = memoryview(target)
            n = 0
            with zstandard.ZstdDecompressor().stream_reader(data) as reader:
                while n < target.size:
                    got = reader.readinto(out[n:])
                    if got == 0:
                        break
                    n += got
            return n
        raw = zstandard.ZstdDecompressor().decompressobj().decompress(data)
    elif name == 'lz4':
        import lz4.frame

        if partial:
            raw = lz4.frame.LZ4FrameDecompressor().decompress(bytes(data))
        else:
            raw = lz4.frame.decompress(bytes(data))
    elif name == '':
        raw = data
    else:
        raise ValueError(f'chunk compression {name!r} is not supported (zstd, lz4, none)')
    n = min(len(raw), target.size)
    target[:n] = np.frombuffer(raw, np.uint8, n)
    return n


def _per_topic(option, topic: str, what: str, default):
    """An option given once for all topics, or as {topic: value}."""
    if isinstance(option, Mapping):
        return option.get(topic, default)
    return default if option is None else option


class _TopicPass:
    """Decimation and decoding of one topic over a pass."""

    def __init__(self, topic: str, type_name: str, stride: int, fields, names) -> None:
        self.topic = topic
        self.type_name = type_name
        self.stride = stride
        self.decoder = cdr.StreamDecoder(type_name, fields, names)
        self.count = 0
        self.distinct = 0  # distinct stamps seen
        self.last_stamp: int | None = None

    def take(self, buf: np.ndarray, records: np.ndarray):
        """Decode the kept messages among the message records at `records` of `buf`."""
        k = records.size
        self.count += k
        heads = cdr.gather_rows(buf, records, _MSG_HEADER_SIZE)
        sizes = heads[:, 1:9].copy().view('<u8')[:, 0].astype(np.int64) - 22
        log = heads[:, 15:23].copy().view('<u8')[:, 0].astype(np.int64)
        starts = records + _MSG_HEADER_SIZE
        if self.stride > 1:
            ok, stamps = cdr.headers_and_stamps(buf, starts, sizes)
            if not ok.all():
                raise ValueError(f'{self.topic}: message is not little-endian XCDR1')
            new = np.empty(k, dtype=bool)
            new[0] = self.last_stamp is None or stamps[0] != self.last_stamp
            new[1:] = stamps[1:] != stamps[:-1]
            index = self.distinct + np.cumsum(new) - 1
            self.distinct = int(index[-1]) + 1
            self.last_stamp = int(stamps[-1])
            keep = np.flatnonzero(index % self.stride == 0)
            starts, sizes, log = starts[keep], sizes[keep], log[keep]
        batch = self.decoder.decode(buf, starts, sizes)
        return log, batch

    def columns(self, log: np.ndarray, batch: cdr.DecodedBatch) -> Columns:
        return Columns(
            topic=self.topic,
            type_name=self.type_name,
            log_ns=log,
            t_ns=batch.stamp_ns,
            names=batch.names,
            position=batch.position,
            velocity=batch.velocity,
            effort=batch.effort,
            frame=batch.frame,
            force=batch.force,
            torque=batch.torque,
            count=self.count,
        )


def _summary_counts(path: Path) -> dict[str, int] | None:
    try:
        return {topic: info.count for topic, info in read_channels(path).items()}
    except Exception:  # a truncated file has no summary
        return None


def _passes(scan: _Scan, topics, stride, max_samples, fields, names, counts) -> dict:
    """The `_TopicPass` of each wanted channel, created when its channel record is met."""
    wanted = None if topics is None else set(topics)
    passes: dict[int, _TopicPass | None] = {}

    def get(channel_id: int):
        if channel_id in passes:
            return passes[channel_id]
        topic = scan.channels[channel_id][0]
        type_name = scan.type_of(channel_id)
        out = None
        if (wanted is None or topic in wanted) and type_name in cdr.SUPPORTED_TYPES:
            s = int(_per_topic(stride, topic, 'stride', 1))
            cap = _per_topic(max_samples, topic, 'max_samples', None)
            if cap is not None:
                total = (counts or {}).get(topic, 0)
                s = max(s, -(-total // int(cap)))
            out = _TopicPass(
                topic,
                type_name,
                max(1, s),
                _per_topic(fields, topic, 'fields', cdr.JOINT_STATE_FIELDS),
                _per_topic(names, topic, 'names', None),
            )
        elif wanted is not None and topic in wanted:
            raise ValueError(
                f'`topics`: {topic} has type {type_name!r}; column reads support '
                f'{list(cdr.SUPPORTED_TYPES)} (use iter_raw or read_run)'
            )
        passes[channel_id] = out
        return out

    return get


def _check_read_options(topics, stride, max_samples, batch=None) -> None:
    if topics is not None and (
        isinstance(topics, str) or not all(isinstance(t, str) for t in topics)
    ):
        raise ValueError(f'`topics` must be a list of topic names, got {topics!r}')
    for value, what in ((stride, 'stride'), (max_samples, 'max_samples')):
        values = value.values() if isinstance(value, Mapping) else [value]
        for v in values:
            if v is not None and (int(v) != v or int(v) < 1):
                raise ValueError(f'`{what}` must be an integer >= 1, got {v!r}')
    if batch is not None and (int(batch) != batch or batch < 1):
        raise ValueError(f'`batch` must be an integer >= 1, got {batch!r}')


def iter_batches(
    path: str | os.PathLike,
    topics: Sequence[str] | None = None,
    *,
    batch: int = 16384,
    stride: int | Mapping[str, int] = 1,
    max_samples: int | Mapping[str, int] | None = None,
    fields: Sequence[str] | Mapping[str, Sequence[str]] = cdr.JOINT_STATE_FIELDS,
    names: Sequence[str] | Mapping[str, Sequence[str]] | None = None,
    allow_truncated: bool = False,
) -> Iterator[Columns]:
    """Stream a recording as `Columns` batches of at most `batch` rows per topic.

    One non-seeking pass in file order; memory is one chunk plus the pending batch of each
    topic, whatever the file size. Batches of different topics interleave; rows are in
    file order (`read_columns` sorts by log time if needed). Options as `read_columns`;
    `Columns.count` is the number of messages of the topic met so far.

    Examples
    --------
    >>> peak = 0.0  # doctest: +SKIP
    >>> for cols in iter_batches('run.mcap', ['/lattice/control'], fields=['effort']):
    ...     peak = max(peak, np.abs(cols.effort).max(initial=0.0))
    """
    _check_read_options(topics, stride, max_samples, batch)
    scan = _Scan(path, allow_truncated)
    counts = _counts_for(scan, max_samples)
    get = _passes(scan, topics, stride, max_samples, fields, names, counts)
    pending: dict[int, list] = {}
    sizes: dict[int, int] = {}
    for buf, records, channels in scan.blocks():
        for channel_id in np.unique(channels).tolist():
            tp = get(channel_id)
            if tp is None:
                continue
            log, decoded = tp.take(buf, records[channels == channel_id])
            if log.size == 0:
                continue
            pending.setdefault(channel_id, []).append((log, decoded))
            sizes[channel_id] = sizes.get(channel_id, 0) + log.size
            while sizes[channel_id] >= batch:
                cols, rest = _split(tp, pending[channel_id], batch)
                pending[channel_id] = rest
                sizes[channel_id] -= len(cols)
                yield cols
    for channel_id, pieces in pending.items():
        if pieces:
            yield _split(get(channel_id), pieces, sizes[channel_id])[0]


def _counts_for(scan: _Scan, max_samples) -> dict[str, int] | None:
    """Message counts per topic, needed to turn `max_samples` into a stride."""
    if max_samples is None:
        return None
    counts = _summary_counts(scan.path)
    if counts is None:  # no summary: count in a first pass
        counts = recover_summary(scan.path).messages
    return counts


def _concat(tp: _TopicPass, pieces: list) -> Columns:
    cols = [tp.columns(*piece) for piece in pieces]
    if len(cols) == 1:
        return cols[0]
    arrays = {name: np.concatenate([c.arrays()[name] for c in cols]) for name in cols[0].arrays()}
    return Columns(
        topic=tp.topic, type_name=tp.type_name, names=cols[-1].names, count=tp.count, **arrays
    )


def _split(tp: _TopicPass, pieces: list, n: int) -> tuple[Columns, list]:
    """The first `n` rows of `pieces` as Columns, and the pieces left."""
    cols = _concat(tp, pieces)
    if len(cols) <= n:
        return cols, []
    head = Columns(
        topic=cols.topic,
        type_name=cols.type_name,
        names=cols.names,
        count=cols.count,
        **{name: arr[:n] for name, arr in cols.arrays().items()},
    )
    rest = cdr.DecodedBatch(
        stamp_ns=cols.t_ns[n:],
        names=cols.names,
        **{name: arr[n:] for name, arr in cols.arrays().items() if name not in ('log_ns', 't_ns')},
    )
    return head, [(cols.log_ns[n:], rest)]


class _Grow:
    """Row arrays that grow in place (ndarray.resize), so the result is the only copy."""

    def __init__(self, capacity: int) -> None:
        self.capacity = max(16, capacity)
        self.n = 0
        self.arrays: dict[str, np.ndarray] = {}

    def append(self, cols: Columns) -> None:
        k = len(cols)
        if k == 0:
            return
        need = self.n + k
        new_capacity = self.capacity if need <= self.capacity else max(need, 2 * self.capacity)
        for name, arr in cols.arrays().items():
            dest = self.arrays.get(name)
            if dest is None:
                dest = self.arrays[name] = np.empty((self.capacity, *arr.shape[1:]), arr.dtype)
            if new_capacity != self.capacity:
                dest.resize((new_capacity, *arr.shape[1:]), refcheck=False)
            dest[self.n : need] = arr
        self.capacity = new_capacity
        self.n = need

    def finish(self) -> dict[str, np.ndarray]:
        for arr in self.arrays.values():
            arr.resize((self.n, *arr.shape[1:]), refcheck=False)
        return self.arrays


def read_columns(
    path: str | os.PathLike,
    topics: Sequence[str] | None = None,
    *,
    stride: int | Mapping[str, int] = 1,
    max_samples: int | Mapping[str, int] | None = None,
    fields: Sequence[str] | Mapping[str, Sequence[str]] = cdr.JOINT_STATE_FIELDS,
    names: Sequence[str] | Mapping[str, Sequence[str]] | None = None,
    allow_truncated: bool = False,
) -> RunColumns:
    """Read topics of a recording into column arrays, chunk by chunk, without rclpy.

    One sequential pass; every message is decoded by `ucm_msgs_py.cdr` (batch row
    gathers, no message objects), and memory is the result arrays plus one chunk. Supported
    types: JointState (state, control, energy, constraint error), WrenchStamped, Clock.

    Parameters
    ----------
    path : str or Path
        The recording (``.mcap``, or a ``.part`` left by a killed run with
        `allow_truncated`).
    topics : list of str, optional
        Topics to read; default every topic of a supported type.
    stride : int or {topic: int}
        Keep every stride-th stamp (all messages of a kept stamp, so the wrenches of one
        tick stay together). 1 keeps everything.
    max_samples : int or {topic: int}, optional
        Keep about this many samples: the stride becomes ``ceil(count / max_samples)``
        (count from the summary, or from a counting pass on a truncated file).
    fields : sequence of str or {topic: ...}
        JointState arrays to keep (``'position'``, ``'velocity'``, ``'effort'``).
    names : sequence of str or {topic: ...}, optional
        JointState names to keep (columns in this order); default all.
    allow_truncated : bool
        Read a truncated or unfinalised file up to its last complete record (and the
        complete records of a cut chunk); `RunColumns.complete` says whether it was whole.

    Returns
    -------
    RunColumns
        ``{topic: Columns}`` for every wanted channel of the file (zero rows if it has no
        messages), with `complete`, `stop_reason`, `bytes_read` and `metadata`.

    Examples
    --------
    >>> run = read_columns('run.mcap', ['/lattice/state'], max_samples=10_000)  # doctest: +SKIP
    >>> cols = run['/lattice/state']; cols.t, cols.position  # (k,), (k, n)
    """
    _check_read_options(topics, stride, max_samples)
    scan = _Scan(path, allow_truncated)
    counts = _summary_counts(scan.path)  # to size the arrays once (None if truncated)
    if max_samples is not None and counts is None:
        counts = recover_summary(scan.path).messages
    get = _passes(scan, topics, stride, max_samples, fields, names, counts)
    grown: dict[int, _Grow] = {}
    last: dict[int, Columns] = {}
    for buf, records, channels in scan.blocks():
        for channel_id in np.unique(channels).tolist():
            tp = get(channel_id)
            if tp is None:
                continue
            cols = tp.columns(*tp.take(buf, records[channels == channel_id]))
            acc = grown.get(channel_id)
            if acc is None:
                total = (counts or {}).get(tp.topic, 0)
                acc = grown[channel_id] = _Grow(-(-total // tp.stride) + 16 if total else 1024)
            acc.append(cols)
            last[channel_id] = cols
    out = RunColumns()
    for channel_id in scan.channels:
        tp = get(channel_id)
        if tp is None:
            continue
        if channel_id in grown:
            arrays = grown[channel_id].finish()
            names_ = (
                tp.decoder.names if tp.type_name == cdr.WRENCH_STAMPED else last[channel_id].names
            )
        else:
            arrays = {'log_ns': np.empty(0, np.int64), 't_ns': np.empty(0, np.int64)}
            names_ = ()
        log = arrays['log_ns']
        if log.size > 1 and (np.diff(log) < 0).any():
            order = np.argsort(log, kind='stable')
            arrays = {name: arr[order] for name, arr in arrays.items()}
        out[tp.topic] = Columns(
            topic=tp.topic, type_name=tp.type_name, names=names_, count=tp.count, **arrays
        )
    out.complete = scan.complete
    out.stop_reason = scan.stop_reason
    out.bytes_read = scan.bytes_read
    out.metadata = scan.metadata
    return out


def recover_summary(path: str | os.PathLike) -> Recovery:
    """Count what a recording holds, finalised or not, in one non-seeking pass.

    For a file cut short (a killed run's ``.part``, a copy interrupted by a full disk) it
    counts the messages up to the last complete record, including the complete records of
    the cut chunk, and says where the file ends; nothing is decoded.
    """
    scan = _Scan(path, allow_truncated=True)
    per_channel: dict[int, int] = {}
    for _buf, _records, channels in scan.blocks():
        ids, n = np.unique(channels, return_counts=True)
        for channel_id, count in zip(ids.tolist(), n.tolist(), strict=True):
            per_channel[channel_id] = per_channel.get(channel_id, 0) + count
    messages = {topic: per_channel.get(cid, 0) for cid, (topic, _) in scan.channels.items()}
    return Recovery(
        path=scan.path,
        complete=scan.complete,
        stop_reason=scan.stop_reason,
        bytes_read=scan.bytes_read,
        file_size=scan.file_size,
        messages=messages,
        channels={topic: scan.type_of(cid) for cid, (topic, _) in scan.channels.items()},
    )

"""Reading run recordings (`ucm_bringup.mcap_writer`): whole, as messages, or as columns.

Two kinds of read:

- through the `mcap` library's seeking reader, for finalised files: `read_channels` (the
  summary), `read_metadata`, `iter_raw` (CDR bytes in log-time order) and `read_run` (rclpy
  messages);
- streaming, without rclpy or message objects (docs/messages.md, "Fast CDR encoding and
  streaming reads"): `read_columns` and `iter_batches` decode JointState, WrenchStamped and
  Clock into numpy columns (`ucm_msgs_py.cdr`) in one non-seeking pass (`Scan`), which
  also reads a file cut short up to its last complete record (``allow_truncated``).

A file whose bytes are not those written is refused with `DamagedRecordingError`: every
chunk and the data section carry a CRC, the summary its own (`check_summary`). Counting and
salvaging what a cut or damaged file holds: `ucm_bringup.mcap_recovery`.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
import os
from pathlib import Path
import struct
from typing import Any
import zlib

from mcap import records as mcap_records
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import make_reader
import numpy as np

from ucm_bringup.mcap_layout import (
    CHUNK_HEAD,
    FOOTER,
    LARGEST_CHUNK,
    MAGIC,
    MESSAGE_HEADER_SIZE,
    OP_CHANNEL,
    OP_CHUNK,
    OP_DATA_END,
    OP_FOOTER,
    OP_MESSAGE,
    OP_MESSAGE_INDEX,
    OP_METADATA,
    OP_SCHEMA,
    RECORD_HEAD,
)
from ucm_msgs_py import cdr, schemas


class DamagedRecordingError(ValueError):
    """A recording whose bytes are not those that were written: a CRC (chunk, data section,
    summary) does not match, or its records do not parse. `what` says where, in one line."""

    def __init__(self, path: str | os.PathLike, what: str):
        super().__init__(f'{path} is damaged: {what}')
        self.path = Path(path)
        self.what = what


def ends_with_magic(stream) -> bool:
    """True if the file open in `stream` ends with the MCAP magic (as a finalised one does)."""
    size = stream.seek(0, os.SEEK_END)
    stream.seek(max(0, size - len(MAGIC)))
    return size >= 2 * len(MAGIC) and stream.read() == MAGIC


def check_summary(stream, path: str | os.PathLike) -> None:
    """Raise `DamagedRecordingError` unless the summary section and the footer of the finalised
    recording open in `stream` match the footer's summary CRC (0: none written)."""
    size = stream.seek(0, os.SEEK_END)
    if size < len(MAGIC) + FOOTER.size + len(MAGIC):
        raise DamagedRecordingError(path, f'{size} bytes: too short for a finalised MCAP file')
    stream.seek(size - len(MAGIC) - FOOTER.size)
    footer = stream.read(FOOTER.size)
    op, length, summary_start, _offsets, crc = FOOTER.unpack(footer)
    footer_at = size - len(MAGIC) - FOOTER.size
    if op != Opcode.FOOTER or length != FOOTER.size - 9 or summary_start > footer_at:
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
    ``sensor_msgs.msg.JointState``); a type without one (``tf2_msgs/msg/TFMessage``, no
    wheel: `ucm_msgs_py.schemas.VENDORED`) is decoded by rosbags' Jazzy type store.
    """
    data: dict[str, list[tuple[int, Any]]] = {}
    decoders: dict[str, Any] = {}
    for topic, type_name, log_ns, _pub_ns, raw in iter_raw(path, topics):
        decode = decoders.get(type_name) or decoders.setdefault(type_name, _decoder(type_name))
        data.setdefault(topic, []).append((log_ns, decode(raw)))
    return RunData(topics=data, metadata=read_metadata(path), channels=read_channels(path))


def _decoder(type_name: str):
    """``decode(cdr_bytes) -> message`` of `type_name`: rclpy's, else rosbags' (Jazzy)."""
    from rclpy.serialization import deserialize_message

    try:
        cls = schemas.message_class(type_name)
    except ValueError:
        from rosbags.typesys import Stores, get_typestore

        store = get_typestore(Stores.ROS2_JAZZY)
        return lambda raw: store.deserialize_cdr(raw, type_name)
    return lambda raw: deserialize_message(raw, cls)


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


class Scan:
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
                stream.seek(max(0, self.file_size - len(MAGIC)))
                if self.file_size < 2 * len(MAGIC) or stream.read() != MAGIC:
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
            if need is None or need > LARGEST_CHUNK:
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
            if stream.read(len(MAGIC)) != MAGIC:
                raise ValueError(f'`path` {self.path} is not an MCAP file')
            pos = len(MAGIC)
            self.bytes_read = pos
            read = stream.read
            crc = zlib.crc32(MAGIC)
            pending = None  # a chunk waits for the message indexes that follow it
            while True:
                head = read(9)
                if len(head) < 9:
                    self.stop_reason = f'end of file at byte {pos + len(head)}, no DataEnd record'
                    self._check_ended(pos)
                    break
                op, length = RECORD_HEAD.unpack(head)
                body = read(min(length, self.file_size))
                if len(body) < length:
                    self.stop_reason = (
                        f'end of file inside a record (opcode 0x{op:02x}) at byte {pos}'
                    )
                    self._check_ended(pos)
                    if pending is not None:
                        yield pending
                        pending = None
                    if op == OP_CHUNK and self.allow_truncated:
                        yield ('chunk', body, {'indexed': [], 'partial': True, 'at': pos})
                    break
                if op == OP_FOOTER or (op == OP_DATA_END and length != 4):
                    self._check_ended(pos)  # a finalised file's data end with DataEnd
                if op == OP_DATA_END:
                    self._check_data_crc(body, crc, pos)
                else:
                    crc = zlib.crc32(body, zlib.crc32(head, crc))
                at, pos = pos, pos + 9 + length
                if op == OP_MESSAGE_INDEX:
                    if pending is not None and length >= 6:
                        pairs = np.frombuffer(body, '<u8', (length - 6) // 8, 6)
                        pending[2]['indexed'].append(pairs[1::2])
                    self.bytes_read = pos
                    continue
                if pending is not None:
                    yield pending
                    pending = None
                if op == OP_CHUNK:
                    pending = ('chunk', body, {'indexed': [], 'partial': False, 'at': at})
                elif op == OP_MESSAGE:
                    yield ('message', head + body, {'partial': False})
                elif op in (OP_SCHEMA, OP_CHANNEL, OP_METADATA):
                    self._parse_outside_chunks(op, body, at)
                self.bytes_read = pos
                if op in (OP_DATA_END, OP_FOOTER):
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
            if op == OP_METADATA:
                record = mcap_records.Metadata.read(_stream_of(body))
                self.metadata[record.name] = dict(record.metadata)
            else:
                self._definition(op, body)
        except (McapError, ValueError, EOFError, struct.error) as exc:
            raise DamagedRecordingError(
                self.path, f'the record at byte {at} does not parse ({type(exc).__name__})'
            ) from None

    def _definition(self, op: int, body) -> None:
        if op == OP_SCHEMA:
            schema = mcap_records.Schema.read(_stream_of(body))
            self.schemas[schema.id] = schema.name
        else:
            channel = mcap_records.Channel.read(_stream_of(body))
            self.channels[channel.id] = (channel.topic, channel.schema_id)

    def _chunk_into(self, body: bytes, target: np.ndarray, extra: dict) -> np.ndarray:
        """Decompress a chunk record's records into `target`; return the filled part."""
        _start, _end, size, crc, name_len = CHUNK_HEAD.unpack_from(body, 0)
        name = bytes(body[CHUNK_HEAD.size : CHUNK_HEAD.size + name_len])
        begin = CHUNK_HEAD.size + name_len + 8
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
        if offsets.size == 0 or int(offsets[-1]) + MESSAGE_HEADER_SIZE > buf.size:
            return None
        offsets = offsets.astype(np.int64)
        if (buf[offsets] != OP_MESSAGE).any():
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
        unpack = RECORD_HEAD.unpack_from
        while pos + 9 <= end:
            op, length = unpack(buf, pos)
            nxt = pos + 9 + length
            if nxt > end:
                if not partial:
                    raise DamagedRecordingError(self.path, 'a record overruns its chunk')
                break
            if op == OP_MESSAGE:
                starts.append(pos)
            elif op in (OP_SCHEMA, OP_CHANNEL):
                self._definition(op, buf[pos + 9 : nxt].tobytes())
            pos = nxt
        return starts


def _chunk_size(body: bytes) -> int | None:
    """Uncompressed size of a chunk record's records (None if its header is cut)."""
    if len(body) < CHUNK_HEAD.size:
        return None
    _start, _end, size, _crc, name_len = CHUNK_HEAD.unpack_from(body, 0)
    if len(body) < CHUNK_HEAD.size + name_len + 8:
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
        heads = cdr.gather_rows(buf, records, MESSAGE_HEADER_SIZE)
        sizes = heads[:, 1:9].copy().view('<u8')[:, 0].astype(np.int64) - 22
        log = heads[:, 15:23].copy().view('<u8')[:, 0].astype(np.int64)
        starts = records + MESSAGE_HEADER_SIZE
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


def _passes(scan: Scan, topics, stride, max_samples, fields, names, counts) -> dict:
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
    scan = Scan(path, allow_truncated)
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


def _counts_for(scan: Scan, max_samples) -> dict[str, int] | None:
    """Message counts per topic, needed to turn `max_samples` into a stride."""
    if max_samples is None:
        return None
    counts = _summary_counts(scan.path)
    if counts is None:  # no summary: count in a first pass
        counts = count_messages(Scan(scan.path, allow_truncated=True))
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
    scan = Scan(path, allow_truncated)
    counts = _summary_counts(scan.path)  # to size the arrays once (None if truncated)
    if max_samples is not None and counts is None:
        counts = count_messages(Scan(scan.path, allow_truncated=True))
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


def count_messages(scan: Scan) -> dict[str, int]:
    """Messages per topic that the pass `scan` meets (it runs here; nothing is decoded)."""
    per_channel: dict[int, int] = {}
    for _buf, _records, channels in scan.blocks():
        ids, n = np.unique(channels, return_counts=True)
        for channel_id, count in zip(ids.tolist(), n.tolist(), strict=True):
            per_channel[channel_id] = per_channel.get(channel_id, 0) + count
    return {topic: per_channel.get(cid, 0) for cid, (topic, _) in scan.channels.items()}

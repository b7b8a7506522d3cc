"""What a cut or damaged MCAP recording holds, and its salvage (``ucm recover``).

A recorder killed with SIGKILL (or a full disk, a power cut) leaves ``RUN.mcap.part``: the
header, schemas, channels, metadata and every complete chunk, but no summary or footer, so
seeking readers (`ucm_bringup.mcap_reader.read_run`, mcap_ros2, rosbags) refuse it; a disk
or a copy can also change bytes of a finalised one. `recover_summary` counts what such a
file holds (the streaming reader's pass, `ucm_bringup.mcap_reader.Scan`); `is_finalised`
says whether seeking readers accept it. `salvage` reads the file front to back,
record by record (records parsed with `mcap`'s `StreamReader`), checks every chunk against
its CRC, and writes what is intact into a finalised recording with `RunWriter` (channels
keep their offered QoS and type hash, metadata records are copied, the ``rosbag2`` record
is rebuilt). Memory: one chunk (the file is mapped, not read whole).

- A chunk that does not decompress or fails its CRC is left out; the message indexes that
  follow it say what it held (`Salvage.damage`), and reading goes on after them.
- A record whose length is damaged loses the way through the file: reading resumes at the
  next chunk that verifies (its header fits its length and its CRC matches).
- The last chunk of a cut file is kept as far as its compressed bytes go (zstd and lz4
  decompress a prefix; it has no CRC to check).
- A finalised file's channels come from its summary too (when the summary's CRC matches), so
  a damaged first chunk (where the writer puts schemas and channels) loses only its own
  messages.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from io import BytesIO
import mmap
import os
from pathlib import Path
import struct
import zlib

from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from ucm_bringup.mcap_layout import CHUNK_HEAD, LARGEST_CHUNK, MAGIC, RECORD_HEAD
from ucm_bringup.mcap_reader import (
    DamagedRecordingError,
    Scan,
    check_summary,
    count_messages,
    ends_with_magic,
)
from ucm_bringup.mcap_writer import RunWriter
from ucm_msgs_py import qos as ucm_qos

#: what parsing a damaged record raises
_TRUNCATION = (McapError, EOFError, ValueError, OSError, IndexError, KeyError, struct.error)
_U64 = struct.Struct('<Q')
_U32 = struct.Struct('<I')
_COMPRESSIONS = (b'zstd', b'lz4', b'')
#: the record lengths of DataEnd and Footer
_CLOSING = {Opcode.DATA_END: 4, Opcode.FOOTER: 20}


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


def recover_summary(path: str | os.PathLike) -> Recovery:
    """Count what a recording holds, finalised or not, in one non-seeking pass.

    For a file cut short (a killed run's ``.part``, a copy interrupted by a full disk) it
    counts the messages up to the last complete record, including the complete records of
    the cut chunk, and says where the file ends; nothing is decoded.
    """
    scan = Scan(path, allow_truncated=True)
    messages = count_messages(scan)
    return Recovery(
        path=scan.path,
        complete=scan.complete,
        stop_reason=scan.stop_reason,
        bytes_read=scan.bytes_read,
        file_size=scan.file_size,
        messages=messages,
        channels={topic: scan.type_of(cid) for cid, (topic, _) in scan.channels.items()},
    )


@dataclass
class Salvage:
    """What `salvage` found in a recording."""

    source: Path
    messages: int = 0
    per_topic: dict[str, int] = field(default_factory=dict)
    metadata: list[str] = field(default_factory=list)
    first_ns: int | None = None
    last_ns: int | None = None
    complete: bool = False  #: the end of the data section was reached
    stopped: str = ''  #: why reading stopped early
    size: int = 0  #: bytes in the source
    skipped: list[str] = field(default_factory=list)  #: channels that could not be copied
    #: each damaged part of the file and what was lost with it, one phrase each
    damage: list[str] = field(default_factory=list)

    def describe(self) -> str:
        """One line: how much was recovered, up to which sim time, what was lost."""
        damaged = f'; damaged: {"; ".join(self.damage)}' if self.damage else ''
        if not self.messages:
            return f'{self.source} holds no messages ({self.stopped or "empty"}){damaged}'
        topics = ', '.join(f'{t}: {n}' for t, n in self.per_topic.items())
        span = f'sim time t = {self.first_ns * 1e-9:.6g} .. {self.last_ns * 1e-9:.6g} s'
        if self.complete:
            end = 'the file was complete' if not self.damage else 'read to the end of the file'
        else:
            end = f'then {self.stopped}'
        skipped = f'; not copied: {", ".join(self.skipped)}' if self.skipped else ''
        return f'recovered {self.messages} messages ({topics}), {span}{damaged}; {end}{skipped}'


def is_finalised(path: str | os.PathLike) -> bool:
    """True if `path` is an MCAP file with a readable summary (seeking readers accept it)."""
    try:
        with open(path, 'rb') as stream:
            if not ends_with_magic(stream):
                return False
            stream.seek(0)  # ends_with_magic leaves the stream at the end
            return make_reader(stream).get_summary() is not None
    except Exception:
        return False


def _one_record(raw: bytes):
    """Parse one complete record (opcode, length, body) with mcap's own readers."""
    reader = StreamReader(BytesIO(raw), skip_magic=True, emit_chunks=True, record_size_limit=None)
    return next(iter(reader.records), None)


def _records_of(data: bytes) -> tuple[list, bool]:
    """The complete records in `data` (a chunk's records); True if `data` ended cleanly."""
    out, pos = [], 0
    while pos + 9 <= len(data):
        (length,) = _U64.unpack_from(data, pos + 1)
        if pos + 9 + length > len(data):
            return out, False
        record = _one_record(data[pos : pos + 9 + length])
        if record is not None:
            out.append(record)
        pos += 9 + length
    return out, pos == len(data)


def _decompress(compression: bytes, data: bytes, size: int | None) -> bytes:
    """A chunk's records; `size` None: a chunk cut short, decompressed as far as it goes."""
    if compression == b'zstd':
        import zstandard

        if size is None:
            return zstandard.ZstdDecompressor().decompressobj().decompress(data)
        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if compression == b'lz4':
        import lz4.frame

        if size is None:
            return lz4.frame.LZ4FrameDecompressor().decompress(data)
        return lz4.frame.decompress(data)
    return data


@dataclass
class _ChunkHead:
    """The fields of a chunk record that locate and check its records."""

    start_ns: int
    end_ns: int
    size: int
    crc: int
    compression: bytes
    records_at: int  #: file offset of the compressed records
    end: int  #: file offset just after the records (where the chunk ends by its own fields)


def _chunk_head(mm, pos: int) -> _ChunkHead | None:
    """The header of the chunk record at `pos`, None if it is cut or makes no sense."""
    at = pos + 9
    if at + CHUNK_HEAD.size > len(mm):
        return None
    start, end, size, crc, name_len = CHUNK_HEAD.unpack_from(mm, at)
    name_at = at + CHUNK_HEAD.size
    if name_len > 4 or name_at + name_len + 8 > len(mm) or size > LARGEST_CHUNK:
        return None
    name = bytes(mm[name_at : name_at + name_len])
    if name not in _COMPRESSIONS:
        return None
    (records_len,) = _U64.unpack_from(mm, name_at + name_len)
    records_at = name_at + name_len + 8
    return _ChunkHead(start, end, size, crc, name, records_at, records_at + records_len)


class _Walk:
    """One pass over a mapped MCAP file: its intact records in file order (chunks opened),
    the damage met on the way in ``report.damage``.

    Only chunks carry a CRC. The records between two chunks (message indexes, metadata) are
    trusted when the record lengths lead from a chunk that verifies to the next one (or to
    DataEnd, or to the end of a cut file): they wait in `pending` until then. A walk that
    loses its way drops them and resumes at the first chunk after the last one that verified.
    """

    def __init__(self, mm, report: Salvage, finalised: bool) -> None:
        self.mm = mm
        self.size = len(mm)
        self.report = report
        self.finalised = finalised  #: the file ends with a footer: no record may be cut
        self.topics: dict[int, str] = {}
        self.crc: int | None = zlib.crc32(MAGIC)  # data section CRC; None after damage
        self.chunked = False  #: a chunk was met
        self.last_good = len(MAGIC)  #: where the last chunk that verified ends
        self.pending: list = []  #: records after that chunk, not yet trusted

    def records(self) -> Iterator[object]:
        pos: int | None = len(MAGIC)
        while pos is not None:
            pos = yield from self._step(pos)
        yield from self._trusted()

    def _trusted(self) -> list:
        out, self.pending = self.pending, []
        return out

    def _step(self, pos: int):
        """Yield the record(s) at `pos`; return where the next record starts (None: stop)."""
        if pos + 9 > self.size:
            self.report.stopped = 'end of file' if pos == self.size else 'a record cut short'
            return None
        opcode, length = RECORD_HEAD.unpack_from(self.mm, pos)
        if opcode == Opcode.CHUNK:
            return (yield from self._chunk(pos, length))
        end = pos + 9 + length
        if end > self.size:
            if self.finalised:
                return self._lost_way(pos, 'its length runs past the end of the file')
            self._cut(pos, length, [])
            return None
        head = _chunk_head(self.mm, pos)
        if head is not None and head.end == end and head.crc and self._verified(head)[0]:
            self.report.damage.append(f'the opcode of the chunk record at byte {pos} (its '
                                      'messages are intact)')  # fmt: skip
            self.crc = None
            return (yield from self._chunk(pos, length))
        raw = self.mm[pos:end]
        if opcode in (Opcode.DATA_END, Opcode.FOOTER) and length != _CLOSING[opcode]:
            return self._lost_way(pos, 'a DataEnd or Footer opcode with a wrong length')
        if opcode == Opcode.DATA_END:
            self._check_data_section(raw, pos)
            self.report.complete = True
            return None
        if opcode == Opcode.MESSAGE and self.chunked:
            # only chunks carry a CRC: in a chunked file this is most likely another record
            # with a damaged opcode (a message index), never a message to copy
            return self._lost_way(pos, 'a message record outside the chunks of a chunked file')
        try:
            record = _one_record(raw)
        except _TRUNCATION as exc:
            return self._lost_way(pos, f'it does not parse ({type(exc).__name__})')
        if opcode == Opcode.FOOTER:  # a file without DataEnd ends here, else it is damage
            if end + len(MAGIC) != self.size:
                return self._lost_way(pos, 'a Footer opcode before the end of the file')
            self.report.complete = True
            return None
        self._covered(raw)
        if isinstance(record, Channel):
            self.topics[record.id] = record.topic
        if record is not None:
            self.pending.append(record)
            if not self.chunked:  # no chunk to anchor trust to (yet): take it as it is
                yield from self._trusted()
        return end

    def _covered(self, raw) -> None:
        if self.crc is not None:
            self.crc = zlib.crc32(raw, self.crc)

    def _chunk(self, pos: int, length: int):
        self.chunked = True
        head = _chunk_head(self.mm, pos)
        end = pos + 9 + length
        if head is None or head.end > self.size:
            if not self.finalised and end > self.size:  # the chunk the file ends in
                kept = self._cut_chunk(head)
                yield from self._trusted()
                yield from kept
                self._cut(pos, length, kept)
                return None
            if end > self.size:
                return self._lost_way(pos, 'a chunk whose length runs past the end of the file')
            self._count_lost(pos, None, 'has a header that does not parse', end)
            return self._after_indexes(end)
        records, why = self._verified(head)
        if records is None:
            self._count_lost(pos, head, why, end if end == head.end else None)
            return self._after_indexes(end) if end == head.end else self._resync(pos)
        self._covered(self.mm[pos : head.end])
        for record in records:
            if isinstance(record, Channel):
                self.topics[record.id] = record.topic
        yield from self._trusted()
        yield from records
        self.last_good = head.end
        if end != head.end:  # which of the two lengths is right is not known: resync
            self.report.damage.append(
                f'the lengths of the chunk record at byte {pos} disagree (its messages are intact)'
            )
            self.crc = None
            return self._resync(pos)
        return head.end

    def _verified(self, head: _ChunkHead) -> tuple[list | None, str]:
        """The records of a complete chunk if they decompress and match its CRC."""
        try:
            data = _decompress(
                head.compression, bytes(self.mm[head.records_at : head.end]), head.size
            )
        except Exception as exc:  # zstd/lz4 errors of a damaged frame
            return None, f'does not decompress: {type(exc).__name__}'
        if len(data) != head.size:
            return None, f'holds {len(data)} bytes, its header says {head.size}'
        if head.crc and zlib.crc32(data) != head.crc:
            return None, 'fails its CRC'
        try:
            records, clean = _records_of(data)
        except _TRUNCATION as exc:
            return None, f'its records do not parse ({type(exc).__name__})'
        return (records, '') if clean else (None, 'its records do not fill it')

    def _cut(self, pos: int, length: int, kept: list) -> None:
        self.report.stopped = (
            f'the file ends inside a record at byte {self.size} (record of {length} bytes '
            f'from byte {pos}; {len(kept)} records of it recovered)'
        )

    def _cut_chunk(self, head: _ChunkHead | None) -> list:
        """The records of the chunk a cut file ends in, as far as its bytes decompress."""
        if head is None:
            return []
        try:
            data = _decompress(head.compression, bytes(self.mm[head.records_at :]), None)
            return _records_of(data)[0]
        except Exception:  # a cut frame may not decode at all
            return []

    def _count_lost(self, pos: int, head: _ChunkHead | None, why: str, indexes_at: int | None):
        """Record the damaged chunk at `pos` with what its message indexes say it held."""
        counts: dict[str, int] = {}
        at = indexes_at
        while at is not None and at + 9 + 6 <= self.size:
            opcode, length = RECORD_HEAD.unpack_from(self.mm, at)
            if opcode != Opcode.MESSAGE_INDEX or at + 9 + length > self.size or length < 6:
                break
            (channel,) = struct.unpack_from('<H', self.mm, at + 9)
            topic = self.topics.get(channel, f'channel {channel}')
            counts[topic] = counts.get(topic, 0) + (length - 6) // 16
            at += 9 + length
        held = ', '.join(f'{t}: {n}' for t, n in counts.items()) or 'messages not known'
        span = ''
        if head is not None:
            span = f', sim time t = {head.start_ns * 1e-9:.6g} .. {head.end_ns * 1e-9:.6g} s'
        self.report.damage.append(f'the chunk at byte {pos} {why}: lost {held}{span}')
        self.crc = None

    def _after_indexes(self, at: int) -> int:
        """The position after the message index records that follow a chunk."""
        while at + 9 <= self.size:
            opcode, length = RECORD_HEAD.unpack_from(self.mm, at)
            if opcode != Opcode.MESSAGE_INDEX or at + 9 + length > self.size:
                break
            at += 9 + length
        return at

    def _lost_way(self, pos: int, why: str) -> int | None:
        self.report.damage.append(f'the record at byte {pos} ({why})')
        self.crc = None
        self.pending = []  # the lengths that led here are not to be trusted
        return self._resync(self.last_good)

    def _resync(self, pos: int) -> int | None:
        """The next chunk from `pos` on whose header fits its length and whose CRC matches;
        None (and `report.stopped`) if there is none."""
        at = self.mm.find(b'\x06', pos)
        while at != -1:
            head = _chunk_head(self.mm, at)
            if head is not None and head.crc and head.end <= self.size:
                (length,) = _U64.unpack_from(self.mm, at + 1)
                if at + 9 + length == head.end and self._verified(head)[0] is not None:
                    if at > pos:
                        self.report.damage.append(f'bytes {pos} .. {at} skipped, unreadable')
                    return at
            at = self.mm.find(b'\x06', at + 1)
        self.report.stopped = f'no readable chunk after byte {pos}: the rest is lost'
        return None

    def _check_data_section(self, raw: bytes, pos: int) -> None:
        """A record outside the chunks (metadata, message index) is covered only by the
        data section CRC of DataEnd."""
        expected = _U32.unpack_from(raw, 9)[0] if len(raw) >= 13 else 0
        if self.crc is not None and expected and expected != self.crc:
            self.report.damage.append(
                f'the data section fails its CRC (bytes 0 .. {pos}): a record outside the '
                'chunks (header, metadata or message index); the messages are intact (chunk '
                'CRCs), the metadata copied may not be'
            )


def _summary_definitions(stream, src: Path, report: Salvage) -> list:
    """The schemas and channels of the summary of a finalised `src`, if its CRC matches
    (else the damage is reported and the copy's summary is rebuilt from the data)."""
    try:
        check_summary(stream, src)
        stream.seek(0)
        summary = make_reader(stream).get_summary()
    except DamagedRecordingError as exc:
        report.damage.append(f'{exc.what} (rebuilt in the copy)')
        return []
    except _TRUNCATION:
        report.damage.append('the summary does not parse (rebuilt in the copy)')
        return []
    if summary is None:
        return []
    return [*summary.schemas.values(), *summary.channels.values()]


def iter_records(path: str | os.PathLike, report: Salvage) -> Iterator[object]:
    """The intact records of `path`: for a finalised file the schemas and channels of its
    summary first, then the records in file order, chunks opened; `report` says what was
    damaged and why reading ended."""
    with open(path, 'rb') as stream:
        finalised = ends_with_magic(stream)
        definitions = _summary_definitions(stream, Path(path), report) if finalised else []
        yield from definitions
        with mmap.mmap(stream.fileno(), 0, access=mmap.ACCESS_READ) as mm:
            walk = _Walk(mm, report, finalised)
            walk.topics.update({c.id: c.topic for c in definitions if isinstance(c, Channel)})
            yield from walk.records()
    if report.complete and not finalised:  # a finalised file whose end is damaged or cut
        report.damage.append('its footer or closing magic (rebuilt in the copy)')


def _copy(records, writer, report: Salvage) -> None:
    """Write the messages and metadata of `records` with `writer`, counting into `report`
    (a channel met twice, in the summary and in the data, is the first one)."""
    schemas: dict[int, Schema] = {}
    channels: dict[int, tuple[str, str] | None] = {}
    orphans: dict[int, int] = {}  # messages whose channel record was lost
    for record in records:
        if isinstance(record, Schema):
            schemas.setdefault(record.id, record)
        elif isinstance(record, Channel) and record.id not in channels:
            schema = schemas.get(record.schema_id)
            type_name = schema.name if schema is not None else ''
            try:
                offered = ucm_qos.qos_from_rosbag2_yaml(
                    record.metadata.get('offered_qos_profiles', '')
                )
                writer.register(record.topic, type_name, offered or None)
                channels[record.id] = (record.topic, type_name)
            except Exception as exc:  # a type this installation does not know
                channels[record.id] = None
                report.skipped.append(f'{record.topic} ({type_name}: {exc})')
        elif isinstance(record, Message):
            if record.channel_id in channels:
                _write_message(writer, channels[record.channel_id], record, report)
            else:
                orphans[record.channel_id] = orphans.get(record.channel_id, 0) + 1
        elif isinstance(record, Metadata) and record.name != 'rosbag2':
            writer.add_metadata(record.name, dict(record.metadata))
            report.metadata.append(record.name)
    for channel_id, n in orphans.items():
        report.skipped.append(f'{n} messages of channel {channel_id} (its record was lost)')


def _write_message(writer, target: tuple[str, str] | None, record: Message, report) -> None:
    if target is None:
        return
    topic, type_name = target
    writer.write_serialized(
        topic, type_name, record.data, record.log_time, record.publish_time, record.sequence
    )
    report.messages += 1
    report.per_topic[topic] = report.per_topic.get(topic, 0) + 1
    if report.first_ns is None or record.log_time < report.first_ns:
        report.first_ns = record.log_time
    report.last_ns = max(report.last_ns or 0, record.log_time)


def salvage(path: str | os.PathLike, out: str | os.PathLike) -> Salvage:
    """Copy every intact message and metadata record of `path` into the finalised `out`.

    Raises
    ------
    ValueError
        One line if `path` is not an MCAP file at all or holds no intact message.
    """
    src, out = Path(path), Path(out)
    if out.resolve() == src.resolve():
        raise ValueError(f'`--out` {out} is the file being recovered')
    report = Salvage(src, size=src.stat().st_size)
    with open(src, 'rb') as stream:
        magic = stream.read(8)
    if magic != MAGIC:
        what = 'an empty file' if not magic else 'not an MCAP file'
        raise ValueError(f'`RUN` {src} is {what}: nothing to recover')
    # RunWriter streams into <name>.part: never the source (``X.mcap.part`` -> ``X.mcap``)
    staging = out.with_name(out.name + '.recovering')
    writer = RunWriter(staging)
    with writer:
        _copy(iter_records(src, report), writer, report)
        if not report.messages:
            writer.close()
            staging.unlink(missing_ok=True)
            raise ValueError(f'`RUN` {src}: {report.describe()}')
    os.replace(staging, out)
    return report


def default_output(src: Path) -> Path:
    """``RUN.mcap.part`` -> ``RUN.mcap``; anything else -> ``<stem>.recovered.mcap``."""
    if src.name.endswith('.part'):
        return src.with_name(src.name[: -len('.part')])
    return src.with_name(f'{src.stem}.recovered.mcap')

"""Salvage what an unfinalised or truncated MCAP recording holds (``ucm recover``).

A recorder killed with SIGKILL (or a full disk, a power cut) leaves ``RUN.mcap.part``: the
header, schemas, channels, metadata and every complete chunk, but no summary or footer, so
seeking readers (`ucm_bringup.mcap_io.read_run`, mcap_ros2, rosbags) refuse it. `salvage`
reads it front to back, record by record (parsed with `mcap`'s non-seeking `StreamReader`,
chunks decompressed as a whole), and the last, cut chunk as far as its compressed bytes go
(zstd and lz4 decompress a prefix), keeps every complete record, and writes them into a
finalised recording with `RunWriter` (channels keep their offered QoS and type hash,
metadata records are copied, the ``rosbag2`` record is rebuilt). Memory: one chunk.

Hook: `iter_records` is the only reader here; a streaming, truncation-tolerant reader in
`ucm_bringup.mcap_io` can replace it without changing `salvage`.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from io import BytesIO
import os
from pathlib import Path
import struct

from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

#: what parsing a damaged record raises
_TRUNCATION = (McapError, EOFError, ValueError, OSError, IndexError, KeyError, struct.error)
_U64 = struct.Struct('<Q')
_U32 = struct.Struct('<I')


@dataclass
class Salvage:
    """What `salvage` found in a recording."""

    source: Path
    messages: int = 0
    per_topic: dict[str, int] = field(default_factory=dict)
    metadata: list[str] = field(default_factory=list)
    first_ns: int | None = None
    last_ns: int | None = None
    complete: bool = False  #: the footer was reached (the file was finalised)
    stopped: str = ''  #: why reading stopped early
    size: int = 0  #: bytes in the source
    skipped: list[str] = field(default_factory=list)  #: channels that could not be copied

    def describe(self) -> str:
        """One line: how much was recovered, up to which sim time, what was lost."""
        if not self.messages:
            return f'{self.source} holds no messages ({self.stopped or "empty"})'
        topics = ', '.join(f'{t}: {n}' for t, n in self.per_topic.items())
        span = f'sim time t = {self.first_ns * 1e-9:.6g} .. {self.last_ns * 1e-9:.6g} s'
        end = 'the file was complete' if self.complete else f'then {self.stopped}'
        skipped = f'; not copied: {", ".join(self.skipped)}' if self.skipped else ''
        return f'recovered {self.messages} messages ({topics}), {span}; {end}{skipped}'


def is_finalised(path: str | os.PathLike) -> bool:
    """True if `path` is an MCAP file with a readable summary (seeking readers accept it)."""
    from mcap.reader import make_reader

    try:
        with open(path, 'rb') as stream:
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


def _partial_chunk(body: bytes) -> list:
    """The messages of a chunk cut short: decompress what is there, keep whole records."""
    if len(body) < 32:
        return []
    (name_len,) = _U32.unpack_from(body, 28)
    compression = body[32 : 32 + name_len].decode()
    data = body[32 + name_len + 8 :]
    if compression == 'zstd':
        import zstandard

        data = zstandard.ZstdDecompressor().decompressobj().decompress(data)
    elif compression == 'lz4':
        import lz4.frame

        data = lz4.frame.LZ4FrameDecompressor().decompress(data)
    elif compression:
        return []
    return _records_of(data)[0]


def iter_records(path: str | os.PathLike, report: Salvage) -> Iterator[object]:
    """The readable records of `path` in file order, chunks opened; a chunk cut short
    gives the messages it holds up to the cut; `report.stopped` says why reading ended."""
    with open(path, 'rb') as stream:
        stream.seek(8)  # magic, checked by the caller
        while True:
            head = stream.read(9)
            if len(head) < 9:
                report.stopped = 'end of file' if not head else 'a record cut short'
                return
            opcode, length = head[0], _U64.unpack_from(head, 1)[0]
            start = stream.tell() - 9
            body = stream.read(min(length, report.size))
            if len(body) < length:
                kept = _partial_chunk(body) if opcode == Opcode.CHUNK else []
                yield from kept
                report.stopped = (
                    f'the file ends inside a record at byte {report.size} (record of {length} '
                    f'bytes from byte {start}; {len(kept)} records of it recovered)'
                )
                return
            try:
                record = _one_record(head + body)
                if isinstance(record, Chunk):
                    records, _ = _records_of(_chunk_data(record))
                    yield from records
                    continue
            except _TRUNCATION as exc:
                report.stopped = f'an unreadable record at byte {start} ({type(exc).__name__})'
                return
            if record is not None:
                yield record
            if isinstance(record, Footer):
                report.complete = True
                return


def _chunk_data(chunk: Chunk) -> bytes:
    if chunk.compression == 'zstd':
        import zstandard

        return zstandard.ZstdDecompressor().decompress(
            chunk.data, max_output_size=chunk.uncompressed_size
        )
    if chunk.compression == 'lz4':
        import lz4.frame

        return lz4.frame.decompress(chunk.data)
    return chunk.data


def salvage(path: str | os.PathLike, out: str | os.PathLike) -> Salvage:
    """Copy every readable message and metadata record of `path` into the finalised `out`.

    Raises
    ------
    ValueError
        One line if `path` is not an MCAP file at all or holds no message.
    """
    from ucm_bringup.mcap_io import RunWriter
    from ucm_msgs_py import qos as ucm_qos

    src, out = Path(path), Path(out)
    if out.resolve() == src.resolve():
        raise ValueError(f'`--out` {out} is the file being recovered')
    report = Salvage(src, size=src.stat().st_size)
    with open(src, 'rb') as stream:
        magic = stream.read(8)
    if magic != b'\x89MCAP0\r\n':
        what = 'an empty file' if not magic else 'not an MCAP file'
        raise ValueError(f'`RUN` {src} is {what}: nothing to recover')
    schemas: dict[int, Schema] = {}
    channels: dict[int, tuple[str, str] | None] = {}
    # RunWriter streams into <name>.part: never the source (``X.mcap.part`` -> ``X.mcap``)
    staging = out.with_name(out.name + '.recovering')
    writer = RunWriter(staging)
    with writer:
        for record in iter_records(src, report):
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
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
                target = channels.get(record.channel_id)
                if target is None:
                    continue
                topic, type_name = target
                writer.write_serialized(
                    topic, type_name, record.data, record.log_time, record.publish_time,
                    record.sequence,
                )  # fmt: skip
                report.messages += 1
                report.per_topic[topic] = report.per_topic.get(topic, 0) + 1
                if report.first_ns is None or record.log_time < report.first_ns:
                    report.first_ns = record.log_time
                report.last_ns = max(report.last_ns or 0, record.log_time)
            elif isinstance(record, Metadata) and record.name != 'rosbag2':
                writer.add_metadata(record.name, dict(record.metadata))
                report.metadata.append(record.name)
        if not report.messages:
            writer.close()
            staging.unlink(missing_ok=True)
            raise ValueError(f'`RUN` {src} holds no readable message ({report.stopped})')
    os.replace(staging, out)
    return report


def default_output(src: Path) -> Path:
    """``RUN.mcap.part`` -> ``RUN.mcap``; anything else -> ``<stem>.recovered.mcap``."""
    if src.name.endswith('.part'):
        return src.with_name(src.name[: -len('.part')])
    return src.with_name(f'{src.stem}.recovered.mcap')

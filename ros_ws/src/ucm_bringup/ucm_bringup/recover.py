"""Salvage what an unfinalised or truncated MCAP recording holds (``ucm recover``).

A recorder killed with SIGKILL (or a full disk, a power cut) leaves ``RUN.mcap.part``: the
header, schemas, channels, metadata and every complete chunk, but no summary or footer, so
seeking readers (`ucm_bringup.mcap_io.read_run`, mcap_ros2, rosbags) refuse it. `salvage`
reads it front to back with `mcap`'s non-seeking `StreamReader` (records in file order, each
chunk decompressed as a whole), stops at the first incomplete record, and writes everything
before it into a finalised recording with `RunWriter` (channels keep their offered QoS and
type hash, metadata records are copied, the ``rosbag2`` record is rebuilt). Memory: one
chunk at a time.

Hook: `iter_records` is the only reader here; a streaming, truncation-tolerant reader in
`ucm_bringup.mcap_io` can replace it without changing `salvage`.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
import os
from pathlib import Path

from mcap.exceptions import McapError
from mcap.records import Channel, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

#: what a record stream of a cut file ends with (struct/EOF errors of a partial record)
_TRUNCATION = (McapError, EOFError, ValueError, OSError, IndexError, KeyError)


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


def iter_records(path: str | os.PathLike, report: Salvage) -> Iterator[object]:
    """The readable records of `path` in file order; `report.stopped` says why it ended."""
    with open(path, 'rb') as stream:
        try:
            for record in StreamReader(stream, record_size_limit=1 << 31).records:
                yield record
                if isinstance(record, Footer):
                    report.complete = True
                    return
        except _TRUNCATION as exc:
            where = stream.tell()
            report.stopped = (
                f'the rest was unreadable ({type(exc).__name__} at byte {where} of {report.size}'
                ', a record cut short)'
            )
            return
    report.stopped = report.stopped or 'end of file'


def salvage(path: str | os.PathLike, out: str | os.PathLike) -> Salvage:
    """Copy every readable message and metadata record of `path` into the finalised `out`.

    Raises
    ------
    ValueError
        One line if `path` is not an MCAP file at all or holds no message.
    """
    from ucm_bringup.mcap_io import RunWriter
    from ucm_msgs_py import qos as ucm_qos

    src = Path(path)
    report = Salvage(src, size=src.stat().st_size)
    with open(src, 'rb') as stream:
        magic = stream.read(8)
    if magic != b'\x89MCAP0\r\n':
        what = 'an empty file' if not magic else 'not an MCAP file'
        raise ValueError(f'`RUN` {src} is {what}: nothing to recover')
    schemas: dict[int, Schema] = {}
    channels: dict[int, tuple[str, str] | None] = {}
    writer = RunWriter(out)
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
            Path(out).unlink(missing_ok=True)
            raise ValueError(f'`RUN` {src} holds no readable message ({report.stopped})')
    return report


def default_output(src: Path) -> Path:
    """``RUN.mcap.part`` -> ``RUN.mcap``; anything else -> ``<stem>.recovered.mcap``."""
    if src.name.endswith('.part'):
        return src.with_name(src.name[: -len('.part')])
    return src.with_name(f'{src.stem}.recovered.mcap')

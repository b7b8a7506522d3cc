"""Issue 23, defect 6: damaged recordings are recognised, never read as if intact.

The issue's probe: a bit flipped in a finalised recording (byte 300 000) and ``ucm analyze``
exited 0 with numbers from the changed chunk, ``ucm recover`` said "the file was complete"
and wrote a copy with a freshly valid CRC over the changed message; at byte 538 448
``recover`` crashed with a ``ZstdError`` traceback. Now every chunk, the data section and the
summary are checked against their CRCs: ``analyze`` refuses in one line and points to
``ucm recover``, which copies the intact chunks (before and after the damage) and names what
was lost.
"""

from __future__ import annotations

import contextlib
import io
import json
from pathlib import Path
import re
import struct

from mcap.reader import make_reader
from mcap.stream_reader import StreamReader, breakup_chunk
import pytest

from ucm_bringup import cli
from ucm_bringup.embedded import run_embedded
from ucm_dynamics import scenarios

pytestmark = [pytest.mark.reliability]

_HEAD = struct.Struct('<BQ')


def _run_cli(*argv) -> tuple[int, str, str]:
    """``ucm ARGV`` in this process: exit code, stdout, stderr (a traceback fails the test)."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main([str(a) for a in argv])
    return code, out.getvalue(), err.getvalue()


def _messages(path: Path) -> list[tuple[str, int, int, bytes]]:
    """(topic, log time, publish time, data) of every message, in file order."""
    topics, out = {}, []
    with open(path, 'rb') as stream:
        for record in StreamReader(stream).records:
            if type(record).__name__ == 'Channel':
                topics[record.id] = record.topic
            elif type(record).__name__ == 'Message':
                out.append((topics[record.channel_id], record.log_time, record.publish_time,
                            record.data))  # fmt: skip
    return out


def _chunks(path: Path) -> list[tuple[int, int, set]]:
    """(first byte, end byte, its messages) of each chunk of a finalised recording."""
    out = []
    with open(path, 'rb') as stream:
        summary = make_reader(stream).get_summary()
        topics = {cid: ch.topic for cid, ch in summary.channels.items()}
        for index in summary.chunk_indexes:
            stream.seek(index.chunk_start_offset)
            raw = io.BytesIO(stream.read(index.chunk_length))
            chunk = next(iter(StreamReader(raw, skip_magic=True, emit_chunks=True).records))
            held = {(topics[m.channel_id], m.log_time, m.publish_time, m.data)
                    for m in breakup_chunk(chunk) if type(m).__name__ == 'Message'}  # fmt: skip
            out.append((index.chunk_start_offset, index.chunk_start_offset + index.chunk_length,
                        held))  # fmt: skip
    return out


def _structural_offsets(data: bytes) -> list[int]:
    """Bytes that hold the file together: each record's opcode and length, each chunk's
    header fields, the DataEnd record, the footer and the closing magic."""
    out, pos = [], 8
    while pos + 9 <= len(data):
        op, length = _HEAD.unpack_from(data, pos)
        out += [pos, pos + 1, pos + 3]
        if op == 0x06:  # start time, uncompressed size, CRC, name length, name, records length
            out += [pos + 9, pos + 25, pos + 33, pos + 37, pos + 41, pos + 45]
        if op == 0x0F:
            out += [pos + 9, pos + 12]
            break
        pos += 9 + length
    size = len(data)
    return [*out, size - 1, size - 8 - 4, size - 8 - 20, size - 8 - 29, (pos + size) // 2]


@pytest.fixture(scope='module')
def recording(tmp_path_factory):
    """A real finalised recording (embedded lattice run, 4 chunks) and its messages."""
    tmp = tmp_path_factory.mktemp('damaged')
    sc = scenarios.load('ex1_homogeneous', {'run.duration': 8.0})
    path = run_embedded(sc, tmp / 'intact.mcap')
    code, out, err = _run_cli('analyze', path, '--json')
    assert code == 0, err
    return path, _messages(path), json.loads(out)


def _decodes(data: bytes, first: int, end: int, offset: int) -> bool:
    """True if the chunk ``data[first:end]`` with the bit 0x10 of `offset` flipped still
    decompresses to records that match its CRC (mcap's own check)."""
    raw = bytearray(data[first:end])
    raw[offset - first] ^= 0x10
    chunk = next(iter(StreamReader(io.BytesIO(raw), skip_magic=True, emit_chunks=True).records))
    try:
        breakup_chunk(chunk, validate_crc=True)
    except Exception:
        return False
    return True


def _is_subsequence(part: list, whole: list) -> bool:
    items = iter(whole)
    return all(any(x == y for y in items) for x in part)


def test_every_bit_flip_is_refused_or_salvaged_without_a_changed_message(recording, tmp_path):
    """A loop over flipped bits of a real recording (evenly spread, and every byte that
    frames a record): ``analyze`` refuses in one line; ``recover`` writes the original's
    messages but those of the damaged chunk, bit for bit and in order, and names the loss."""
    path, messages, _ = recording
    data = path.read_bytes()
    chunks = _chunks(path)
    assert len(chunks) >= 3  # a chunk in the middle, with intact chunks on both sides
    offsets = sorted({*range(0, len(data), len(data) // 40), *_structural_offsets(data)})
    damaged, copy = tmp_path / 'damaged.mcap', tmp_path / 'copy.mcap'
    problems, salvaged = [], 0
    for offset in offsets:
        flipped = bytearray(data)
        flipped[offset] ^= 1 << (offset % 8)
        damaged.write_bytes(flipped)
        code, out, err = _run_cli('analyze', damaged, '--json')
        line = err.strip()
        refused = code == 2 and not out and '\n' not in line and line.startswith('ucm: error:')
        if not (refused and ('is damaged' in line or 'not an MCAP file' in line)):
            problems.append(f'{offset}: analyze {code} {out[:80]!r} {err[-300:]!r}')
        if 'is damaged' in line and 'recover' not in line:
            problems.append(f'{offset}: analyze does not point to ucm recover: {line}')
        copy.unlink(missing_ok=True)
        code, out, err = _run_cli('recover', damaged, '--out', copy)
        if code == 2:
            lines = err.strip().splitlines()
            if len(lines) != 1 or not lines[0].startswith('ucm: error:') or copy.exists():
                problems.append(f'{offset}: recover refused with {err!r}')
            continue
        if code != 0 or err or 'damaged: ' not in out or len(out.strip().splitlines()) != 1:
            problems.append(f'{offset}: recover {code} {out!r} {err[-300:]!r}')
            continue
        salvaged += 1
        kept = _messages(copy)
        missing = set(messages) - set(kept)
        hit = [c for c in chunks if c[0] <= offset < c[1]]
        if not _is_subsequence(kept, messages):
            problems.append(f'{offset}: the copy holds a message the original does not')
        elif missing and not (hit and missing == hit[0][2]):
            problems.append(f'{offset}: lost {len(missing)} messages outside the damaged chunk')
        elif missing and f'the chunk at byte {hit[0][0]} ' not in out:
            problems.append(f'{offset}: the lost chunk is not named: {out}')
    assert not problems, '\n'.join(problems)
    assert salvaged > len(offsets) // 2


def test_a_flipped_chunk_loses_only_that_chunk_and_is_named(recording, tmp_path):
    """The issue's flip, inside the compressed bytes of the first chunk (the one that holds
    the schema and channel records): every later chunk is kept (the channels come from the
    summary), and the line says which chunk was lost, what it held per topic and its
    sim-time span."""
    path, messages, _ = recording
    data = path.read_bytes()
    first, end, held = _chunks(path)[0]  # the chunk with the schemas and channels
    offset = (first + end) // 2
    while _decodes(data, first, end, offset):  # a flip zstd does not see changes nothing
        offset += 1
    flipped = bytearray(data)
    flipped[offset] ^= 0x10
    damaged = tmp_path / 'run.mcap'
    damaged.write_bytes(flipped)
    code, out, err = _run_cli('recover', damaged)
    assert code == 0, err
    copy = tmp_path / 'run.recovered.mcap'
    kept = _messages(copy)
    assert kept == [m for m in messages if m not in held]
    states = sum(1 for m in held if m[0] == '/lattice/state')
    found = re.search(
        rf'damaged: the chunk at byte {first} (fails its CRC|does not decompress: \w+): lost '
        rf'[^;]*/lattice/state: {states}[,;][^;]*sim time t = ([0-9.e+-]+) \.\. ([0-9.e+-]+) s',
        out,
    )
    assert found, out
    times = sorted(m[1] for m in held)
    assert found.group(2, 3) == (f'{times[0] * 1e-9:.6g}', f'{times[-1] * 1e-9:.6g}')
    assert out.startswith(f'ucm recover: recovered {len(kept)} messages')
    assert f'wrote {copy}' in out
    code, out, err = _run_cli('analyze', copy, '--json')  # the copy itself is intact
    assert code == 0, err

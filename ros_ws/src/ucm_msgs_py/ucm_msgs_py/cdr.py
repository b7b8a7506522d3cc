"""Fast CDR for the messages ucm records: numpy encoders and decoders, no rclpy.

Covers ``sensor_msgs/msg/JointState`` of any size (state, control, energy, constraint error),
``geometry_msgs/msg/WrenchStamped`` and ``rosgraph_msgs/msg/Clock`` in the encoding rclpy
(rmw_fastrtps) writes: the 4-byte encapsulation header ``00 01 00 00`` (CDR_LE, XCDR1), then
the fields little-endian with natural alignment measured from the end of that header:

=========================  ===================================================================
field                      bytes
=========================  ===================================================================
``builtin_interfaces/Time`` int32 sec, uint32 nanosec (every type here starts with it)
``string``                 align 4, uint32 length (UTF-8 bytes + 1), the bytes, a NUL
``string[]``               align 4, uint32 count, then each string
``float64[]``              align 4, uint32 count, then (only if count > 0) align 8, the values
``Vector3``                align 8, three float64
=========================  ===================================================================

Padding bytes are zeros here; rclpy leaves them uninitialised (they differ from call to
call), so "bit-identical to rclpy" means equal in every byte that is not padding, and
rclpy's decoder reads ours (tested). rclpy's returned length also comes from its size
estimate, which aligns to 8 after every ``float64[]`` count, empty or not, while its writer
does not align before an empty array: after an empty array at an offset that is not
8-aligned it returns 4-8 bytes more than it wrote. These encoders write the message only,
as a DDS publisher puts it on the wire (and as rosbags accepts it).

A run's names (and so the whole byte layout) are fixed, so an encoder is built once per
topic from a `Layout`: the message with zero data as a template, and the byte offsets of the
stamp and of each float64 block. Encoding one message is a join of the fixed pieces with
the raw bytes of the arrays (buffer protocol, bit-exact for NaN payloads, -0.0 and
subnormals); `JointStateEncoder.encode_batch` writes many messages into one ``(k, size)``
array. Decoding a known layout reads the float64 blocks in place (`np.frombuffer`); the
batch decoder (`StreamDecoder`) gathers many messages of a buffer as rows at once, after
checking every non-padding structure byte against the layout (docs/messages.md, "Fast CDR
encoding and streaming reads").
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
import struct
from typing import NamedTuple

import numpy as np
from numpy.lib.stride_tricks import as_strided

JOINT_STATE = 'sensor_msgs/msg/JointState'
WRENCH_STAMPED = 'geometry_msgs/msg/WrenchStamped'
CLOCK = 'rosgraph_msgs/msg/Clock'
SUPPORTED_TYPES = (JOINT_STATE, WRENCH_STAMPED, CLOCK)

# CDR_LE representation identifier (XCDR1 plain, little endian) and zero options.
ENCAPSULATION = b'\x00\x01\x00\x00'
JOINT_STATE_FIELDS = ('position', 'velocity', 'effort')

_NS = 1_000_000_000
_MAX_STAMP_NS = (2**31 - 1) * _NS + _NS - 1  # int32 seconds
_STAMP = struct.Struct('<iI')
_U32 = struct.Struct('<I')
_F8 = np.dtype('<f8')
_U8 = np.dtype(np.uint8)
_HEADER_U32 = int.from_bytes(ENCAPSULATION, 'little')
_SEEN_MAX = 8  # checked structure regions remembered per layout (`Layout._seen`)


# -- layouts --------------------------------------------------------------------------------
def _utf8(text: str, what: str) -> bytes:
    if not isinstance(text, str):
        raise ValueError(f'`{what}` must be strings, got {type(text).__name__}')
    if '\x00' in text:
        raise ValueError(f'`{what}` must not contain NUL characters, got {text!r}')
    try:
        return text.encode('utf-8')
    except UnicodeEncodeError:
        raise ValueError(f'`{what}` must be encodable as UTF-8, got {text!r}') from None


class _Builder:
    """Lays out one message: template bytes (zero data) and a structure mask.

    The mask is 0xff on bytes that identify the layout (encapsulation header, lengths,
    string bytes, counts) and 0 on data (stamp, float64 values), padding and trailing bytes.
    """

    def __init__(self) -> None:
        self.buf = bytearray(ENCAPSULATION)
        self.mask = bytearray(b'\xff' * 4)

    def _pad(self, align: int) -> None:
        n = -(len(self.buf) - 4) % align  # alignment is relative to the payload start
        self.buf += bytes(n)
        self.mask += bytes(n)

    def stamp(self) -> None:
        self.buf += bytes(8)
        self.mask += bytes(8)

    def u32(self, value: int) -> None:
        self._pad(4)
        self.buf += _U32.pack(value)
        self.mask += b'\xff' * 4

    def string(self, raw: bytes) -> None:
        self.u32(len(raw) + 1)
        self.buf += raw + b'\x00'
        self.mask += b'\xff' * (len(raw) + 1)

    def float64s(self, n: int, count: bool = True) -> int:
        """Append a float64 block (a sequence if `count`); return its byte offset."""
        if count:
            self.u32(n)
        if n == 0:
            return len(self.buf)
        self._pad(8)
        offset = len(self.buf)
        self.buf += bytes(8 * n)
        self.mask += bytes(8 * n)
        return offset


@dataclass(frozen=True, eq=False)
class Layout:
    """The byte layout of one message: what is fixed for a run, and where the data go.

    Attributes
    ----------
    type_name : str
        One of `SUPPORTED_TYPES`.
    frame_id : str
        ``header.frame_id`` ('' for Clock).
    names : tuple of str
        JointState ``name`` (empty for the other types).
    blocks : tuple of (offset, count)
        Byte offset in the message and length of each float64 block: JointState
        ``position``, ``velocity``, ``effort``; WrenchStamped one block of 6 (force x, y, z,
        torque x, y, z); Clock none. The stamp is always at byte 4.
    size : int
        Message length [bytes], encapsulation header included.
    template : bytes
        The message with zero stamp and zero values (zero padding).
    mask : bytes
        0xff on structure bytes, 0 on data, padding and trailing bytes.
    """

    type_name: str
    frame_id: str
    names: tuple[str, ...]
    blocks: tuple[tuple[int, int], ...]
    size: int
    template: bytes = field(repr=False)
    mask: bytes = field(repr=False)

    @property
    def key(self) -> tuple:
        """What identifies the layout: type, frame_id, names, block lengths, size."""
        return (self.type_name, self.frame_id, self.names, self.lengths, self.size)

    @property
    def lengths(self) -> tuple[int, ...]:
        return tuple(n for _, n in self.blocks)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Layout) and self.key == other.key

    def __hash__(self) -> int:
        return hash(self.key)

    # -- structure checks -------------------------------------------------------------------
    def matches(self, data) -> bool:
        """True if `data` is a message of this layout (every structure byte equal)."""
        if len(data) != self.size:
            return False
        # every structure region in one struct call: zero padding (ours) compares equal
        unpack, expected = self._whole_check
        if unpack is None:
            return True
        got = unpack(data)
        if got == expected:
            return True
        seen = self._seen
        for known in seen:  # these very structure bytes passed the masked check before
            if got == known:
                return True
        small, small_expected, _ = self._fast_checks
        if small is not None and small.unpack_from(data) != small_expected:
            return False
        # rclpy's padding is uninitialised: compare the structure bytes only
        ok = self._matches_masked(data if type(data) is bytes else bytes(data))
        if ok:
            seen.insert(0, got)
            del seen[_SEEN_MAX:]
        return ok

    @cached_property
    def _whole_check(self) -> tuple:
        """(``unpack_from`` of every check region as bytes, the template's regions)."""
        fmt, pos, expected = '<', 0, []
        for start, end, piece, _, _ in self._checks:
            fmt += f'{start - pos}x{end - start}s'
            pos = end
            expected.append(piece)
        if not expected:
            return None, ()
        return struct.Struct(fmt).unpack_from, tuple(expected)

    def _matches_masked(self, data: bytes) -> bool:
        for start, end, expected, mask, masked in self._checks:
            if not data.startswith(expected, start) and (
                mask is None or int.from_bytes(data[start:end], 'little') & mask != masked
            ):
                return False
        return True

    @cached_property
    def _seen(self) -> list:
        """Structure regions (`_whole_check`) with non-zero padding (rclpy's) that matched,
        newest first: a publisher's messages of one layout mostly repeat the same padding
        bytes, and comparing bytes is a few times cheaper than the masked comparison."""
        return []

    @cached_property
    def _fast_checks(self) -> tuple:
        """Short regions without padding, read by one ``struct`` call, and the others."""
        fmt, pos, small, large = '<', 0, [], []
        for start, end, expected, mask, _ in self._checks:
            if mask is None and end - start <= 8:
                fmt += f'{start - pos}x{end - start}s'
                pos = end
                small.append(expected)
            else:
                large.append((start, expected))
        unpacker = struct.Struct(fmt) if small else None
        return unpacker, tuple(small), tuple(large)

    @cached_property
    def _checks(self) -> tuple:
        """(start, end, template bytes, mask int or None, masked template int) per region."""
        out = []
        for start, end in _check_regions(self):
            mask = self.mask[start:end]
            expected = self.template[start:end]
            if all(mask):
                out.append((start, end, expected, None, None))
            else:
                mask_int = int.from_bytes(mask, 'little')
                out.append(
                    (start, end, expected, mask_int, int.from_bytes(expected, 'little') & mask_int)
                )
        return tuple(out)

    @cached_property
    def _row_checks(self) -> tuple:
        """The regions of `_checks` as (start, end, dtype, template, mask or None) for rows
        of messages, read as words where possible (8x fewer elements to compare)."""
        out = []
        for start, end in _check_regions(self):
            width = next(w for w in (8, 4, 1) if start + -(-(end - start) // w) * w <= self.size)
            stop = start + -(-(end - start) // width) * width
            dtype = {8: '<u8', 4: '<u4', 1: _U8}[width]
            template = np.frombuffer(self.template[start:stop], dtype)
            mask = np.frombuffer(self.mask[start:stop], dtype)
            if (mask == np.iinfo(mask.dtype).max).all():
                out.append((start, stop, dtype, template, None))
            else:
                out.append((start, stop, dtype, template & mask, mask))
        return tuple(out)

    def check_rows(self, rows: np.ndarray) -> np.ndarray:
        """Which rows of a ``(k, size)`` uint8 array are messages of this layout."""
        ok = np.ones(rows.shape[0], dtype=bool)
        for start, stop, dtype, expected, mask in self._row_checks:
            seg = rows[:, start:stop].view(dtype)
            if mask is not None:
                seg = seg & mask
            ok &= (seg == expected).all(axis=1)
        return ok

    # -- single messages --------------------------------------------------------------------
    def decode(self, data) -> tuple[int, list[np.ndarray]]:
        """Return ``(stamp_ns, [block arrays])`` of a message known to match (no check).

        The arrays are views into `data` (read-only if `data` is bytes).
        """
        sec, nanosec = _STAMP.unpack_from(data, 4)
        slices = self._slices
        if not slices:
            return sec * _NS + nanosec, []
        # every float64 block starts at 4 mod 8: one view of the words from byte 4
        words = np.frombuffer(data, _F8, self._words, 4)
        if len(slices) == 3:
            return sec * _NS + nanosec, [words[slices[0]], words[slices[1]], words[slices[2]]]
        return sec * _NS + nanosec, [words[s] for s in slices]

    def sample(self, data):
        """`JointStateSample`, `WrenchSample` or the Clock time [ns] of a message known to
        match (no check; the arrays are views into `data`)."""
        sec, nanosec = _STAMP.unpack_from(data, 4)
        kind, words, s0, s1, s2 = self._sampler
        if kind == 0:
            w = np.frombuffer(data, _F8, words, 4)
            return JointStateSample(
                sec * _NS + nanosec, self.frame_id, self.names, w[s0], w[s1], w[s2]
            )
        if kind == 1:
            w = np.frombuffer(data, _F8, 6, s0)
            return WrenchSample(sec * _NS + nanosec, self.frame_id, w[:3], w[3:])
        return sec * _NS + nanosec

    @cached_property
    def _sampler(self) -> tuple:
        if self.type_name == JOINT_STATE:
            return (0, self._words, *self._slices)
        if self.type_name == WRENCH_STAMPED:
            return (1, 0, self.blocks[0][0], None, None)
        return (2, 0, None, None, None)

    @cached_property
    def _slices(self) -> tuple[slice, ...]:
        return tuple(slice((off - 4) // 8, (off - 4) // 8 + n) for off, n in self.blocks)

    @cached_property
    def _words(self) -> int:
        return (self.size - 4) // 8

    def block_views(self, rows: np.ndarray) -> list[np.ndarray]:
        """float64 views ``(k, count)`` of each block of a ``(k, size)`` uint8 array."""
        return [rows[:, off : off + 8 * n].view(_F8) for off, n in self.blocks]

    # -- many messages ------------------------------------------------------------------------
    def decode_batch(self, data, starts) -> tuple[np.ndarray, list[np.ndarray]]:
        """Decode many messages of this layout from one buffer.

        Parameters
        ----------
        data : bytes-like
            Buffer holding the messages (e.g. their concatenation).
        starts : array_like of int, shape (k,)
            Byte offset of each message in `data`.

        Returns
        -------
        stamp_ns : ndarray of int64, shape (k,)
        blocks : list of ndarray of float64, shape (k, count) per block (new arrays)

        Raises
        ------
        ValueError
            If a message does not match the layout (index of the first one).
        """
        raw = np.frombuffer(data, _U8)
        starts = np.asarray(starts, dtype=np.int64)
        if starts.ndim != 1:
            raise ValueError(f'`starts` must be 1-D, got shape {starts.shape}')
        if starts.size and (starts.min() < 0 or starts.max() + self.size > raw.size):
            raise ValueError(f'`starts`: a message of {self.size} bytes runs out of `data`')
        rows = gather_rows(raw, starts, self.size)
        ok = self.check_rows(rows)
        if not ok.all():
            raise ValueError(f'`data`: message {int(np.argmin(ok))} does not match the layout')
        return stamps_of_rows(rows), self.block_views(rows)


def _check_regions(layout: Layout) -> list[tuple[int, int]]:
    """Byte ranges holding structure bytes, between the data (stamp, float64 blocks),
    trimmed to their first and last structure byte."""
    data = bytearray(layout.size)
    data[4:12] = b'\x01' * 8
    for off, n in layout.blocks:
        data[off : off + 8 * n] = b'\x01' * (8 * n)
    out = []
    start = None
    for i in range(layout.size + 1):
        inside = i < layout.size and not data[i]
        if inside and start is None:
            start = i
        elif not inside and start is not None:
            nonzero = [j for j in range(start, i) if layout.mask[j]]
            if nonzero:
                out.append((nonzero[0], nonzero[-1] + 1))
            start = None
    return out


def joint_state_layout(
    names: Sequence[str],
    frame_id: str = '',
    lengths: Sequence[int] | None = None,
    size: int | None = None,
) -> Layout:
    """The layout of a JointState with these `names`.

    Parameters
    ----------
    names : sequence of str
        ``name`` (UTF-8, no NUL).
    frame_id : str
        ``header.frame_id``.
    lengths : (int, int, int), optional
        Lengths of ``position``, ``velocity``, ``effort``; default one entry per name each
        (the ucm convention, docs/messages.md).
    size : int, optional
        Total length if the message carries trailing bytes after its last field.
    """
    raw_names = [_utf8(name, 'names') for name in names]
    raw_frame = _utf8(frame_id, 'frame_id')
    n = len(raw_names)
    lengths = (n, n, n) if lengths is None else tuple(int(x) for x in lengths)
    if len(lengths) != 3 or min(lengths) < 0:
        raise ValueError(f'`lengths` must be three counts >= 0, got {lengths}')
    b = _Builder()
    b.stamp()
    b.string(raw_frame)
    b.u32(n)
    for raw in raw_names:
        b.string(raw)
    blocks = tuple((b.float64s(count), count) for count in lengths)
    return _finish(b, JOINT_STATE, frame_id, tuple(names), blocks, size)


def wrench_layout(frame_id: str = '', size: int | None = None) -> Layout:
    """The layout of a WrenchStamped with this ``header.frame_id``."""
    b = _Builder()
    b.stamp()
    b.string(_utf8(frame_id, 'frame_id'))
    blocks = ((b.float64s(6, count=False), 6),)
    return _finish(b, WRENCH_STAMPED, frame_id, (), blocks, size)


def clock_layout(size: int | None = None) -> Layout:
    """The layout of a Clock (12 bytes)."""
    b = _Builder()
    b.stamp()
    return _finish(b, CLOCK, '', (), (), size)


def _finish(b: _Builder, type_name, frame_id, names, blocks, size) -> Layout:
    end = len(b.buf)
    size = end if size is None else int(size)
    if size < end:
        raise ValueError(f'`size` must be >= {end} (the encoded fields), got {size}')
    tail = bytes(size - end)
    return Layout(
        type_name, frame_id, names, blocks, size, bytes(b.buf) + tail, bytes(b.mask) + tail
    )


# -- parsing (the general, slow path) --------------------------------------------------------
class _Cursor:
    def __init__(self, data) -> None:
        self.data = data
        self.pos = 12  # after the header and the stamp

    def u32(self) -> int:
        self.pos += -(self.pos - 4) % 4
        if self.pos + 4 > len(self.data):
            raise ValueError('`data`: CDR message is truncated')
        (value,) = _U32.unpack_from(self.data, self.pos)
        self.pos += 4
        return value

    def string(self) -> str:
        n = self.u32()
        if n == 0 or self.pos + n > len(self.data):
            raise ValueError('`data`: malformed or truncated CDR string')
        raw = bytes(self.data[self.pos : self.pos + n - 1])
        self.pos += n
        try:
            return raw.decode('utf-8')
        except UnicodeDecodeError:
            raise ValueError('`data`: CDR string is not UTF-8') from None

    def float64s(self, n: int) -> None:
        if n:
            self.pos += -(self.pos - 4) % 8
        self.pos += 8 * n
        if self.pos > len(self.data):
            raise ValueError('`data`: CDR message is truncated')


def _check_header(data) -> None:
    if len(data) < 12 or bytes(data[:4]) != ENCAPSULATION:
        head = bytes(data[:4]).hex(' ')
        raise ValueError(
            f'`data` must be a little-endian XCDR1 message (header 00 01 00 00), got [{head}]'
        )


def parse_layout(data, type_name: str) -> Layout:
    """Read the layout of one serialized message (pure Python; use once per layout).

    Raises ValueError for another encapsulation, a truncated or malformed message.
    """
    _check_header(data)
    cur = _Cursor(data)
    if type_name == JOINT_STATE:
        frame = cur.string()
        names = [cur.string() for _ in range(cur.u32())]
        lengths = []
        for _ in range(3):
            count = cur.u32()
            cur.float64s(count)
            lengths.append(count)
        layout = joint_state_layout(names, frame, lengths, len(data))
    elif type_name == WRENCH_STAMPED:
        frame = cur.string()
        cur.float64s(6)
        layout = wrench_layout(frame, len(data))
    elif type_name == CLOCK:
        layout = clock_layout(len(data))
    else:
        raise ValueError(f'`type_name` must be one of {list(SUPPORTED_TYPES)}, got {type_name!r}')
    if not layout.matches(data):  # the parser and the builder must agree
        raise ValueError(f'`data` is not a well-formed {type_name}')
    return layout


# -- decoding ---------------------------------------------------------------------------------
class JointStateSample(NamedTuple):
    """A decoded JointState; the arrays are views into the message bytes."""

    stamp_ns: int
    frame_id: str
    names: tuple[str, ...]
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


class WrenchSample(NamedTuple):
    """A decoded WrenchStamped: force [N] and torque [N m], shape (3,) each (views)."""

    stamp_ns: int
    frame_id: str
    force: np.ndarray
    torque: np.ndarray


def decode_joint_state(data) -> JointStateSample:
    """Decode a serialized JointState (any names and lengths) without rclpy."""
    layout = parse_layout(data, JOINT_STATE)
    stamp, (p, v, e) = layout.decode(data)
    return JointStateSample(stamp, layout.frame_id, layout.names, p, v, e)


def decode_wrench(data) -> WrenchSample:
    """Decode a serialized WrenchStamped without rclpy."""
    layout = parse_layout(data, WRENCH_STAMPED)
    stamp, (block,) = layout.decode(data)
    return WrenchSample(stamp, layout.frame_id, block[:3], block[3:])


def decode_clock(data) -> int:
    """Return the time of a serialized Clock [ns]."""
    _check_header(data)
    if len(data) < 12:
        raise ValueError('`data`: CDR message is truncated')
    sec, nanosec = _STAMP.unpack_from(data, 4)
    return sec * _NS + nanosec


class Decoder:
    """Per-message decoder of one type that remembers the layouts it has seen.

    The first message of a layout is parsed (`parse_layout`); the next ones are checked
    against the known layouts of their length and read in place. For a 101-name
    JointState this is a few microseconds against ~30-50 us for rclpy's
    ``deserialize_message``.

    Examples
    --------
    >>> dec = Decoder('sensor_msgs/msg/JointState')  # doctest: +SKIP
    >>> stamp_ns, frame_id, names, q, v, effort = dec.decode(data)
    """

    def __init__(self, type_name: str) -> None:
        if type_name not in SUPPORTED_TYPES:
            raise ValueError(
                f'`type_name` must be one of {list(SUPPORTED_TYPES)}, got {type_name!r}'
            )
        self.type_name = type_name
        self._by_size: dict[int, list[Layout]] = {}
        # a stream mostly repeats its layout: the last one is tried first (`_fast_decoder`)
        self._last: Layout | None = None
        self._fast = _no_layout

    def layout_of(self, data) -> Layout:
        """The layout of `data` (parsed the first time a layout is seen)."""
        for layout in self._by_size.get(len(data), ()):
            if layout.matches(data):
                break
        else:
            layout = parse_layout(data, self.type_name)
            self._by_size.setdefault(layout.size, []).append(layout)
        if self._last is not layout:
            self._last, self._fast = layout, _fast_decoder(layout)
        return layout

    def decode(self, data):
        """`JointStateSample`, `WrenchSample` or the Clock time [ns] of one message."""
        out = self._fast(data)
        if out is None:
            out = self.layout_of(data).sample(data)
        return out


def _no_layout(data) -> None:
    return None


def _fast_decoder(layout: Layout):
    """``decode(data)``: the sample of a message of `layout`, None if it is not one (its
    structure checked in one struct call against ours and the rclpy paddings seen)."""
    unpack, expected = layout._whole_check
    if unpack is None:
        return _no_layout
    size, seen, stamp, frombuffer = layout.size, layout._seen, _STAMP.unpack_from, np.frombuffer
    kind, words, s0, s1, s2 = layout._sampler
    frame, names, new = layout.frame_id, layout.names, tuple.__new__

    def decode(data):
        if len(data) != size:
            return None
        got = unpack(data)
        if got != expected and got not in seen:  # rclpy's padding, checked before
            return None
        sec, nanosec = stamp(data, 4)
        if kind == 0:
            w = frombuffer(data, _F8, words, 4)
            # tuple.__new__: the namedtuple without its Python-level constructor
            return new(JointStateSample, (sec * _NS + nanosec, frame, names, w[s0], w[s1], w[s2]))
        return layout.sample(data)

    return decode


# -- many messages ----------------------------------------------------------------------------
def gather_rows(buf: np.ndarray, starts: np.ndarray, size: int) -> np.ndarray:
    """Copy the messages of `size` bytes at `starts` of `buf` into a ``(k, size)`` array.

    One fancy index over a sliding-window view: numpy copies each row as one block. The
    offsets must lie in the buffer (``0 <= start <= buf.size - size``): they are not checked.
    """
    if starts.size == 0:
        return np.empty((0, size), _U8)
    windows = as_strided(buf, shape=(buf.size - size + 1, size), strides=(1, 1), writeable=False)
    return windows[starts]


def stamps_of_rows(rows: np.ndarray) -> np.ndarray:
    """Stamps [ns] of messages in the rows of a uint8 array (int32 sec, uint32 nanosec at
    byte 4)."""
    pairs = np.ascontiguousarray(rows[:, 4:12]).view('<u4')
    return pairs[:, 0].view('<i4').astype(np.int64) * _NS + pairs[:, 1].astype(np.int64)


def headers_and_stamps(
    buf: np.ndarray, starts: np.ndarray, sizes: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Vectorised read of the first 12 bytes of many messages of a buffer.

    Returns ``(ok, stamp_ns)``: `ok` is False for a message shorter than 12 bytes or whose
    encapsulation header is not ``00 01 00 00`` (its stamp is then meaningless).
    """
    ok = sizes >= 12
    heads = gather_rows(buf, np.where(ok, starts, 0), 12)
    ok &= heads[:, :4].view('<u4')[:, 0] == _HEADER_U32
    return ok, stamps_of_rows(heads)


@dataclass
class DecodedBatch:
    """Messages of one topic decoded from a buffer (rows in buffer order).

    JointState: `position`, `velocity`, `effort` of shape (k, n_selected) (None if not
    requested). WrenchStamped: `frame` (k,) indexes `names` (the frames seen so far),
    `force` and `torque` of shape (k, 3). Clock: only `stamp_ns`.
    """

    stamp_ns: np.ndarray
    names: tuple[str, ...] = ()
    position: np.ndarray | None = None
    velocity: np.ndarray | None = None
    effort: np.ndarray | None = None
    frame: np.ndarray | None = None
    force: np.ndarray | None = None
    torque: np.ndarray | None = None


class StreamDecoder:
    """Vectorised decoder of the messages of one topic, buffer by buffer.

    Every message is matched to a known layout by its length and a check of all its
    structure bytes; an unknown layout is parsed once (`parse_layout`) and remembered.
    JointState topics must keep their names and array lengths (frame_id may change);
    WrenchStamped topics may carry any number of frames.

    Parameters
    ----------
    type_name : str
        One of `SUPPORTED_TYPES`.
    fields : sequence of str
        JointState blocks to decode (subset of `JOINT_STATE_FIELDS`).
    names : sequence of str, optional
        JointState: decode only these names (columns in this order); default all.
    """

    def __init__(
        self,
        type_name: str,
        fields: Sequence[str] = JOINT_STATE_FIELDS,
        names: Sequence[str] | None = None,
    ) -> None:
        if type_name not in SUPPORTED_TYPES:
            raise ValueError(
                f'`type_name` must be one of {list(SUPPORTED_TYPES)}, got {type_name!r}'
            )
        bad = [f for f in fields if f not in JOINT_STATE_FIELDS]
        if bad:
            raise ValueError(f'`fields` must be among {list(JOINT_STATE_FIELDS)}, got {bad}')
        self.type_name = type_name
        self.fields = tuple(fields)
        self.select = None if names is None else tuple(names)
        self.layouts: list[Layout] = []
        self.names: tuple[str, ...] = ()  # JointState names, or the wrench frames seen
        self.lengths: tuple[int, ...] | None = None
        self._columns: np.ndarray | None = None

    def _add(self, layout: Layout) -> None:
        if self.type_name == JOINT_STATE:
            if self.lengths is None:
                if self.select is not None:
                    index = {name: i for i, name in enumerate(layout.names)}
                    missing = [name for name in self.select if name not in index]
                    if missing:
                        raise ValueError(f'`names` not in the message: {missing}')
                    bad = [n for n in layout.lengths if n not in (0, len(layout.names))]
                    if bad:
                        raise ValueError('`names`: the arrays do not have one entry per name')
                    self._columns = np.array([index[name] for name in self.select], np.int64)
                self.names, self.lengths = layout.names, layout.lengths
            elif (layout.names, layout.lengths) != (self.names, self.lengths):
                raise ValueError(
                    'JointState names or array lengths change within the topic '
                    f'({len(self.names)} -> {len(layout.names)} names); '
                    'read it message by message (mcap_reader.iter_raw)'
                )
        elif self.type_name == WRENCH_STAMPED and layout.frame_id not in self.names:
            self.names = (*self.names, layout.frame_id)
        self.layouts.append(layout)

    @property
    def selected(self) -> tuple[str, ...]:
        """The JointState column names of the decoded blocks."""
        return self.names if self.select is None else self.select

    def decode(self, buf: np.ndarray, starts: np.ndarray, sizes: np.ndarray) -> DecodedBatch:
        """Decode the messages at `starts` (lengths `sizes`) of a uint8 buffer.

        Raises ValueError on a message that is not a well-formed message of the type, or
        (JointState) whose names or array lengths differ from the first message's.
        """
        starts = np.asarray(starts, dtype=np.int64)
        sizes = np.asarray(sizes, dtype=np.int64)
        k = starts.size
        pending = np.ones(k, dtype=bool)
        parts = []  # (layout, indices or None for all, rows)
        tried = 0  # layouts already matched against every pending message
        learned = -1
        while True:
            for layout in self.layouts[tried:]:
                if k and tried == 0 and not parts and (sizes == layout.size).all():
                    rows = gather_rows(buf, starts, layout.size)
                    ok = layout.check_rows(rows)
                    if ok.all():
                        parts.append((layout, None, rows))
                        pending[:] = False
                        break
                    cand = np.arange(k)
                else:
                    cand = np.flatnonzero(pending & (sizes == layout.size))
                    if cand.size == 0:
                        continue
                    rows = gather_rows(buf, starts[cand], layout.size)
                    ok = layout.check_rows(rows)
                if ok.any():
                    parts.append((layout, cand[ok], rows[ok]))
                    pending[cand[ok]] = False
            tried = len(self.layouts)
            if not pending.any():
                break
            j = int(np.argmax(pending))  # learn the layout of the first unmatched message
            if j == learned:
                raise ValueError(f'`data`: message {j} does not match the layout parsed from it')
            learned = j
            start = int(starts[j])
            self._add(parse_layout(bytes(buf[start : start + int(sizes[j])]), self.type_name))
        return self._assemble(k, parts)

    def _assemble(self, k: int, parts: list) -> DecodedBatch:
        if len(parts) == 1 and parts[0][1] is None:
            return self._views(*parts[0])
        batch = DecodedBatch(stamp_ns=np.empty(k, np.int64), names=self.selected)
        wrench = self.type_name == WRENCH_STAMPED
        if wrench:
            batch.names = self.names
            batch.frame = np.empty(k, np.int32)
            batch.force, batch.torque = np.empty((k, 3)), np.empty((k, 3))
        elif self.type_name == JOINT_STATE:
            lengths = self.lengths or (0, 0, 0)
            for name, n in zip(JOINT_STATE_FIELDS, lengths, strict=True):
                if name in self.fields:
                    width = self._columns.size if n and self._columns is not None else n
                    setattr(batch, name, np.empty((k, width)))
        for layout, sel, rows in parts:
            where = slice(None) if sel is None else sel
            batch.stamp_ns[where] = stamps_of_rows(rows)
            blocks = layout.block_views(rows)
            if wrench:
                batch.frame[where] = self.names.index(layout.frame_id)
                batch.force[where] = blocks[0][:, :3]
                batch.torque[where] = blocks[0][:, 3:]
                continue
            for name, block in zip(JOINT_STATE_FIELDS, blocks, strict=False):
                out = getattr(batch, name)
                if out is None:
                    continue
                if self._columns is not None and block.shape[1]:
                    block = block[:, self._columns]
                out[where] = block
        return batch

    def _views(self, layout: Layout, _sel, rows: np.ndarray) -> DecodedBatch:
        """All messages of one layout: the blocks as float64 views of the gathered rows."""
        batch = DecodedBatch(stamp_ns=stamps_of_rows(rows), names=self.selected)
        blocks = layout.block_views(rows)
        if self.type_name == WRENCH_STAMPED:
            batch.names = self.names
            batch.frame = np.full(rows.shape[0], self.names.index(layout.frame_id), np.int32)
            batch.force, batch.torque = blocks[0][:, :3], blocks[0][:, 3:]
        elif self.type_name == JOINT_STATE:
            for name, block in zip(JOINT_STATE_FIELDS, blocks, strict=True):
                if name in self.fields:
                    if self._columns is not None and block.shape[1]:
                        block = block[:, self._columns]
                    setattr(batch, name, block)
        return batch


# -- encoding ---------------------------------------------------------------------------------
def _check_stamp(stamp_ns) -> int:
    stamp = int(stamp_ns)
    if stamp != stamp_ns or not 0 <= stamp <= _MAX_STAMP_NS:
        raise ValueError(
            f'`stamp_ns` must be an integer number of ns in [0, {_MAX_STAMP_NS}], got {stamp_ns!r}'
        )
    return stamp


def _check_stamps(stamps_ns) -> np.ndarray:
    arr = np.asarray(stamps_ns)
    if arr.ndim != 1 or arr.dtype.kind not in 'iu':
        raise ValueError(
            f'`stamps_ns` must be a 1-D integer array [ns], got {arr.dtype} {arr.shape}'
        )
    arr = arr.astype(np.int64)
    if arr.size and (arr.min() < 0 or arr.max() > _MAX_STAMP_NS):
        raise ValueError(f'`stamps_ns` must lie in [0, {_MAX_STAMP_NS}] ns')
    return arr


def _stamp_rows(stamps: np.ndarray) -> np.ndarray:
    """(k,) int64 ns -> (k, 8) uint8: int32 sec, uint32 nanosec."""
    pairs = np.empty((stamps.size, 2), '<u4')
    sec, nanosec = np.divmod(stamps, _NS)
    pairs[:, 0] = sec
    pairs[:, 1] = nanosec
    return pairs.view(_U8)


def _vector(values, n: int, what: str) -> np.ndarray:
    if type(values) is np.ndarray and values.dtype is _F8 and values.shape == (n,):
        return values
    a = np.ascontiguousarray(values, dtype=_F8)
    if a.shape != (n,):
        raise ValueError(f'`{what}` must have shape ({n},), got {a.shape}')
    return a


def _matrix(values, k: int, n: int, what: str) -> np.ndarray:
    a = np.ascontiguousarray(values, dtype=_F8)
    if a.shape != (k, n):
        raise ValueError(f'`{what}` must have shape ({k}, {n}), got {a.shape}')
    return a


class JointStateEncoder:
    """Encode JointStates of fixed names straight from arrays to CDR bytes.

    Parameters
    ----------
    names : sequence of str
        ``name`` (fixed for the encoder).
    frame_id : str
        ``header.frame_id``.
    lengths : (int, int, int), optional
        Lengths of ``position``, ``velocity``, ``effort``; default one per name each.

    Examples
    --------
    >>> enc = JointStateEncoder([f'q{i}' for i in range(101)])  # doctest: +SKIP
    >>> data = enc.encode(t_ns, q, v, u)          # bytes, == serialize_message(state_msg(...))
    >>> rows = enc.encode_batch(ts_ns, Q, V, U)   # (k, enc.size) uint8, one message per row
    """

    def __init__(
        self,
        names: Sequence[str],
        frame_id: str = '',
        lengths: Sequence[int] | None = None,
    ) -> None:
        self.layout = layout = joint_state_layout(names, frame_id, lengths)
        self.names = layout.names
        self.size = layout.size
        self.lengths = layout.lengths
        t = layout.template
        cuts = [12]
        for off, n in layout.blocks:
            cuts += [off, off + 8 * n]
        cuts.append(layout.size)
        # the fixed pieces: after the stamp, and after each block
        self._pieces = [t[cuts[2 * i] : cuts[2 * i + 1]] for i in range(4)]
        self._zeros = [bytes(8 * n) for n in self.lengths]
        self._template = np.frombuffer(t, _U8)

    def encode(self, stamp_ns: int, position=None, velocity=None, effort=None) -> bytes:
        """One message.

        Parameters
        ----------
        stamp_ns : int
            ``header.stamp`` [ns], in [0, 2^31 s).
        position, velocity, effort : array_like, shape (lengths[i],), or None (zeros)
            float64 values. C-contiguous float64 ndarrays go into the message through the
            buffer protocol (no conversion, about 1.5 us for 101 names); anything else is
            converted and checked first.
        """
        if type(stamp_ns) is not int or not 0 <= stamp_ns <= _MAX_STAMP_NS:
            stamp_ns = _check_stamp(stamp_ns)
        stamp = (stamp_ns % _NS << 32 | stamp_ns // _NS).to_bytes(8, 'little')
        p0, p1, p2, p3 = self._pieces
        try:
            if position.dtype is _F8 and velocity.dtype is _F8 and effort.dtype is _F8:
                out = b''.join((ENCAPSULATION, stamp, p0, position, p1, velocity, p2, effort, p3))
                if len(out) == self.size:
                    return out
        except (AttributeError, BufferError, TypeError):
            pass  # None, a list, a non-contiguous array: the checked path below
        arrays = [
            zeros if values is None else _vector(values, n, what).tobytes()
            for values, n, zeros, what in zip(
                (position, velocity, effort),
                self.lengths,
                self._zeros,
                JOINT_STATE_FIELDS,
                strict=True,
            )
        ]
        return b''.join((ENCAPSULATION, stamp, p0, arrays[0], p1, arrays[1], p2, arrays[2], p3))

    def encode_batch(self, stamps_ns, position=None, velocity=None, effort=None) -> np.ndarray:
        """Many messages at once: row i of the result is message i.

        Parameters
        ----------
        stamps_ns : array_like of int, shape (k,)
        position, velocity, effort : array_like, shape (k, lengths[i]), or None (zeros)

        Returns
        -------
        ndarray of uint8, shape (k, size)
        """
        stamps = _check_stamps(stamps_ns)
        k = stamps.size
        out = np.empty((k, self.size), _U8)
        out[:] = self._template
        out[:, 4:12] = _stamp_rows(stamps)
        for (off, n), values, what in zip(
            self.layout.blocks, (position, velocity, effort), JOINT_STATE_FIELDS, strict=True
        ):
            if values is not None and n:
                out[:, off : off + 8 * n] = _matrix(values, k, n, what).view(_U8)
        return out


class WrenchEncoder:
    """Encode the WrenchStamped messages of one tick (one per frame) from arrays.

    Parameters
    ----------
    frames : sequence of str
        ``header.frame_id`` of each message, in publishing order.
    """

    def __init__(self, frames: Sequence[str]) -> None:
        self.frames = tuple(frames)
        self.layouts = [wrench_layout(frame) for frame in self.frames]
        self._heads = [layout.template[12 : layout.blocks[0][0]] for layout in self.layouts]
        self._templates = [np.frombuffer(layout.template, _U8) for layout in self.layouts]

    def encode(self, stamp_ns: int, forces, torques=None) -> list[bytes]:
        """The messages of one tick.

        Parameters
        ----------
        stamp_ns : int
            ``header.stamp`` [ns].
        forces, torques : array_like, shape (k, 3)
            Force [N] and torque [N m] per frame; None: zeros.
        """
        stamp = _STAMP.pack(*divmod(_check_stamp(stamp_ns), _NS))
        k = len(self.frames)
        block = np.zeros((k, 6))
        if forces is not None:
            block[:, :3] = _matrix(forces, k, 3, 'forces')
        if torques is not None:
            block[:, 3:] = _matrix(torques, k, 3, 'torques')
        raw = block.tobytes()
        return [
            b''.join((ENCAPSULATION, stamp, head, raw[48 * i : 48 * (i + 1)]))
            for i, head in enumerate(self._heads)
        ]

    def encode_batch(self, stamps_ns, forces, torques=None) -> list[np.ndarray]:
        """The messages of many ticks: one ``(m, size_f)`` uint8 array per frame.

        Parameters
        ----------
        stamps_ns : array_like of int, shape (m,)
        forces, torques : array_like, shape (m, k, 3), or None (zeros)
        """
        stamps = _check_stamps(stamps_ns)
        m, k = stamps.size, len(self.frames)
        block = np.zeros((m, k, 6))
        for values, cols, what in (
            (forces, slice(0, 3), 'forces'),
            (torques, slice(3, 6), 'torques'),
        ):
            if values is not None:
                a = np.asarray(values, dtype=_F8)
                if a.shape != (m, k, 3):
                    raise ValueError(f'`{what}` must have shape ({m}, {k}, 3), got {a.shape}')
                block[:, :, cols] = a
        rows = _stamp_rows(stamps)
        out = []
        for i, (layout, template) in enumerate(zip(self.layouts, self._templates, strict=True)):
            msgs = np.empty((m, layout.size), _U8)
            msgs[:] = template
            msgs[:, 4:12] = rows
            off = layout.blocks[0][0]
            msgs[:, off : off + 48] = np.ascontiguousarray(block[:, i]).view(_U8)
            out.append(msgs)
        return out


def encode_joint_state(
    stamp_ns: int,
    names: Sequence[str],
    position=(),
    velocity=(),
    effort=(),
    frame_id: str = '',
) -> bytes:
    """Encode one JointState of any names and array lengths (builds the layout: slow path,
    use `JointStateEncoder` for a stream)."""
    arrays = [np.ascontiguousarray(a, dtype=_F8) for a in (position, velocity, effort)]
    for a, what in zip(arrays, JOINT_STATE_FIELDS, strict=True):
        if a.ndim != 1:
            raise ValueError(f'`{what}` must be 1-D, got shape {a.shape}')
    enc = JointStateEncoder(names, frame_id, [a.size for a in arrays])
    return enc.encode(stamp_ns, *arrays)


def encode_wrench(stamp_ns: int, frame_id: str, force, torque=None) -> bytes:
    """Encode one WrenchStamped: `force` [N] and `torque` [N m], shape (3,) each."""
    torques = None if torque is None else np.reshape(np.asarray(torque, dtype=_F8), (1, 3))
    forces = np.reshape(np.asarray(force, dtype=_F8), (1, 3))
    return WrenchEncoder([frame_id]).encode(stamp_ns, forces, torques)[0]


def encode_clock(stamp_ns: int) -> bytes:
    """Encode a Clock at `stamp_ns` [ns] (12 bytes)."""
    if type(stamp_ns) is not int or not 0 <= stamp_ns <= _MAX_STAMP_NS:
        stamp_ns = _check_stamp(stamp_ns)
    return ENCAPSULATION + _STAMP.pack(*divmod(stamp_ns, _NS))


def encode_clock_batch(stamps_ns) -> np.ndarray:
    """Encode many Clocks: ``(k, 12)`` uint8, one message per row."""
    stamps = _check_stamps(stamps_ns)
    out = np.empty((stamps.size, 12), _U8)
    out[:, :4] = np.frombuffer(ENCAPSULATION, _U8)
    out[:, 4:] = _stamp_rows(stamps)
    return out

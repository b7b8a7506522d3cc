"""`ucm_dynamics.scene.Shape` lists <-> ``visualization_msgs/MarkerArray`` (frame ``world``).

One Marker per shape (SPHERE_LIST, LINE_STRIP, CYLINDER per item) or per item (ARROW,
three per axes frame), with ids stable by (namespace, index) so that a viewer replaces a
frame's markers instead of accumulating them. ``header.frame_id`` is ``world`` (Foxglove's
display frame); the run id is in the namespace, ``ns = '<run_id>/<shape>'``
(`ucm_msgs_py.topics.run_scoped`, docs/messages.md "Run id"), so markers of two runs never
replace each other and the recorder tells a stranger's from the run's.

Two outputs of the same markers (`marker_items`): `marker_array`, rclpy message objects
(the nodes publish them), and `encode_marker_array`, the CDR bytes straight from the arrays
(the embedded run records them): the bytes rclpy's ``serialize_message`` gives for
`marker_array`, in every byte that is not padding (`ucm_msgs_py.cdr` conventions: CDR_LE,
alignment from the end of the 4-byte encapsulation header, zero padding), about 50x faster
than building and serializing the messages.
"""

from __future__ import annotations

from collections.abc import Sequence
import struct
from typing import NamedTuple

import numpy as np

from ucm_msgs_py.topics import run_id_of_scoped, run_scoped

FRAME = 'world'
_AXIS_COLORS = ((1.0, 0.2, 0.2, 1.0), (0.2, 0.8, 0.2, 1.0), (0.2, 0.4, 1.0, 1.0))
# visualization_msgs/Marker constants (the message's own, without importing rclpy here)
ARROW, CYLINDER, LINE_STRIP, SPHERE_LIST, ADD = 0, 3, 4, 7, 0
_IDENTITY = (0.0, 0.0, 0.0, 1.0)
_ZERO3 = (0.0, 0.0, 0.0)


class MarkerItem(NamedTuple):
    """One Marker of a frame: what differs between markers (the rest is default)."""

    ns: str
    id: int
    type: int
    position: tuple  #: pose.position (x, y, z) [m]
    orientation: tuple  #: pose.orientation (x, y, z, w)
    scale: tuple  #: (x, y, z)
    color: tuple  #: RGBA
    points: np.ndarray  #: (k, 3) float64
    colors: np.ndarray  #: (k, 4) float64 (float32 in the message)


def _quaternion_from_z(direction: np.ndarray) -> tuple:
    """The rotation (x, y, z, w) taking +z to `direction` (for cylinders)."""
    d = direction / (np.linalg.norm(direction) or 1.0)
    axis = np.cross([0.0, 0.0, 1.0], d)
    s, c = np.linalg.norm(axis), d[2]
    if s < 1e-12:
        return (0.0, 0.0, 0.0, 1.0) if c > 0 else (1.0, 0.0, 0.0, 0.0)
    axis = axis / s
    half = 0.5 * np.arctan2(s, c)
    sin = np.sin(half)
    return (
        float(axis[0] * sin),
        float(axis[1] * sin),
        float(axis[2] * sin),
        float(np.cos(half)),
    )


def _colors(shape) -> np.ndarray:
    colors = np.asarray(shape.colors, dtype=float)
    if colors.ndim == 1:  # one colour for every point
        out = np.empty((len(shape.points), 4))
        out[:] = colors
        return out
    return colors


def _item_colors(shape, k: int) -> list:
    """One RGBA tuple per item (a single colour repeated)."""
    colors = np.asarray(shape.colors, dtype=float)
    if colors.ndim == 1:
        return [tuple(colors.tolist())] * k
    return [tuple(c) for c in colors.tolist()]


_NO_POINTS = np.zeros((0, 3))
_NO_COLORS = np.zeros((0, 4))


def marker_items(shapes: Sequence, run_id: str = '') -> list[MarkerItem]:
    """The markers of `shapes` (`ucm_dynamics.scene.Shape`), in publishing order; their
    ``ns`` is the shape's name scoped by `run_id`."""
    out = []
    for shape in shapes:
        name = run_scoped(run_id, shape.name)
        points = np.asarray(shape.points, dtype=float).reshape(-1, 3)
        s = float(shape.scale)
        if shape.kind in ('spheres', 'line_strip'):
            kind = SPHERE_LIST if shape.kind == 'spheres' else LINE_STRIP
            colors = _colors(shape)
            color = tuple(colors[0].tolist()) if len(colors) else (0.0, 0.0, 0.0, 1.0)
            out.append(
                MarkerItem(name, 0, kind, _ZERO3, _IDENTITY, (s, s, s), color, points,
                           colors)
            )  # fmt: skip
        elif shape.kind == 'arrows':
            vectors = np.asarray(shape.vectors, dtype=float).reshape(-1, 3)
            ends = np.stack([points, points + vectors], axis=1)  # (k, 2, 3): tail, head
            scale = (s, 2 * s, 3 * s)
            for i, color in enumerate(_item_colors(shape, len(points))):
                out.append(
                    MarkerItem(name, i, ARROW, _ZERO3, _IDENTITY, scale, color, ends[i],
                               _NO_COLORS)
                )  # fmt: skip
        elif shape.kind == 'axes':
            for i, (origin, frame) in enumerate(zip(points, shape.vectors, strict=True)):
                for j in range(3):
                    ends = np.array([origin, origin + shape.scale * frame[j]])
                    out.append(
                        MarkerItem(name, 3 * i + j, ARROW, _ZERO3, _IDENTITY,
                                   (0.1 * s, 0.2 * s, 0.2 * s), _AXIS_COLORS[j], ends,
                                   _NO_COLORS)
                    )  # fmt: skip
        else:  # cylinders
            colors = _item_colors(shape, len(points))
            for i, (centre, axis) in enumerate(zip(points, shape.vectors, strict=True)):
                axis = np.asarray(axis, dtype=float)
                out.append(
                    MarkerItem(name, i, CYLINDER, tuple(centre.tolist()),
                               _quaternion_from_z(axis), (s, s, float(np.linalg.norm(axis))),
                               colors[i], _NO_POINTS, _NO_COLORS)
                )  # fmt: skip
    return out


def marker_array(shapes: Sequence, stamp_ns: int, run_id: str = ''):
    """A ``MarkerArray`` of `shapes` (`ucm_dynamics.scene.Shape`) stamped `stamp_ns` [ns] of
    sim time, of the run `run_id`."""
    from geometry_msgs.msg import Point, Quaternion, Vector3
    from std_msgs.msg import ColorRGBA
    from visualization_msgs.msg import Marker, MarkerArray

    from ucm_msgs_py.codecs import stamp_to_time

    def point(p) -> Point:
        return Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))

    def color(c) -> ColorRGBA:
        return ColorRGBA(r=float(c[0]), g=float(c[1]), b=float(c[2]), a=float(c[3]))

    out = MarkerArray()
    for item in marker_items(shapes, run_id):
        m = Marker()
        m.header.frame_id = FRAME
        m.header.stamp = stamp_to_time(stamp_ns)
        m.ns = item.ns
        m.id = item.id
        m.type = item.type
        m.action = Marker.ADD
        m.pose.position = point(item.position)
        x, y, z, w = item.orientation
        m.pose.orientation = Quaternion(x=x, y=y, z=z, w=w)
        m.scale = Vector3(x=item.scale[0], y=item.scale[1], z=item.scale[2])
        m.color = color(item.color)
        m.points = [point(p) for p in item.points]
        m.colors = [color(c) for c in item.colors]
        out.markers.append(m)
    return out


# -- CDR ------------------------------------------------------------------------------------
# Byte by byte after the encapsulation header (``pos`` counts from its end): a Marker starts
# 4-aligned (header.stamp); frame_id, ns, id, type, action and the padding to the 8-aligned
# pose depend only on (ns, id, type, pos mod 8), so they are kept (`_middle`); then pose,
# scale (float64), color (float32), lifetime, frame_locked, 3 padding bytes and the points'
# count make 112 bytes ending 8-aligned, so the points (float64) follow without padding;
# then the colours' count, the colours (float32) and the constant tail.
_ENCAPSULATION = b'\x00\x01\x00\x00'
_U32 = struct.Struct('<I')
_STAMP = struct.Struct('<iI')
_BODY = struct.Struct('<10d4f8xB3xI')  # pose, scale, color, lifetime 0, frame_locked, count
_IDS = struct.Struct('<3i')


def _cdr_string(raw: bytes, pos: int) -> bytes:
    """A string at `pos`: padding to 4, length with the NUL, the bytes, the NUL."""
    return bytes(-pos % 4) + _U32.pack(len(raw) + 1) + raw + b'\x00'


def _tail(pos: int) -> bytes:
    """Everything after ``colors`` at a 4-aligned `pos`: texture_resource '', texture
    (zero stamp, frame_id '', format '', data []), uv_coordinates [], text '',
    mesh_resource '', mesh_file ('', []), mesh_use_embedded_materials false."""
    empty = _U32.pack(1) + b'\x00'  # a string '' (5 bytes)
    out = bytearray()
    for piece in ('s', 'stamp', 's', 's', 'u', 'u', 's', 's', 's', 'u'):
        here = pos + len(out)
        out += bytes(-here % 4)
        out += {'s': empty, 'stamp': bytes(8), 'u': bytes(4)}[piece]
    out += b'\x00'  # mesh_use_embedded_materials
    return bytes(out)


_TAIL = _tail(0)  # the same at any 4-aligned offset
_MIDDLES: dict[tuple, bytes] = {}


def _middle(ns: str, marker_id: int, marker_type: int, phase: int) -> bytes:
    """frame_id .. action and the padding to the pose, for a stamp at ``pos % 8 == phase``."""
    key = (ns, marker_id, marker_type, phase)
    out = _MIDDLES.get(key)
    if out is None:
        pos = phase + 8
        out = b''
        for raw in (FRAME.encode(), ns.encode()):
            piece = _cdr_string(raw, pos)
            out += piece
            pos += len(piece)
        pad = bytes(-pos % 4)
        out += pad + _IDS.pack(marker_id, marker_type, ADD)
        pos += len(pad) + 12
        out += bytes(-pos % 8)
        if len(_MIDDLES) > 4096:  # bounded: ids are stable, this is a safeguard
            _MIDDLES.clear()
        _MIDDLES[key] = out
    return out


def encode_marker_array(shapes: Sequence, stamp_ns: int, run_id: str = '') -> bytes:
    """The CDR bytes of ``marker_array(shapes, stamp_ns, run_id)`` without building
    messages."""
    return encode_items(marker_items(shapes, run_id), stamp_ns)


def encode_items(items: Sequence[MarkerItem], stamp_ns: int) -> bytes:
    """The CDR bytes of a MarkerArray of `items` (`marker_items`) stamped `stamp_ns`."""
    stamp = _STAMP.pack(*divmod(int(stamp_ns), 1_000_000_000))
    out = [_ENCAPSULATION, _U32.pack(len(items))]
    pos = 4  # bytes after the encapsulation header
    tail, body, u32 = _TAIL, _BODY.pack, _U32.pack
    for item in items:
        pad = -pos % 4
        pos += pad
        middle = _middle(item.ns, item.id, item.type, pos % 8)
        points = item.points
        count = len(points)
        head = body(*item.position, *item.orientation, *item.scale, *item.color, 0, count)
        data = points.tobytes() if count else b''  # float64, C order (little-endian host)
        colors = item.colors.astype('<f4').tobytes() if len(item.colors) else b''
        out += [bytes(pad), stamp, middle, head, data, u32(len(item.colors)), colors, tail]
        pos += 8 + len(middle) + 112 + len(data) + 4 + len(colors) + len(tail)
    return b''.join(out)


def stamp_from_cdr(data: bytes) -> int | None:
    """``header.stamp`` [ns] of the first marker of a serialized MarkerArray (its sim time:
    every marker of a ucm frame has the same), None for an array without markers."""
    if len(data) < 16 or data[0] != 0 or data[1] not in (0, 1):
        raise ValueError('`data` is not a CDR MarkerArray')
    order = '<' if data[1] == 1 else '>'
    (count,) = struct.unpack_from(order + 'I', data, 4)
    if not count:
        return None
    sec, nanosec = struct.unpack_from(order + 'iI', data, 8)
    return sec * 1_000_000_000 + nanosec


def run_ids_from_cdr(data: bytes) -> set[str]:
    """The run ids of the markers of a serialized MarkerArray (`run_id_of_scoped` of each
    ``ns``): ``{run_id}`` for a frame of one run, more for a mixed one, none when empty."""
    from rclpy.serialization import deserialize_message
    from visualization_msgs.msg import MarkerArray

    return {run_id_of_scoped(m.ns) for m in deserialize_message(data, MarkerArray).markers}

"""`ucm_dynamics.scene.Shape` lists <-> ``visualization_msgs/MarkerArray`` (frame ``world``).

One Marker per shape (SPHERE_LIST, LINE_STRIP, CYLINDER per item) or per item (ARROW,
three per axes frame), with ids stable by (namespace, index) so that a viewer replaces a
frame's markers instead of accumulating them.
"""

from __future__ import annotations

from collections.abc import Sequence

from geometry_msgs.msg import Point, Quaternion, Vector3
import numpy as np
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from ucm_msgs_py.codecs import stamp_to_time

FRAME = 'world'
_AXIS_COLORS = ((1.0, 0.2, 0.2, 1.0), (0.2, 0.8, 0.2, 1.0), (0.2, 0.4, 1.0, 1.0))


def _point(p) -> Point:
    return Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))


def _color(c) -> ColorRGBA:
    return ColorRGBA(r=float(c[0]), g=float(c[1]), b=float(c[2]), a=float(c[3]))


def _quaternion_from_z(direction: np.ndarray) -> Quaternion:
    """The rotation taking +z to `direction` (for cylinders)."""
    d = direction / (np.linalg.norm(direction) or 1.0)
    axis = np.cross([0.0, 0.0, 1.0], d)
    s, c = np.linalg.norm(axis), d[2]
    if s < 1e-12:
        return Quaternion(w=1.0) if c > 0 else Quaternion(x=1.0, w=0.0)
    axis = axis / s
    half = 0.5 * np.arctan2(s, c)
    return Quaternion(
        x=float(axis[0] * np.sin(half)),
        y=float(axis[1] * np.sin(half)),
        z=float(axis[2] * np.sin(half)),
        w=float(np.cos(half)),
    )


def _base(shape, stamp_ns: int, marker_type: int, index: int) -> Marker:
    m = Marker()
    m.header.frame_id = FRAME
    m.header.stamp = stamp_to_time(stamp_ns)
    m.ns = shape.name
    m.id = index
    m.type = marker_type
    m.action = Marker.ADD
    m.pose.orientation.w = 1.0
    return m


def _colors(shape) -> np.ndarray:
    colors = np.asarray(shape.colors, dtype=float)
    return np.broadcast_to(colors, (len(shape.points), 4)) if colors.ndim == 1 else colors


def marker_array(shapes: Sequence, stamp_ns: int) -> MarkerArray:
    """A ``MarkerArray`` of `shapes` (`ucm_dynamics.scene.Shape`) stamped `stamp_ns`."""
    out = MarkerArray()
    for shape in shapes:
        points = np.asarray(shape.points, dtype=float).reshape(-1, 3)
        colors = _colors(shape)
        if shape.kind in ('spheres', 'line_strip'):
            kind = Marker.SPHERE_LIST if shape.kind == 'spheres' else Marker.LINE_STRIP
            m = _base(shape, stamp_ns, kind, 0)
            m.scale = Vector3(x=shape.scale, y=shape.scale, z=shape.scale)
            m.points = [_point(p) for p in points]
            m.colors = [_color(c) for c in colors]
            m.color = _color(colors[0]) if len(colors) else ColorRGBA(a=1.0)
            out.markers.append(m)
        elif shape.kind == 'arrows':
            for i, (tail, vec) in enumerate(zip(points, shape.vectors, strict=True)):
                m = _base(shape, stamp_ns, Marker.ARROW, i)
                m.scale = Vector3(x=shape.scale, y=2 * shape.scale, z=3 * shape.scale)
                m.points = [_point(tail), _point(tail + vec)]
                m.color = _color(colors[i])
                out.markers.append(m)
        elif shape.kind == 'axes':
            for i, (origin, frame) in enumerate(zip(points, shape.vectors, strict=True)):
                for j in range(3):
                    m = _base(shape, stamp_ns, Marker.ARROW, 3 * i + j)
                    m.scale = Vector3(
                        x=0.1 * shape.scale, y=0.2 * shape.scale, z=0.2 * shape.scale
                    )
                    m.points = [_point(origin), _point(origin + shape.scale * frame[j])]
                    m.color = _color(_AXIS_COLORS[j])
                    out.markers.append(m)
        else:  # cylinders
            for i, (centre, axis) in enumerate(zip(points, shape.vectors, strict=True)):
                m = _base(shape, stamp_ns, Marker.CYLINDER, i)
                m.pose.position = _point(centre)
                m.pose.orientation = _quaternion_from_z(np.asarray(axis, dtype=float))
                height = float(np.linalg.norm(axis))
                m.scale = Vector3(x=shape.scale, y=shape.scale, z=height)
                m.color = _color(colors[i])
                out.markers.append(m)
    return out

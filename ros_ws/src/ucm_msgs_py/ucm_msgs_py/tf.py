"""The bodies' frames of a run as ``tf2_msgs/msg/TFMessage`` on ``/tf_static``, encoded here.

A wrench is drawn at its ``header.frame_id`` (the body it acts on: ``<run id>/m75``,
``<run id>/slave1``, ``<run id>/node31``), so a 3-D viewer (Foxglove) needs that frame's
place in ``world``, the markers' frame. Each recording holds one ``/tf_static`` message
(transient local, as tf2's static broadcaster offers it) with a transform ``world`` ->
body per frame: where the body is at t = 0 (`ucm_dynamics.outputs.Outputs.frames`), no
rotation.

tf2_msgs has no Jazzy wheel (docs/architecture.md), so no node can publish it through rclpy:
the file gets the bytes `encode_tf_static` builds (little-endian CDR, as rclpy serialises)
and the schema `ucm_msgs_py.schemas` vendors; the embedded run writes them itself, in ROS
runs the recorder does, from the ``tf_static`` parameter the launcher gives it
(`frames_param`): the same bytes either way.
"""

from __future__ import annotations

import struct

import numpy as np

TF_STATIC = '/tf_static'
TF_MESSAGE_TYPE = 'tf2_msgs/msg/TFMessage'
#: the markers' frame and the parent of every body frame
WORLD = 'world'
_NS = 1_000_000_000


class _Cdr:
    """Little-endian CDR with alignment relative to the data after the encapsulation."""

    def __init__(self) -> None:
        self.out = bytearray(b'\x00\x01\x00\x00')

    def align(self, size: int) -> None:
        self.out += b'\0' * (-(len(self.out) - 4) % size)

    def u32(self, value: int, fmt: str = '<I') -> None:
        self.align(4)
        self.out += struct.pack(fmt, value)

    def string(self, text: str) -> None:
        raw = text.encode()
        self.u32(len(raw) + 1)
        self.out += raw + b'\0'

    def f8(self, values) -> None:
        self.align(8)
        self.out += struct.pack(f'<{len(values)}d', *values)


def encode_tf_static(stamp_ns: int, children: list[str], translations: np.ndarray) -> bytes:
    """TFMessage bytes: one transform ``world`` -> ``children[i]`` per frame, translation
    ``translations[i]`` (f, 3) [m], rotation identity, stamped `stamp_ns`."""
    translations = np.asarray(translations, dtype=float).reshape(len(children), 3)
    sec, nanosec = divmod(int(stamp_ns), _NS)
    w = _Cdr()
    w.u32(len(children))
    for child, xyz in zip(children, translations, strict=True):
        w.u32(sec, '<i')
        w.u32(nanosec)
        w.string(WORLD)
        w.string(child)
        w.f8([float(x) for x in xyz])
        w.f8([0.0, 0.0, 0.0, 1.0])
    return bytes(w.out)


def frames_param(children: list[str], translations: np.ndarray) -> list[str]:
    """The recorder's ``tf_static`` parameter: ``'child x y z'`` per frame (exact floats)."""
    rows = np.asarray(translations, dtype=float).reshape(len(children), 3)
    return [
        ' '.join([c, *(repr(float(x)) for x in xyz)])
        for c, xyz in zip(children, rows, strict=True)
    ]


def parse_frames_param(entries: list[str]) -> tuple[list[str], np.ndarray]:
    """`frames_param`'s entries back as ``(children, translations (f, 3))``; ValueError (one
    line naming ``tf_static``) for an entry that is not ``'child x y z'``."""
    children, rows = [], []
    for entry in entries:
        parts = entry.split()
        try:
            if len(parts) != 4:
                raise ValueError
            rows.append([float(x) for x in parts[1:]])
        except ValueError:
            raise ValueError(f'`tf_static` entries must be "child x y z", got {entry!r}') from None
        children.append(parts[0])
    return children, np.array(rows, dtype=float).reshape(len(children), 3)

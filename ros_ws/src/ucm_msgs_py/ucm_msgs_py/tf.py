"""The bodies' frames of a run as ``tf2_msgs/msg/TFMessage`` on ``/tf``, encoded here.

A wrench is drawn at its ``header.frame_id`` (the body it acts on: ``<run id>/m75``,
``<run id>/slave1``, ``<run id>/node31``), so a 3-D viewer (Foxglove) needs that frame's
place in ``world``, the markers' frame, at every instant. Each recorded instant of a
controlled run has one ``/tf`` message stamped and logged at it, with a transform
``world`` -> body per frame: where the body is then
(`ucm_dynamics.outputs.Outputs.frames`), no rotation.

tf2_msgs has no Jazzy wheel (docs/architecture.md), so no node can publish it through rclpy:
the file gets the bytes `TFEncoder` builds (little-endian CDR, as rclpy serialises) and the
schema `ucm_msgs_py.schemas` vendors. A run's children are fixed, so, as for the encoders of
`ucm_msgs_py.cdr`, the message with zero data is a template and only the stamps and the
translations change from instant to instant: the embedded run and the recorder
(`ucm_bringup.frames`) fill it from the same state values, so both write the same bytes.
"""

from __future__ import annotations

from collections.abc import Sequence
import struct

import numpy as np

from ucm_msgs_py.qos import QosPolicy

TF = '/tf'
TF_MESSAGE_TYPE = 'tf2_msgs/msg/TFMessage'
#: the markers' frame and the parent of every body frame
WORLD = 'world'
#: what tf2's ``TransformBroadcaster`` offers (``DynamicBroadcasterQoS``: reliable,
#: volatile, keep_last 100)
TF_QOS = QosPolicy(depth=100)
_NS = 1_000_000_000
_IDENTITY = (0.0, 0.0, 0.0, 1.0)


class _Cdr:
    """Little-endian CDR with alignment relative to the data after the encapsulation."""

    def __init__(self) -> None:
        self.out = bytearray(b'\x00\x01\x00\x00')

    def align(self, size: int) -> None:
        self.out += b'\0' * (-(len(self.out) - 4) % size)

    def u32(self, value: int) -> None:
        self.align(4)
        self.out += struct.pack('<I', value)

    def string(self, text: str) -> None:
        raw = text.encode()
        self.u32(len(raw) + 1)
        self.out += raw + b'\0'

    def f8(self, values) -> int:
        """Append float64 `values`; return the offset of the first."""
        self.align(8)
        at = len(self.out)
        self.out += struct.pack(f'<{len(values)}d', *values)
        return at


class TFEncoder:
    """TFMessages of fixed children: transform i is ``world`` -> ``children[i]``.

    Per transform: ``header`` (stamp, ``frame_id`` = ``world``), ``child_frame_id``, then
    ``transform`` (translation x, y, z [m], rotation quaternion x, y, z, w), 7 float64
    aligned to 8. The stamps sit at `stamp_at`, the 7 float64 of each transform at
    `values_at`.
    """

    def __init__(self, children: Sequence[str]) -> None:
        self.children = tuple(children)
        w = _Cdr()
        w.u32(len(self.children))
        stamps, values = [], []
        for child in self.children:
            w.align(4)
            stamps.append(len(w.out))
            w.out += bytes(8)
            w.string(WORLD)
            w.string(child)
            values.append(w.f8([0.0, 0.0, 0.0, *_IDENTITY]))
        self.stamp_at, self.values_at = stamps, values
        self.template = np.frombuffer(bytes(w.out), np.uint8)
        self.size = self.template.size

    def encode_batch(self, stamps_ns, translations, rotations=None) -> np.ndarray:
        """k messages at once: ``(k, size)`` uint8, row i the message of instant i.

        Parameters
        ----------
        stamps_ns : array_like of int, shape (k,)
            ``header.stamp`` [ns] of every transform of message i.
        translations : array_like, shape (k, f, 3)
            Each frame's origin in ``world`` [m].
        rotations : array_like, shape (k, f, 4), optional
            Unit quaternions (x, y, z, w); default identity.
        """
        stamps = np.asarray(stamps_ns, dtype=np.int64).reshape(-1)
        k, f = stamps.size, len(self.children)
        values = np.empty((k, f, 7))
        values[:, :, :3] = np.asarray(translations, dtype=float).reshape(k, f, 3)
        values[:, :, 3:] = _IDENTITY if rotations is None else rotations
        sec, nanosec = np.divmod(stamps, _NS)
        stamp_rows = np.empty((k, 2), '<u4')
        stamp_rows[:, 0] = sec.astype('<i4').view('<u4')
        stamp_rows[:, 1] = nanosec
        out = np.empty((k, self.size), np.uint8)
        out[:] = self.template
        raw = stamp_rows.view(np.uint8)
        for i, (s, v) in enumerate(zip(self.stamp_at, self.values_at, strict=True)):
            out[:, s : s + 8] = raw
            out[:, v : v + 56] = np.ascontiguousarray(values[:, i]).view(np.uint8)
        return out

    def encode(self, stamp_ns: int, translations, rotations=None) -> bytes:
        """One message: `encode_batch` of one instant (translations (f, 3))."""
        one = None if rotations is None else np.asarray(rotations)[None]
        return self.encode_batch([stamp_ns], np.asarray(translations)[None], one)[0].tobytes()

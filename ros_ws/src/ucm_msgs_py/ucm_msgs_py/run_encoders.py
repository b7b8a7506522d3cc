"""The CDR bytes of the messages a run sends, encoded from arrays (no rclpy messages).

A plant node sends a state and an energy per tick, a controller node a control, one
wrench per actuated body and its diagnostics. Building those as rclpy messages and
serialising them costs ~0.17 ms for a 101-joint state here (`scripts/bench recording`); the
encoders of `ucm_msgs_py.cdr` write the same bytes in ~1.5 us, because the names, the
frame id (the run id) and the CDR prefix are fixed for a run and encoded once. The nodes
publish these bytes (``Publisher.publish(bytes)``) and the embedded run records them
(`ucm_bringup.embedded.SampleWriter`), so both put the very same bytes on the wire and
in the file (docs/messages.md).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ucm_msgs_py import cdr
from ucm_msgs_py.topics import run_scoped


class NamedEncoders:
    """JointState encoders keyed by their names (labels that are fixed for a run, found
    at the first message: energies, diagnostics)."""

    def __init__(self, run_id: str) -> None:
        self.run_id = run_id
        self._by_names: dict[tuple[str, ...], cdr.JointStateEncoder] = {}

    def __call__(self, names: Sequence[str]) -> cdr.JointStateEncoder:
        key = tuple(names)
        encoder = self._by_names.get(key)
        if encoder is None:
            encoder = self._by_names[key] = cdr.JointStateEncoder(key, self.run_id)
        return encoder


class PlantEncoders:
    """``/<plant>/state`` and ``/<plant>/energy`` of one run (docs/messages.md).

    Parameters
    ----------
    names : sequence of str
        The generalised coordinates (`Scenario.coordinate_names`).
    run_id : str
        ``header.frame_id`` of every message.
    """

    def __init__(self, names: Sequence[str], run_id: str) -> None:
        self.state_encoder = cdr.JointStateEncoder(names, run_id)
        self.named = NamedEncoders(run_id)

    def state(self, stamp_ns: int, q: np.ndarray, v: np.ndarray, effort: np.ndarray) -> bytes:
        """The state at `stamp_ns` [ns]: positions, velocities, the force applied over the
        interval that ends there."""
        return self.state_encoder.encode(stamp_ns, q, v, effort)

    def energy(self, stamp_ns: int, labels: Sequence[str], values: np.ndarray) -> bytes:
        """The energies [J] ``values`` (len(labels),) as ``name`` = `labels` and ``position``
        (velocity, effort zeros)."""
        return self.named(labels).encode(stamp_ns, values)


class ControllerEncoders:
    """``/<plant>/control``, ``/<plant>/wrench`` and the diagnostics of one run: the control
    names the actuated coordinates `actuated_names` (`Scenario.actuated_names`); every
    JointState carries `run_id` as ``header.frame_id``, every wrench ``<run_id>/<body>``."""

    def __init__(self, actuated_names: Sequence[str], run_id: str) -> None:
        self.control_encoder = cdr.JointStateEncoder(actuated_names, run_id)
        self.named = NamedEncoders(run_id)
        self.run_id = run_id
        self._wrench: cdr.WrenchEncoder | None = None
        self._wrench_bodies: tuple[str, ...] = ()

    def control(self, stamp_ns: int, effort: np.ndarray) -> bytes:
        """The generalised control force [N or N m] answering the state of `stamp_ns`."""
        return self.control_encoder.encode(stamp_ns, None, None, effort)

    def wrench_encoder(self, frames: Sequence[str]) -> cdr.WrenchEncoder:
        """The wrench encoder of the actuated bodies `frames` (fixed for a run); its frame
        ids are the bodies scoped by the run id (`ucm_msgs_py.topics.run_scoped`)."""
        if self._wrench is None or self._wrench_bodies != tuple(frames):
            self._wrench_bodies = tuple(frames)
            self._wrench = cdr.WrenchEncoder([run_scoped(self.run_id, f) for f in frames])
        return self._wrench

    def wrenches(self, stamp_ns: int, frames: Sequence[str], forces, torques) -> list[bytes]:
        """One WrenchStamped per body in `frames`: force [N], torque [N m], shape (k, 3)."""
        return self.wrench_encoder(frames).encode(stamp_ns, forces, torques)

    def diagnostic(self, stamp_ns: int, names: Sequence[str], values, rates) -> bytes:
        """A diagnostic (e.g. constraint errors): ``position`` = values, ``velocity`` =
        their rates."""
        return self.named(names).encode(stamp_ns, values, rates)

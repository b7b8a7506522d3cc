"""A plant's declared outputs: the messages its nodes and its embedded run publish.

Each output is one pure function over a batch of k samples, ``t`` (k,) [s] and ``q, v, u``
(k, n), that returns arrays with a leading axis of k. The embedded run records many samples
at once through it; the nodes call it with k = 1 (``q[None]``). Lockstep and embedded runs
thus share one function per message, and their recordings agree bit for bit as long as row
i does not depend on the other rows (elementwise operations and reductions along a row;
not a matrix product across samples, whose rounding depends on k).

- plant (``/<plant>/state`` effort, ``/<plant>/energy``, ``/<plant>/markers``);
- controller (``/<plant>/wrench``, ``/<controller>/<suffix>``), from the control ``u``.

The markers are a picture of one instant and drawn at a visual rate, so they are the one
per-sample output: ``markers(scenario, t, q, v, u)`` with ``t`` a float and ``q, v, u``
(n,).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

#: (frames, forces (k, f, 3) [N], torques (k, f, 3) [N m]) of the f actuated bodies
Wrenches = tuple[list[str], np.ndarray, np.ndarray]
#: diagnostic topic suffix -> (names, position-like values (k, a), velocity-like (k, b))
Diagnostics = dict[str, tuple[list[str], np.ndarray, np.ndarray]]


def applied_force(scenario, u: np.ndarray) -> np.ndarray:
    """The state's effort when it is the generalised force ``u`` (k, n) itself."""
    return u


def no_wrenches(scenario, u: np.ndarray) -> Wrenches:
    """The wrenches of a plant without actuated bodies: none, for each of k controls."""
    none = np.zeros((u.shape[0], 0, 3))
    return [], none, none


def no_diagnostics(scenario, t: np.ndarray, q: np.ndarray, v: np.ndarray) -> Diagnostics:
    """A plant without diagnostic topics."""
    return {}


@dataclass(frozen=True)
class Outputs:
    """The named outputs of one plant, each written once over a batch of k samples.

    Attributes
    ----------
    energies : callable
        ``energies(scenario, t, q, v) -> {label: (k,)}`` [J] for ``/<plant>/energy``
        (labels fixed for a run, in message order).
    state_effort : callable
        ``state_effort(scenario, u) -> (k, n)``: the state message's effort for the applied
        generalised force ``u`` (k, n) (default ``u``; e.g. the torques I_i u_i).
    wrenches : callable
        ``wrenches(scenario, u) -> (frames, forces (k, f, 3), torques (k, f, 3))`` for
        ``/<plant>/wrench``, from the controller's answers ``u`` (k, n).
    diagnostics : callable
        ``diagnostics(scenario, t, q, v) -> {suffix: (names, (k, a), (k, b))}`` for
        ``/<controller>/<suffix>`` (e.g. the constraint error and its rate).
    markers : callable, optional
        ``markers(scenario, t, q, v, u) -> [ucm_dynamics.scene.Shape]``: the 3-D picture of
        one instant for ``/<plant>/markers`` (``t`` float, ``q, v, u`` (n,); ``u`` the force
        applied over the interval ending at t). None: the plant draws nothing.
    frames : callable, optional
        ``frames(scenario, q) -> (k, f, 3)`` [m]: where in ``world`` the body of each
        wrench frame (the names `wrenches` gives, in order) is at each of k states ``q``
        (k, n), as the markers draw it; recordings place the frames there on ``/tf`` at
        every recorded instant (`ucm_bringup.frames`), no rotation (a wrench's components
        are world axes). None: no frames.
    """

    energies: Callable[..., dict[str, np.ndarray]]
    state_effort: Callable[..., np.ndarray] = applied_force
    wrenches: Callable[..., Wrenches] = no_wrenches
    diagnostics: Callable[..., Diagnostics] = no_diagnostics
    markers: Callable[..., list] | None = None
    frames: Callable[..., np.ndarray] | None = None


def energy_table(named: Mapping[str, np.ndarray]) -> tuple[list[str], np.ndarray]:
    """The energy output ``{label: (k,)}`` as ``(labels, values (k, len(labels)))`` [J]:
    the rows of the energy messages."""
    columns = list(named.values())
    values = np.empty((len(columns[0]) if columns else 0, len(columns)))
    for j, column in enumerate(columns):
        values[:, j] = column
    return list(named), values


def stacked(rows: list[Mapping[str, float]]) -> dict[str, np.ndarray]:
    """Per-sample ``{label: value}`` rows as one ``{label: (k,)}`` output, for a plant
    whose physics is evaluated state by state (k >= 1 rows, the same labels)."""
    return {label: np.array([row[label] for row in rows], dtype=float) for label in rows[0]}

"""Beam constraints in nodal coordinates e (thesis ch. 6; spec beam.md §8, §12).

Every constraint of chapter 6 selects nodal coordinates of e and prescribes them in time::

    phi(e, t) = S e - r(t) = 0,     S = rows of the identity (`constraints.selection_matrix`)
    A = S,   b = r''(t) - c phi' - k phi                  (stabilised, spec §12, eq. 6.8)

so each group is a `ucm_dynamics.constraints.LinearConstraint` in e-space. The law maps it to
the reduced coordinates f of the clamp (e = B f + C): A_f = A B, b_f = b [R-9]
(`LinearConstraint.reduced`).

Groups, each with the scenario field it comes from (for one-line errors):

- `fixed_coordinates` / `fixed_nodes`: coordinates held at their start (reference) values,
  e.g. all 12 coordinates of the tip node 31 (Ex. 1, eq. 6.14);
- `prescribed_position`: a node's position r held at a constant point (Ex. 2's node 21,
  eq. 6.18) or moved along a `CircleTrajectory` (Ex. 3, eq. 6.20-6.22 with c, k; Ex. 4, eq.
  6.28-6.30 with the smooth envelope 1 - e^(-alpha t)).

Nodes are numbered from 1 as in the thesis: node 1 is the clamped root, node n_e + 1 the tip.
Coordinates are named ``node<k>.<vector>.<axis>`` with vector r, rx, ry, rz (ryz for the
lower-order and 3253 elements) and axis x, y, z, e.g. ``node31.r.x``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math

import numpy as np

from ucm_dynamics.beam import elements
from ucm_dynamics.beam.physics import BeamPhysics
from ucm_dynamics.constraints import LinearConstraint, selection_matrix

__all__ = [
    'AXES',
    'CircleTrajectory',
    'NodalConstraint',
    'coordinate_index',
    'coordinate_name',
    'coordinate_names',
    'fixed_coordinates',
    'fixed_nodes',
    'node_distance',
    'prescribed_position',
    'vector_labels',
]

AXES = ('x', 'y', 'z')
#: relative slack of the reach checks (a target exactly at the node's arc length is allowed)
_REACH_SLACK = 1e-9


def vector_labels(element: str) -> tuple[str, ...]:
    """Names of one node's nodal vectors in storage order: ``('r', 'rx', 'ry', 'rz')``..."""
    return tuple('r' if op == '1' else f'r{op}' for op in elements.nodal_operators(element))


def coordinate_name(model: BeamPhysics, e_index: int) -> str:
    """``node<k>.<vector>.<axis>`` of the 0-based index of e (node k 1-based)."""
    labels = vector_labels(model.params.element)
    node, rest = divmod(int(e_index), 3 * len(labels))
    vector, axis = divmod(rest, 3)
    return f'node{node + 1}.{labels[vector]}.{AXES[axis]}'


def coordinate_names(model: BeamPhysics, e_indices: Sequence[int] | None = None) -> list[str]:
    """Names of e-indices (default: every free coordinate, in f order)."""
    indices = model.clamp.free if e_indices is None else e_indices
    return [coordinate_name(model, i) for i in indices]


def _check_node(model: BeamPhysics, node, field: str) -> int:
    """A 1-based node number within the beam, as int."""
    n_nodes = model.n_nodes
    if (
        isinstance(node, bool)
        or not isinstance(node, int | np.integer)
        or not (1 <= node <= n_nodes)
    ):
        raise ValueError(
            f'`{field}` names node {node!r}; the {model.params.n_elements}-element beam has '
            f'nodes 1..{n_nodes}'
        )
    return int(node)


def coordinate_index(model: BeamPhysics, name: str, field: str = 'coordinate') -> int:
    """0-based index in e of a coordinate named ``node<k>.<vector>.<axis>``."""
    labels = vector_labels(model.params.element)
    parts = name.split('.') if isinstance(name, str) else []
    if len(parts) != 3 or not parts[0].startswith('node') or not parts[0][4:].isdigit():
        raise ValueError(
            f'`{field}` entry {name!r} must be node<k>.<vector>.<axis>, e.g. node31.r.x'
        )
    node = _check_node(model, int(parts[0][4:]), field)
    if parts[1] not in labels or parts[2] not in AXES:
        raise ValueError(
            f'`{field}` entry {name!r}: vector must be one of {", ".join(labels)} and axis one '
            'of x, y, z'
        )
    return ((node - 1) * len(labels) + labels.index(parts[1])) * 3 + AXES.index(parts[2])


def node_distance(model: BeamPhysics, node: int) -> float:
    """Arc length [m] of 1-based `node` from the clamp along the undeformed beam."""
    return (node - 1) * model.params.element_length


def _position_indices(model: BeamPhysics, node: int) -> np.ndarray:
    """e-indices of the position r of 1-based `node`."""
    block = 3 * model.vectors_per_node
    return (node - 1) * block + np.arange(3)


def _reject_clamped(model: BeamPhysics, e_indices: np.ndarray, field: str) -> None:
    clamped = np.intersect1d(e_indices, model.clamp.fixed)
    if clamped.size:
        names = ', '.join(coordinate_name(model, i) for i in clamped)
        raise ValueError(
            f'`{field}` constrains {names}, which the {model.params.clamp} clamp already fixes '
            '(spec §8); constrain free coordinates only'
        )


def _check_gains(c: float, k: float, field: str) -> tuple[float, float]:
    out = []
    for name, value in (('c', c), ('k', k)):
        if (
            isinstance(value, bool)
            or not isinstance(value, int | float)
            or not (math.isfinite(value) and value >= 0)
        ):
            raise ValueError(f'`{field}` gain {name} must be a finite number >= 0, got {value!r}')
        out.append(float(value))
    return out[0], out[1]


@dataclass(frozen=True)
class CircleTrajectory:
    """A point on a circle, optionally with a smooth start (spec §12, Ex. 3 and Ex. 4).

    ::

        p(t)  = centre + R g(t) [sin(w t + phase) e_a + cos(w t + phase) e_b]
        g(t)  = 1                      (alpha = 0: the circle from t = 0, eq. 6.21-6.22)
        g(t)  = 1 - exp(-alpha t)      (alpha > 0: spirals out from the centre, eq. 6.29-6.30)

    with ``(a, b) = axes`` (default ``('y', 'z')``: y = R g sin, z = R g cos, [R-12]). The
    derivatives are exact: ``p' = R [g' s + g w c]`` and ``p'' = R [(g'' - g w^2) s + 2 g' w
    c]`` along ``s = sin e_a + cos e_b`` and ``c = cos e_a - sin e_b``; for alpha > 0 these
    are eq. 6.32's ``beta sin + gamma cos`` and ``beta cos - gamma sin``.

    Parameters
    ----------
    centre : ndarray, shape (3,), [m]
    radius : float, [m]
        R >= 0 (0 is the constant point `centre`).
    omega : float, [rad/s]
    alpha : float, [1/s]
        Envelope rate >= 0 (0: no envelope).
    phase : float, [rad]
    axes : (str, str)
        The two distinct axes of the circle's plane: sine on the first, cosine on the second.
    """

    centre: np.ndarray
    radius: float
    omega: float
    alpha: float = 0.0
    phase: float = 0.0
    axes: tuple[str, str] = ('y', 'z')

    def __post_init__(self) -> None:
        centre = np.array(self.centre, dtype=float).reshape(-1)
        if centre.shape != (3,) or not np.all(np.isfinite(centre)):
            raise ValueError(f'`centre` must be 3 finite numbers [m], got {self.centre!r}')
        centre.setflags(write=False)
        object.__setattr__(self, 'centre', centre)
        for name, non_negative in (
            ('radius', True),
            ('omega', False),
            ('alpha', True),
            ('phase', False),
        ):
            value = getattr(self, name)
            if (
                isinstance(value, bool)
                or not isinstance(value, int | float | np.floating)
                or not math.isfinite(value)
                or (non_negative and value < 0)
            ):
                allowed = 'a finite number >= 0' if non_negative else 'a finite number'
                raise ValueError(f'`{name}` must be {allowed}, got {value!r}')
            object.__setattr__(self, name, float(value))
        axes = tuple(self.axes)
        if len(axes) != 2 or axes[0] == axes[1] or any(a not in AXES for a in axes):
            raise ValueError(f'`axes` must be two distinct of x, y, z, got {self.axes!r}')
        object.__setattr__(self, 'axes', axes)
        object.__setattr__(self, '_slots', (AXES.index(axes[0]), AXES.index(axes[1])))

    @property
    def farthest(self) -> float:
        """The largest distance [m] of the path from the origin is at most ``|centre| + R``."""
        return float(np.linalg.norm(self.centre)) + self.radius

    def _envelope(self, t: float) -> tuple[float, float, float]:
        if self.alpha == 0.0:
            return 1.0, 0.0, 0.0
        decay = math.exp(-self.alpha * t)
        return 1.0 - decay, self.alpha * decay, -self.alpha * self.alpha * decay

    def _frame(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``s = sin e_a + cos e_b`` and ``c = ds/d(w t) = cos e_a - sin e_b``."""
        angle = self.omega * t + self.phase
        sine, cosine = math.sin(angle), math.cos(angle)
        a, b = AXES.index(self.axes[0]), AXES.index(self.axes[1])
        s = np.zeros(3)
        c = np.zeros(3)
        s[a], s[b] = sine, cosine
        c[a], c[b] = cosine, -sine
        return s, c

    def position(self, t: float) -> np.ndarray:
        """p(t) [m]."""
        g, _, _ = self._envelope(t)
        s, _ = self._frame(t)
        return self.centre + (self.radius * g) * s

    def velocity(self, t: float) -> np.ndarray:
        """p'(t) [m/s]."""
        g, dg, _ = self._envelope(t)
        s, c = self._frame(t)
        return self.radius * (dg * s + g * self.omega * c)

    def acceleration(self, t: float) -> np.ndarray:
        """p''(t) [m/s^2]."""
        g, dg, ddg = self._envelope(t)
        s, c = self._frame(t)
        w = self.omega
        return self.radius * ((ddg - g * w * w) * s + (2.0 * dg * w) * c)

    def state(self, t: float) -> np.ndarray:
        """``[p, p', p'']`` at `t`, shape (3, 3), in one evaluation (the law's inner loop)."""
        g, dg, ddg = self._envelope(t)
        angle = self.omega * t + self.phase
        sine, cosine = math.sin(angle), math.cos(angle)
        R, w = self.radius, self.omega
        a, b = self._slots
        radial, tangential = R * (ddg - g * w * w), R * 2.0 * dg * w
        out = np.zeros((3, 3))
        out[0] = self.centre  # rows p, p', p''
        out[0, a] += R * g * sine
        out[0, b] += R * g * cosine
        out[1, a] = R * (dg * sine + g * w * cosine)
        out[1, b] = R * (dg * cosine - g * w * sine)
        out[2, a] = radial * sine + tangential * cosine
        out[2, b] = radial * cosine - tangential * sine
        return out


@dataclass(frozen=True)
class NodalConstraint:
    """One group of selection rows of e with a common target law and gains.

    Attributes
    ----------
    constraint : LinearConstraint
        ``S e - r(t) = 0`` in e-space (``A_rows`` of shape (h, 3 P n_nodes)).
    e_indices : ndarray of int, shape (h,)
        The selected coordinates of e, in row order.
    names : tuple of str
        Row names ``node<k>.<vector>.<axis>``.
    field : str
        The scenario field the rows come from (named in error messages).
    trajectory : CircleTrajectory or None
        The moving target of a `prescribed_position` group (its ``state(t)`` gives r, r',
        r'' at once); None when the target is constant.
    """

    constraint: LinearConstraint
    e_indices: np.ndarray
    names: tuple[str, ...]
    field: str
    trajectory: CircleTrajectory | None = None


def _group(model, e_indices, target, c, k, field) -> NodalConstraint:
    """Selection rows of `e_indices` held at a constant `target` or on a trajectory."""
    e_indices = np.asarray(e_indices, dtype=int)
    _reject_clamped(model, e_indices, field)
    c, k = _check_gains(c, k, field)
    S = selection_matrix(e_indices, model.clamp.n_coordinates)
    if isinstance(target, CircleTrajectory):
        constraint = LinearConstraint(
            S, target.position, target.velocity, target.acceleration, c, k
        )
        trajectory = target
    else:
        constraint = LinearConstraint(S, target, None, None, c, k)
        trajectory = None
    names = tuple(coordinate_name(model, i) for i in e_indices)
    return NodalConstraint(constraint, e_indices, names, field, trajectory)


def fixed_coordinates(
    model: BeamPhysics,
    coordinates: Sequence[int | str],
    *,
    c: float = 0.0,
    k: float = 0.0,
    field: str = 'control.fix_coordinates',
) -> NodalConstraint:
    """Hold coordinates of e at their reference values (the straight start, spec §9).

    Parameters
    ----------
    model : BeamPhysics
    coordinates : sequence of str or int
        Names ``node<k>.<vector>.<axis>`` or 0-based e-indices; non-empty.
    c, k : float, [1/s], [1/s^2]
        Stabilisation gains (0: ``phi'' = 0`` as the thesis's Ex. 1-2).
    field : str
        Scenario field named in errors.
    """
    if len(coordinates) == 0:
        raise ValueError(f'`{field}` must name at least one coordinate')
    size = model.clamp.n_coordinates
    indices = []
    for entry in coordinates:
        if isinstance(entry, str):
            indices.append(coordinate_index(model, entry, field))
        elif isinstance(entry, int | np.integer) and not isinstance(entry, bool):
            if not 0 <= entry < size:
                raise ValueError(f'`{field}` index {entry} is outside e (0..{size - 1})')
            indices.append(int(entry))
        else:
            raise ValueError(f'`{field}` entries must be names or integer indices, got {entry!r}')
    indices = np.array(indices, dtype=int)
    reference = model.reference.reshape(-1)[indices].copy()
    return _group(model, indices, reference, c, k, field)


def fixed_nodes(
    model: BeamPhysics,
    nodes: Sequence[int],
    *,
    c: float = 0.0,
    k: float = 0.0,
    field: str = 'control.fix_nodes',
) -> NodalConstraint:
    """Hold every coordinate of the 1-based `nodes` at its reference value (Ex. 1, eq. 6.14).

    For the thesis's tip node 31 these are the 12 rows of A_f = [O I_12] (eq. 6.15).
    """
    if len(nodes) == 0:
        raise ValueError(f'`{field}` must name at least one node')
    block = 3 * model.vectors_per_node
    indices = []
    for node in nodes:
        node = _check_node(model, node, field)
        indices.extend((node - 1) * block + np.arange(block))
    return fixed_coordinates(model, indices, c=c, k=k, field=field)


def prescribed_position(
    model: BeamPhysics,
    node: int,
    target: np.ndarray | CircleTrajectory | None = None,
    *,
    c: float = 0.0,
    k: float = 0.0,
    field: str = 'control.track',
) -> NodalConstraint:
    """Prescribe the position r of 1-based `node`: a constant point or a circle (spec §12).

    Parameters
    ----------
    model : BeamPhysics
    node : int
        1-based node number (thesis: 21 in Ex. 2, the tip 31 in Ex. 3-4).
    target : ndarray (3,), CircleTrajectory or None
        The point [m] (None: the node's reference position), or the path.
    c, k : float, [1/s], [1/s^2]
        ``phi'' + c phi' + k phi = 0`` on the three rows (Ex. 3: c = 160, k = 6400).
    field : str
        Scenario group named in errors (``<field>.nodes``, ``<field>.radius``,
        ``<field>.center``).

    Raises
    ------
    ValueError
        If the node is outside the beam or clamped, or the target is out of reach: a point
        farther from the clamp than the node's arc length X, or a circle whose radius or
        centre offset exceeds X. (A circle about the undeformed tip, Ex. 3, reaches
        sqrt(L^2 + R^2) > L: the controlled beam stretches slightly.)
    """
    node = _check_node(model, node, f'{field}.nodes')
    indices = _position_indices(model, node)
    _reject_clamped(model, indices, f'{field}.nodes')
    reach = node_distance(model, node) * (1.0 + _REACH_SLACK)
    if target is None:
        target = model.reference.reshape(-1)[indices].copy()
    if isinstance(target, CircleTrajectory):
        offset = float(np.linalg.norm(target.centre))
        for name, value in (('radius', target.radius), ('center', offset)):
            if value > reach:
                what = 'radius' if name == 'radius' else 'centre offset from the clamp'
                raise ValueError(
                    f'`{field}.{name}`: the circle of node {node} is out of reach ({what} '
                    f'{value:.4g} m; the node is {node_distance(model, node):.4g} m along the '
                    'beam)'
                )
        return _group(model, indices, target, c, k, field)
    point = np.array(target, dtype=float).reshape(-1)
    if point.shape != (3,) or not np.all(np.isfinite(point)):
        raise ValueError(f'`{field}.center`: position of node {node} must be 3 finite numbers')
    distance = float(np.linalg.norm(point))
    if distance > reach:
        raise ValueError(
            f'`{field}.center`: position of node {node} is {distance:.4g} m from the clamp, out '
            f'of reach (the node is {node_distance(model, node):.4g} m along the beam)'
        )
    return _group(model, indices, point, c, k, field)

"""Constraint objects turned into the second-order form ``A q'' = b`` (spec §1.2, §2.5).

Every constraint has ``rows(t, q, v) -> (A, b)`` with ``A`` of shape (m_i, n) and ``b`` of
shape (m_i,), and ``error(t, q, v)``, the constraint value itself (``phi`` or ``psi``).
`stack` concatenates several constraints for `ucm_dynamics.fundamental.uk_force`.

Stabilisation (spec §1.2, eq. 2.3-2.5), so that a start off the manifold returns to it::

    holonomic     phi(q, t) = 0       ->  phi'' + c phi' + k phi = 0     (c, k >= 0)
    nonholonomic  psi(q, q', t) = 0   ->  psi'  + gamma psi      = 0     (gamma >= 0)

Both are linear in ``q''``. With ``Phi_q = dphi/dq`` and ``phi' = Phi_q q' + phi_t``::

    phi'' = Phi_q q'' + gamma_terms,    gamma_terms = (d/dq (Phi_q q')) q' + 2 Phi_qt q' + Phi_tt
    A = Phi_q,                          b = -gamma_terms - c phi' - k phi

    psi'  = (dpsi/dq') q'' + drift,     drift = (dpsi/dq) q' + dpsi/dt
    A = dpsi/dq',                       b = -drift - gamma psi

User callables take ``(t, q)`` or ``(t, q, v)`` (time first, as the integrators' ``accel``);
``energy`` takes ``(q, v)`` as the plant models' ``energy``.

The lattice's energy objective (spec §2.5, eq. 3.12-3.17) is `EnergyConstraint` plus
`NoControlConstraint` on the unactuated coordinates::

    A = [ q'^T M ],   b = [ q'^T F - gamma (H - H*) ],   gamma = alpha0 q_C'^T M_C q_C'
        [ N M    ]        [ N F                     ]
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from ucm_dynamics.fundamental import MassMatrix, as_mass_matrix

__all__ = [
    'Constraint',
    'EnergyConstraint',
    'HolonomicConstraint',
    'LinearConstraint',
    'NoControlConstraint',
    'NonholonomicConstraint',
    'complement',
    'energy_control_constraints',
    'energy_gamma',
    'energy_rows',
    'errors',
    'no_control_rows',
    'selection_matrix',
    'stack',
]

Array = np.ndarray


class Constraint(Protocol):
    """What `stack` needs from a constraint."""

    def rows(self, t: float, q: Array, v: Array) -> tuple[Array, Array]:
        """``(A_i, b_i)`` of shapes (m_i, n) and (m_i,) at time `t` and state (q, v)."""
        ...

    def error(self, t: float, q: Array, v: Array) -> Array:
        """Constraint value (``phi`` or ``psi``), shape (m_i,); zero on the manifold."""
        ...


def _check_gain(value: float, name: str) -> float:
    value = float(value)
    if not (np.isfinite(value) and value >= 0.0):
        raise ValueError(f'`{name}` must be a finite float >= 0, got {value!r}')
    return value


def _check_callable(value: object, name: str) -> None:
    if not callable(value):
        raise ValueError(f'`{name}` must be callable, got {type(value).__name__}')


def _rows_checked(A: Array, b: Array, n: int, who: str) -> tuple[Array, Array]:
    """Promote a single row to 2-D and check that ``A`` is (m, n) and ``b`` is (m,)."""
    A = np.atleast_2d(np.asarray(A, dtype=float))
    b = np.atleast_1d(np.asarray(b, dtype=float))
    if A.ndim != 2 or A.shape[1] != n or b.shape != (A.shape[0],):
        raise ValueError(
            f'{who}: expected A of shape (m, {n}) and b of shape (m,), got {A.shape} and {b.shape}'
        )
    return A, b


@dataclass(frozen=True)
class HolonomicConstraint:
    """Holonomic constraints ``phi(q, t) = 0`` stabilised as ``phi'' + c phi' + k phi = 0``.

    Parameters
    ----------
    phi : callable ``(t, q) -> ndarray (h,)``
        Constraint values [m or rad].
    jacobian : callable ``(t, q) -> ndarray (h, n)``
        ``Phi_q = dphi/dq``.
    gamma_terms : callable ``(t, q, v) -> ndarray (h,)``
        The part of ``phi''`` without ``q''``: ``(d/dq (Phi_q v)) v + 2 Phi_qt v + Phi_tt``
        [m/s^2].
    phi_t : callable ``(t, q) -> ndarray (h,)`` or None
        Explicit time derivative ``dphi/dt`` [m/s]; None for scleronomic constraints.
    c : float, [1/s]
        Velocity gain, >= 0.
    k : float, [1/s^2]
        Position gain, >= 0. ``c = k = 0`` keeps ``phi'' = 0`` (no return to the manifold).
    """

    phi: Callable[[float, Array], Array]
    jacobian: Callable[[float, Array], Array]
    gamma_terms: Callable[[float, Array, Array], Array]
    phi_t: Callable[[float, Array], Array] | None = None
    c: float = 0.0
    k: float = 0.0

    def __post_init__(self) -> None:
        for name in ('phi', 'jacobian', 'gamma_terms'):
            _check_callable(getattr(self, name), name)
        if self.phi_t is not None:
            _check_callable(self.phi_t, 'phi_t')
        object.__setattr__(self, 'c', _check_gain(self.c, 'c'))
        object.__setattr__(self, 'k', _check_gain(self.k, 'k'))

    def error(self, t: float, q: Array, v: Array | None = None) -> Array:
        """``phi(q, t)``, shape (h,)."""
        return np.atleast_1d(np.asarray(self.phi(t, q), dtype=float))

    def error_rate(self, t: float, q: Array, v: Array) -> Array:
        """``phi' = Phi_q v + phi_t``, shape (h,)."""
        rate = np.atleast_2d(self.jacobian(t, q)) @ v
        return rate + self.phi_t(t, q) if self.phi_t is not None else rate

    def rows(self, t: float, q: Array, v: Array) -> tuple[Array, Array]:
        """``A = Phi_q``, ``b = -gamma_terms - c phi' - k phi``."""
        A = np.atleast_2d(np.asarray(self.jacobian(t, q), dtype=float))
        if A.ndim != 2 or A.shape[1] != np.size(q):
            raise ValueError(
                f'HolonomicConstraint: `jacobian` must return (h, {np.size(q)}), got {A.shape}'
            )
        rate = A @ v + (self.phi_t(t, q) if self.phi_t is not None else 0.0)
        b = -np.asarray(self.gamma_terms(t, q, v), dtype=float) - self.c * rate
        b = b - self.k * self.error(t, q)
        return _rows_checked(A, b, np.size(q), 'HolonomicConstraint')


def _as_target(value, name: str) -> Callable[[float], Array] | None:
    """A target given as None, a constant array or a callable of t."""
    if value is None or callable(value):
        return value
    constant = np.atleast_1d(np.asarray(value, dtype=float))
    if not np.all(np.isfinite(constant)):
        raise ValueError(f'`{name}` must be finite')
    return lambda t: constant


@dataclass(frozen=True)
class LinearConstraint:
    """Affine holonomic constraints ``R q - r(t) = 0``, stabilised like `HolonomicConstraint`.

    ``A = R``, ``b = r''(t) - c (R v - r'(t)) - k (R q - r(t))``.

    Parameters
    ----------
    A_rows : ndarray, shape (h, n)
        Constant matrix ``R`` (a single row may be given 1-D).
    target : ndarray (h,), callable ``t -> ndarray (h,)``, or None
        ``r(t)`` [m]; None is zero.
    target_dot, target_ddot : same forms as `target`
        ``r'(t)`` [m/s] and ``r''(t)`` [m/s^2]. Required when `target` is callable; None is
        zero.
    c, k : float
        Gains [1/s], [1/s^2], >= 0.
    """

    A_rows: Array
    target: Callable[[float], Array] | Array | None = None
    target_dot: Callable[[float], Array] | Array | None = None
    target_ddot: Callable[[float], Array] | Array | None = None
    c: float = 0.0
    k: float = 0.0

    def __post_init__(self) -> None:
        R = np.atleast_2d(np.asarray(self.A_rows, dtype=float))
        if R.ndim != 2 or not np.all(np.isfinite(R)):
            raise ValueError('`A_rows` must be a finite 2-D array (h, n)')
        object.__setattr__(self, 'A_rows', R)
        if callable(self.target) and (self.target_dot is None or self.target_ddot is None):
            raise ValueError(
                '`target_dot` and `target_ddot` are required when `target` is a function of t'
            )
        for name in ('target', 'target_dot', 'target_ddot'):
            object.__setattr__(self, name, _as_target(getattr(self, name), name))
        object.__setattr__(self, 'c', _check_gain(self.c, 'c'))
        object.__setattr__(self, 'k', _check_gain(self.k, 'k'))

    def _value(self, name: str, t: float) -> Array | float:
        function = getattr(self, name)
        return 0.0 if function is None else function(t)

    def error(self, t: float, q: Array, v: Array | None = None) -> Array:
        """``R q - r(t)``, shape (h,)."""
        return self.A_rows @ q - self._value('target', t)

    def error_rate(self, t: float, q: Array, v: Array) -> Array:
        """``R v - r'(t)``, shape (h,)."""
        return self.A_rows @ v - self._value('target_dot', t)

    def rows(self, t: float, q: Array, v: Array) -> tuple[Array, Array]:
        """``A = R``, ``b = r'' - c phi' - k phi``."""
        R = self.A_rows
        b = self._value('target_ddot', t) - self.c * self.error_rate(t, q, v)
        b = b - self.k * self.error(t, q)
        return _rows_checked(R, np.broadcast_to(b, R.shape[:1]), np.size(q), 'LinearConstraint')

    def reduced(self, free: Sequence[int], offset: Array) -> LinearConstraint:
        """The same constraint in reduced coordinates ``f`` with ``q = B f + C``.

        ``R q - r = R B f - (r - R C)``, so ``A_f = R B = R[:, free]`` and ``r_f = r - R C``;
        the derivatives and the gains are unchanged (beam spec §8, §12, [R-9]). ``B`` is the
        Boolean selection of the coordinates `free`, ``C`` = `offset` holds the values of the
        others (zero on `free`).

        Parameters
        ----------
        free : sequence of int
            0-based indices of the coordinates kept in ``f`` (sorted, unique).
        offset : ndarray, shape (n,)
            ``C``: the fixed values on the removed coordinates.

        Raises
        ------
        ValueError
            If a row has no entry on `free` (it constrains only removed coordinates).
        """
        n = self.A_rows.shape[1]
        free = _check_indices(free, n, 'free')
        offset = np.asarray(offset, dtype=float)
        if offset.shape != (n,):
            raise ValueError(f'`offset` must have shape ({n},), got {offset.shape}')
        R_f = self.A_rows[:, free]
        empty = np.flatnonzero(~np.any(R_f != 0.0, axis=1))
        if empty.size:
            raise ValueError(
                f'`A_rows` rows {empty.tolist()} act only on removed coordinates (not in `free`)'
            )
        shift = self.A_rows @ offset
        h = R_f.shape[0]
        target = self.target

        def target_f(t: float) -> Array:
            return (0.0 if target is None else target(t)) - shift

        zero = np.zeros(h)
        return LinearConstraint(
            R_f,
            target_f,
            zero if self.target_dot is None else self.target_dot,
            zero if self.target_ddot is None else self.target_ddot,
            self.c,
            self.k,
        )


@dataclass(frozen=True)
class NonholonomicConstraint:
    """First-order constraints ``psi(q, q', t) = 0`` stabilised as ``psi' + gamma psi = 0``.

    Parameters
    ----------
    psi : callable ``(t, q, v) -> ndarray (p,)``
        Constraint values.
    velocity_jacobian : callable ``(t, q, v) -> ndarray (p, n)``
        ``dpsi/dq'``, which becomes ``A``.
    drift : callable ``(t, q, v) -> ndarray (p,)`` or None
        The part of ``psi'`` without ``q''``: ``(dpsi/dq) v + dpsi/dt``; None is zero.
    gamma : float, [1/s]
        Decay rate, >= 0: ``psi(t) = psi(0) exp(-gamma t)``.
    """

    psi: Callable[[float, Array, Array], Array]
    velocity_jacobian: Callable[[float, Array, Array], Array]
    drift: Callable[[float, Array, Array], Array] | None = None
    gamma: float = 0.0

    def __post_init__(self) -> None:
        _check_callable(self.psi, 'psi')
        _check_callable(self.velocity_jacobian, 'velocity_jacobian')
        if self.drift is not None:
            _check_callable(self.drift, 'drift')
        object.__setattr__(self, 'gamma', _check_gain(self.gamma, 'gamma'))

    def error(self, t: float, q: Array, v: Array) -> Array:
        """``psi(q, v, t)``, shape (p,)."""
        return np.atleast_1d(np.asarray(self.psi(t, q, v), dtype=float))

    def rows(self, t: float, q: Array, v: Array) -> tuple[Array, Array]:
        """``A = dpsi/dq'``, ``b = -drift - gamma psi``."""
        A = self.velocity_jacobian(t, q, v)
        b = -self.gamma * self.error(t, q, v)
        if self.drift is not None:
            b = b - np.asarray(self.drift(t, q, v), dtype=float)
        return _rows_checked(A, b, np.size(q), 'NonholonomicConstraint')


def _check_indices(indices: Sequence[int], n: int, name: str) -> np.ndarray:
    """Sorted unique 0-based indices within [0, n)."""
    values = np.asarray(indices)
    if values.ndim != 1 or (values.size and not np.issubdtype(values.dtype, np.integer)):
        raise ValueError(f'`{name}` must be a 1-D sequence of integer indices')
    values = values.astype(int)
    if values.size and (values.min() < 0 or values.max() >= n):
        raise ValueError(
            f'`{name}` must be 0-based indices in [0, {n - 1}], got {values.tolist()}'
        )
    if np.unique(values).size != values.size:
        raise ValueError(f'`{name}` must not repeat an index, got {values.tolist()}')
    return np.sort(values)


def selection_matrix(indices: Sequence[int], n: int) -> np.ndarray:
    """Rows ``indices`` of the identity ``I_n``, shape (m, n): ``S q = q[indices]``.

    The matrix of "selection" constraints such as ``q_i = r_i(t)`` (`LinearConstraint`
    with ``A_rows = selection_matrix(...)``). An index may repeat (a redundant row).
    """
    values = np.asarray(indices)
    if values.ndim != 1 or (values.size and not np.issubdtype(values.dtype, np.integer)):
        raise ValueError('`indices` must be a 1-D sequence of integer indices')
    if values.size and (values.min() < 0 or values.max() >= n):
        raise ValueError(f'`indices` must be 0-based indices in [0, {n - 1}]')
    S = np.zeros((values.size, n))
    S[np.arange(values.size), values] = 1.0
    return S


def complement(n: int, indices: Sequence[int]) -> np.ndarray:
    """The sorted indices of ``0..n-1`` not in `indices` (S_N from S_C, spec §2.1)."""
    return np.setdiff1d(np.arange(n), _check_indices(indices, n, 'indices'))


def energy_gamma(v: Array, mass: MassMatrix, actuated: Array, alpha0: float) -> float:
    """``gamma = alpha0 q_C'^T M_C q_C'`` [1/s] (spec eq. 3.17).

    ``M_C`` is the actuated block of ``M``; for diagonal ``M`` this is
    ``alpha0 sum_{i in S_C} m_i v_i^2``.
    """
    v_c = v[actuated]
    if mass.is_diagonal:
        return float(alpha0 * np.dot(mass.diagonal[actuated] * v_c, v_c))
    block = mass.to_dense()[np.ix_(actuated, actuated)]
    return float(alpha0 * v_c @ block @ v_c)


def energy_rows(
    v: Array, mass: MassMatrix, force: Array, energy: float, h_star: float, gamma: float
) -> tuple[Array, Array]:
    """Row of ``(H - H*)' + gamma (H - H*) = 0`` (spec eq. 3.13, 3.15).

    ``A = q'^T M`` (1, n), ``b = q'^T F - gamma (H - H*)`` (1,), using ``dU/dt = -q'^T F``.
    """
    return mass.matvec(v)[None, :], np.array([v @ force - gamma * (energy - h_star)])


def no_control_rows(mass: MassMatrix, force: Array, unactuated: Array) -> tuple[Array, Array]:
    """Rows of ``N (M q'' - F) = 0`` (spec eq. 3.14): ``A = N M``, ``b = N F``."""
    n = mass.n
    if mass.is_diagonal:
        A = np.zeros((unactuated.size, n))
        A[np.arange(unactuated.size), unactuated] = mass.diagonal[unactuated]
    else:
        A = mass.to_dense()[unactuated, :]
    return A, force[unactuated]


def _mass_of(masses: Array | MassMatrix) -> MassMatrix:
    """A validated `MassMatrix` from `masses` given in any accepted form."""
    if isinstance(masses, MassMatrix):
        return masses
    masses = np.asarray(masses, dtype=float)
    if masses.ndim not in (1, 2):
        raise ValueError(
            f'`masses` must be (n,) diagonal masses or an (n, n) SPD matrix, got {masses.shape}'
        )
    return as_mass_matrix(masses, masses.shape[0], name='masses')


def _evaluate(value, *args) -> Array:
    """A callable evaluated at `args`, or a value given directly."""
    return value(*args) if callable(value) else value


@dataclass(frozen=True)
class EnergyConstraint:
    """Energy objective ``H -> H*`` as the first-order constraint ``psi = H - H* = 0``.

    Stabilised as ``psi' + gamma psi = 0`` with ``gamma = alpha0 q_C'^T M_C q_C'`` (spec §2.5,
    eq. 3.12-3.17), so that the force of the fundamental equation is the closed form
    ``F_C = -alpha0 (H - H*) C^T C M q'`` when combined with `NoControlConstraint`
    (diagonal ``M``).

    Parameters
    ----------
    energy : callable ``(q, v) -> float`` or float
        Total energy ``H`` [J]; a float is a value at the state being evaluated.
    force : callable ``(t, q, v) -> ndarray (n,)`` or ndarray (n,)
        Applied (uncontrolled) force ``F`` [N]; an array is a value at that state.
    masses : ndarray (n,) or (n, n), or MassMatrix
        Mass matrix ``M`` [kg].
    h_star : float, [J]
        Target energy, > 0.
    alpha0 : float, [1/(J s)]
        Gain, > 0 (``gamma`` [1/s] is ``alpha0`` times twice the actuated kinetic energy).
    actuated : sequence of int
        0-based actuated coordinates ``S_C``, non-empty.
    """

    energy: Callable[[Array, Array], float] | float
    force: Callable[[float, Array, Array], Array] | Array
    masses: Array | MassMatrix
    h_star: float
    alpha0: float
    actuated: Sequence[int]
    mass: MassMatrix = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, 'mass', _mass_of(self.masses))
        for name in ('h_star', 'alpha0'):
            value = float(getattr(self, name))
            if not (np.isfinite(value) and value > 0.0):
                raise ValueError(f'`{name}` must be a finite float > 0, got {value!r}')
            object.__setattr__(self, name, value)
        actuated = _check_indices(self.actuated, self.mass.n, 'actuated')
        if actuated.size == 0:
            raise ValueError('`actuated` must name at least one coordinate')
        object.__setattr__(self, 'actuated', actuated)

    def gamma(self, q: Array, v: Array) -> float:
        """``alpha0 q_C'^T M_C q_C'`` [1/s]."""
        return energy_gamma(np.asarray(v, dtype=float), self.mass, self.actuated, self.alpha0)

    def error(self, t: float, q: Array, v: Array) -> Array:
        """``H - H*`` [J], shape (1,)."""
        return np.array([float(_evaluate(self.energy, q, v)) - self.h_star])

    def rows(self, t: float, q: Array, v: Array) -> tuple[Array, Array]:
        """``A = q'^T M``, ``b = q'^T F - gamma (H - H*)``."""
        v = np.asarray(v, dtype=float)
        force = np.asarray(_evaluate(self.force, t, q, v), dtype=float)
        energy = float(_evaluate(self.energy, q, v))
        return energy_rows(v, self.mass, force, energy, self.h_star, self.gamma(q, v))


@dataclass(frozen=True)
class NoControlConstraint:
    """No control force on the coordinates `unactuated`: ``N (M q'' - F) = 0`` (spec eq. 3.14).

    Parameters
    ----------
    unactuated : sequence of int
        0-based coordinates ``S_N`` that must receive no control force (may be empty).
    masses : ndarray (n,) or (n, n), or MassMatrix
        Mass matrix ``M`` [kg].
    force : callable ``(t, q, v) -> ndarray (n,)`` or ndarray (n,)
        Applied force ``F`` [N].
    """

    unactuated: Sequence[int]
    masses: Array | MassMatrix
    force: Callable[[float, Array, Array], Array] | Array
    mass: MassMatrix = field(init=False, repr=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, 'mass', _mass_of(self.masses))
        object.__setattr__(
            self, 'unactuated', _check_indices(self.unactuated, self.mass.n, 'unactuated')
        )

    def error(self, t: float, q: Array, v: Array) -> Array:
        """Zero vector (the constraint is on forces, it has no value to drive to zero)."""
        return np.zeros(len(self.unactuated))

    def rows(self, t: float, q: Array, v: Array) -> tuple[Array, Array]:
        """``A = N M``, ``b = N F``."""
        force = np.asarray(_evaluate(self.force, t, q, v), dtype=float)
        return no_control_rows(self.mass, force, self.unactuated)


def energy_control_constraints(
    energy: Callable[[Array, Array], float] | float,
    force: Callable[[float, Array, Array], Array] | Array,
    masses: Array | MassMatrix,
    h_star: float,
    alpha0: float,
    actuated: Sequence[int],
) -> list[EnergyConstraint | NoControlConstraint]:
    """The lattice's objective (spec eq. 3.15): energy row plus no control on ``S_N``."""
    objective = EnergyConstraint(energy, force, masses, h_star, alpha0, actuated)
    unactuated = np.setdiff1d(np.arange(objective.mass.n), objective.actuated)
    return [objective, NoControlConstraint(unactuated, objective.mass, force)]


def stack(constraints: Sequence[Constraint], t: float, q: Array, v: Array) -> tuple[Array, Array]:
    """Stack constraints into ``A q'' = b``.

    Parameters
    ----------
    constraints : sequence of constraint objects
        Each with ``rows(t, q, v)``; their rows are stacked in order.
    t : float, [s]
    q, v : ndarray, shape (n,)
        Generalised coordinates and velocities.

    Returns
    -------
    A : ndarray, shape (m, n)
    b : ndarray, shape (m,)
        With ``m = sum m_i``; (0, n) and (0,) for no constraints.
    """
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    if q.ndim != 1 or v.shape != q.shape:
        raise ValueError(f'`q` and `v` must be 1-D of equal length, got {q.shape} and {v.shape}')
    n = q.size
    blocks = [
        _rows_checked(*constraint.rows(t, q, v), n, f'constraints[{index}]')
        for index, constraint in enumerate(constraints)
    ]
    if not blocks:
        return np.zeros((0, n)), np.zeros(0)
    return np.vstack([A for A, _ in blocks]), np.concatenate([b for _, b in blocks])


def errors(constraints: Sequence[Constraint], t: float, q: Array, v: Array) -> Array:
    """Concatenated constraint values ``[phi; psi; ...]`` (diagnostics)."""
    values = [np.atleast_1d(constraint.error(t, q, v)) for constraint in constraints]
    return np.concatenate(values) if values else np.zeros(0)

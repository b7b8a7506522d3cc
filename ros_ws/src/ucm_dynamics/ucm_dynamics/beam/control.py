"""Tracking control of the ANCF beam by the fundamental equation (thesis ch. 6, spec §12).

In reduced coordinates f (spec §8) the plant is ``M_f f'' = Q_f(f) + Q_c`` with ``Q_f =
Q_ext,f - Q_el,f(f)`` and ``a_f = M_f^-1 Q_f``. The constraints are the selection rows of
`ucm_dynamics.beam.constraints` mapped to f-space (``A_f = A B``, ``b_f = b``, [R-9]), and
the control force is the Udwadia–Kalaba force (eq. 6.12, [R-13])::

    Q_c = A_f^T (A_f M_f^-1 A_f^T)^+ (b_f - A_f a_f)
    b_f = r''(t) - c (A_f f' - r'(t)) - k (A_f f - r_f(t))       (phi'' + c phi' + k phi = 0)

``A_f`` is constant, so everything but ``b_f`` and ``Q_f`` is computed once: ``W = M_f^-1
A_f^T`` (m banded solves with the factorised ``M_f``), the Gram matrix ``G = A_f W`` and its
pseudo-inverse ``G^+`` (eigen-decomposition of the Jacobi-scaled ``D G D``, ``D = diag(G)^(-1/2)``:
the position and gradient rows of a node differ in scale, cond(G) ~ 1e6, spec §15; the scaled
matrix has a unit diagonal and the same pseudo-inverse solution for consistent rows). Per call::

    A_f a_f = W^T Q_f,   lambda = G^+ (b_f - W^T Q_f),   Q_c = A_f^T lambda

that is one elastic force plus O(m n_f) work: no dense M_f^-1, no per-step factorisation.
`BeamTrackingLaw.closed_loop_accel` returns ``f'' = a_f + W lambda`` from the same single
force evaluation (what ``model.accel(t, f, f', law(t, f, f'))`` gives with two).

`InstabilityGuard` stops a run that goes unstable (non-finite state, a node far outside the
beam's reach, an energy jump, optionally a step above the stability limit of the deformed
beam) with a one-line `BeamInstabilityError` naming the time, the step and the estimated
stable step. `run_continuous` and `run_sampled` are small drivers for scripts and tests.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
import math

import numpy as np

from ucm_dynamics.beam import stability
from ucm_dynamics.beam.constraints import NodalConstraint
from ucm_dynamics.beam.physics import BeamPhysics
from ucm_dynamics.constraints import LinearConstraint
from ucm_dynamics.integrators import IntegratorConfig, Trajectory, integrate
from ucm_dynamics.law import Law

__all__ = [
    'BeamInstabilityError',
    'BeamTrackingLaw',
    'InstabilityGuard',
    'TrackingRun',
    'run_continuous',
    'run_sampled',
    'stabilised_error',
]

_EPS = np.finfo(float).eps
#: times [s] at which the targets of redundant rows are compared (consistency check)
_CHECK_TIMES = (0.0, 1.0e-3, 0.0123, 0.0377, 0.1, 0.2345, 0.5, 1.0)


@dataclass(frozen=True, eq=False)
class BeamTrackingLaw(Law):
    """``u = law(t, f, f')``: the UK control force of beam constraints in f-space (pure).

    Same call signature as the lattice's `EnergyLaw`; `u` is the generalised force on the
    free coordinates (length ``model.n_free``), non-zero only on `actuated`.

    Parameters
    ----------
    model : BeamPhysics
    constraints : sequence of NodalConstraint
        Groups of e-space rows (`ucm_dynamics.beam.constraints`). May be empty (u = 0).
    rcond : float or None
        Cut-off of the pseudo-inverse on the eigenvalues of the scaled Gram matrix, relative
        to the largest; None is ``m * eps`` (as `fundamental.uk_force_gram`).

    Attributes
    ----------
    reduced : tuple of LinearConstraint
        The groups in f-space (``A_f = A B``, ``r_f = r - A C``).
    names, fields : tuple of str
        Per row: ``node<k>.<vector>.<axis>`` and the scenario field it comes from.
    A_f : ndarray, shape (m, n_f)
    W : ndarray, shape (n_f, m)
        ``M_f^-1 A_f^T`` (constant; m banded solves).
    gram : ndarray, shape (m, m)
        ``A_f M_f^-1 A_f^T`` (constant).
    rank : int
        Numerical rank of `gram` (< m for redundant rows).
    actuated : ndarray of int
        0-based f indices on which the control force can be non-zero (columns of A_f).

    Raises
    ------
    ValueError
        If redundant rows prescribe the same coordinates differently (naming their fields).
    """

    model: BeamPhysics
    constraints: tuple[NodalConstraint, ...]
    rcond: float | None = None
    reduced: tuple[LinearConstraint, ...] = field(init=False, repr=False)
    names: tuple[str, ...] = field(init=False)
    fields: tuple[str, ...] = field(init=False, repr=False)
    A_f: np.ndarray = field(init=False, repr=False)
    gains_c: np.ndarray = field(init=False, repr=False)
    gains_k: np.ndarray = field(init=False, repr=False)
    W: np.ndarray = field(init=False, repr=False)
    gram: np.ndarray = field(init=False, repr=False)
    gram_pinv: np.ndarray = field(init=False, repr=False)
    rank: int = field(init=False)
    actuated: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        groups = tuple(self.constraints)
        for group in groups:
            if not isinstance(group, NodalConstraint):
                raise ValueError(f'`constraints` must be NodalConstraint groups, got {group!r}')
        object.__setattr__(self, 'constraints', groups)
        rcond = self.rcond
        if rcond is not None and not (isinstance(rcond, float) and 0.0 <= rcond < 1.0):
            raise ValueError(f'`rcond` must be None or a float in [0, 1), got {rcond!r}')
        model = self.model
        clamp = model.clamp
        reduced = tuple(g.constraint.reduced(clamp.free, clamp.offset()) for g in groups)
        n = model.n_free
        A = np.vstack([r.A_rows for r in reduced]) if reduced else np.zeros((0, n))
        counts = [r.A_rows.shape[0] for r in reduced]
        self._set('reduced', reduced)
        self._set('names', tuple(name for g in groups for name in g.names))
        self._set('fields', tuple(g.field for g in groups for _ in g.names))
        self._set('A_f', A)
        self._set('gains_c', np.repeat([r.c for r in reduced], counts).astype(float))
        self._set('gains_k', np.repeat([r.k for r in reduced], counts).astype(float))
        # W = M_f^-1 A_f^T, one banded solve per row (once).
        mass = model.mass(model.initial_state()[0])  # constant
        W = np.column_stack([mass.solve(row) for row in A]) if A.size else A.T
        self._set('W', W)
        G = A @ W
        G = 0.5 * (G + G.T)
        self._set('gram', G)
        pinv, rank, null = _scaled_pinv(G, self.rcond)
        self._set('gram_pinv', pinv)
        self._set('rank', rank)
        self._set('actuated', np.flatnonzero(np.any(A != 0.0, axis=0)))
        self._prepare_fast_path(groups, counts)
        if null.shape[1]:
            self._check_consistent(null)

    def _prepare_fast_path(self, groups, counts) -> None:
        """Constant targets stacked once, moving ones by slice; selection rows by index."""
        m = self.A_f.shape[0]
        base = np.zeros(m)
        moving, generic = [], []
        start = 0
        for group, reduced, count in zip(groups, self.reduced, counts, strict=True):
            rows = slice(start, start + count)
            e_space = group.constraint
            if group.trajectory is not None and count == 3:
                base[rows] = reduced.target(0.0) - e_space.target(0.0)  # the shift -A C
                moving.append((rows, group.trajectory))
            elif e_space.target_dot is None and e_space.target_ddot is None:
                base[rows] = reduced.target(0.0)
            else:
                generic.append((rows, reduced))
            start += count
        stacked = np.zeros((3, m))
        stacked[0] = base
        self._set('_base', stacked)
        object.__setattr__(self, '_moving', tuple(moving))
        object.__setattr__(self, '_generic', tuple(generic))
        nonzero = self.A_f != 0.0
        selection = bool(
            m and np.all(np.count_nonzero(nonzero, axis=1) == 1) and np.all(self.A_f[nonzero] == 1)
        )
        self._set('_selection', np.argmax(nonzero, axis=1) if selection else None)
        unique = selection and np.unique(self._selection).size == m
        object.__setattr__(self, '_unique', bool(unique))
        object.__setattr__(self, '_stabilised', bool(np.any(self.gains_c) or np.any(self.gains_k)))

    def _set(self, name: str, value) -> None:
        if isinstance(value, np.ndarray):
            value.setflags(write=False)
        object.__setattr__(self, name, value)

    def _check_consistent(self, null: np.ndarray) -> None:
        """Redundant rows must agree (else `ValueError` naming their fields).

        Selection rows on the same coordinate must have the same targets and gains. In
        general, for every z with ``G z = 0`` (so ``A_f^T z = 0``): ``z^T r(t) = z^T r'(t) =
        z^T r''(t) = 0`` and ``A_f^T diag(c) z = A_f^T diag(k) z = 0``, checked at a few times.
        """
        samples = np.array([self._targets(t) for t in _CHECK_TIMES])  # (times, 3, m)
        scale = 1.0 + np.max(np.abs(samples), axis=(0, 1))
        if self._selection is not None:
            conflicts = []
            for index in np.unique(self._selection):
                rows = np.flatnonzero(self._selection == index)
                first, others = rows[0], rows[1:]
                if not others.size:
                    continue
                differ = (
                    np.abs(samples[:, :, others] - samples[:, :, first : first + 1])
                    > 1e-9 * scale[others]
                ).any()
                differ = differ or np.any(self.gains_c[others] != self.gains_c[first])
                if differ or np.any(self.gains_k[others] != self.gains_k[first]):
                    conflicts.append(rows)
            if conflicts:
                self._inconsistent(np.concatenate(conflicts), unique=True)
            return
        for z in null.T:
            bad = np.max(np.abs(samples @ z)) > 1e-9 * np.max(scale)
            for gains in (self.gains_c, self.gains_k):
                limit = 1e-9 * (1.0 + np.max(gains, initial=0.0))
                bad = bad or np.max(np.abs(self.A_f.T @ (gains * z)), initial=0.0) > limit
            if bad:
                self._inconsistent(np.flatnonzero(np.abs(z) > 1e-6 * np.max(np.abs(z))))

    def _inconsistent(self, rows: np.ndarray, unique: bool = False) -> None:
        fields = sorted({self.fields[i] for i in rows})
        names = [self.names[i] for i in sorted(rows)]
        if unique:
            names = list(dict.fromkeys(names))
        raise ValueError(
            f'{", ".join(f"`{f}`" for f in fields)}: inconsistent constraint rows on '
            f'{", ".join(names)} (redundant rows prescribe different targets or gains)'
        )

    # --- evaluation -----------------------------------------------------------------------

    @property
    def m(self) -> int:
        """Number of constraint rows."""
        return self.A_f.shape[0]

    def _targets(self, t: float) -> np.ndarray:
        """Stacked ``[r_f(t), r'(t), r''(t)]`` of all rows, shape (3, m) (read-only when
        every target is constant)."""
        if not (self._moving or self._generic):
            return self._base
        out = self._base.copy()
        for rows, trajectory in self._moving:
            out[:, rows] += trajectory.state(t)
        for rows, reduced in self._generic:
            out[0, rows] = reduced.target(t)
            out[1, rows] = reduced.target_dot(t)
            out[2, rows] = reduced.target_ddot(t)
        return out

    def _apply(self, x: np.ndarray) -> np.ndarray:
        """``A_f x``."""
        return x[self._selection] if self._selection is not None else self.A_f @ x

    def _apply_transpose(self, lam: np.ndarray) -> np.ndarray:
        """``A_f^T lambda`` (a scatter-add for selection rows)."""
        if self._selection is None:
            return self.A_f.T @ lam
        if self._unique:
            u = np.zeros(self.model.n_free)
            u[self._selection] = lam
            return u
        return np.bincount(self._selection, weights=lam, minlength=self.model.n_free)

    def rhs(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``b_f = r'' - c (A_f f' - r') - k (A_f f - r_f)``, shape (m,) (spec §12)."""
        r, r_dot, r_ddot = self._targets(t)
        if not self._stabilised:
            return r_ddot
        return (
            r_ddot - self.gains_c * (self._apply(v) - r_dot) - self.gains_k * (self._apply(q) - r)
        )

    def rows(self, t: float, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(A_f, b_f)`` of ``A_f f'' = b_f``, shapes (m, n_f) and (m,)."""
        return self.A_f, self.rhs(t, q, v)

    def applied_force(self, q: np.ndarray) -> np.ndarray:
        """``Q_f = Q_ext,f - Q_el,f(f)`` [N], shape (n_f,)."""
        return self.model.gravity_force_f - self.model.elastic_force(q)

    def multipliers(self, t: float, q: np.ndarray, v: np.ndarray, Aa: np.ndarray) -> np.ndarray:
        """``lambda = G^+ (b_f - A_f a_f)`` given ``A_f a_f``, shape (m,)."""
        return self.gram_pinv @ (self.rhs(t, q, v) - Aa)

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``Q_c`` [N], shape (n_f,): one elastic force, ``A_f a_f = W^T Q_f``."""
        if not self.m:
            return np.zeros(self.model.n_free)
        Aa = self.applied_force(q) @ self.W
        return self._apply_transpose(self.multipliers(t, q, v, Aa))

    def force_and_accel(
        self, t: float, q: np.ndarray, v: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(Q_c, f'')`` from one elastic force: ``f'' = a_f + W lambda``."""
        a = self.model.accel(t, q, v)
        if not self.m:
            return np.zeros(self.model.n_free), a
        lam = self.multipliers(t, q, v, self._apply(a))
        return self._apply_transpose(lam), a + self.W @ lam

    def closed_loop_accel(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``f''`` of the controlled beam (= ``model.accel(t, q, v, self(t, q, v))``)."""
        return self.force_and_accel(t, q, v)[1]

    def ideal_error(self, t: np.ndarray, phi0: np.ndarray, phi0_dot: np.ndarray) -> np.ndarray:
        """The error the continuous law imposes: `stabilised_error` with each row's gains.

        ``t`` (k,) [s], ``phi0``, ``phi0_dot`` (m,) the errors at t = 0; returns (k, m). Zero
        for rows that start on the manifold; a sample-and-hold run's ``phi - ideal_error`` is
        what holding the force adds (spec §12: Ex. 3's (phi0 + (phi0' + 80 phi0) t) e^(-80 t)).
        """
        return stabilised_error(t, phi0, phi0_dot, self.gains_c, self.gains_k)

    def constraint_error(
        self, t: float, q: np.ndarray, v: np.ndarray
    ) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
        """``(names, phi, phi')`` per row: ``phi = A_f f - r_f(t)`` [m or -], ``phi' = A_f f'
        - r'(t)`` [m/s or 1/s]."""
        r, r_dot, _ = self._targets(t)
        return self.names, self._apply(q) - r, self._apply(v) - r_dot

    def actuated_nodes(self) -> tuple[int, ...]:
        """1-based nodes that have at least one actuated coordinate."""
        block = 3 * self.model.vectors_per_node
        return tuple(sorted({int(i) // block + 1 for i in self.model.clamp.free[self.actuated]}))

    def node_forces(self, u: np.ndarray) -> tuple[tuple[int, ...], np.ndarray]:
        """The force [N] on the position coordinates r of each actuated node, shape (k, 3).

        Entries of u on gradient coordinates (generalised forces of the nodal slopes) are not
        included; clamped components are 0.
        """
        nodes = self.actuated_nodes()
        u_e = np.zeros(self.model.clamp.n_coordinates)
        u_e[self.model.clamp.free] = u
        per_node = u_e.reshape(self.model.reference.shape)
        return nodes, np.array([per_node[k - 1, 0] for k in nodes]).reshape(-1, 3)


def stabilised_error(
    t: np.ndarray,
    phi0: np.ndarray,
    phi0_dot: np.ndarray,
    c: np.ndarray,
    k: np.ndarray,
) -> np.ndarray:
    """Exact solution of ``phi'' + c phi' + k phi = 0`` per row (spec §12, eq. 6.24).

    With the roots ``s = -c/2 +- sqrt(c^2/4 - k)`` of ``s^2 + c s + k``::

        critically damped (c^2 = 4k):  phi = (phi0 + (phi0' + c/2 phi0) t) e^(-c t / 2)
        under-damped (c^2 < 4k):       phi = e^(-c t / 2) (phi0 cos(w t)
                                              + (phi0' + c/2 phi0) sin(w t) / w),
                                              w = sqrt(k - c^2/4)
        over-damped (c^2 > 4k):        phi = (s2 phi0 - phi0') e^(s1 t) / (s2 - s1)
                                              + (phi0' - s1 phi0) e^(s2 t) / (s2 - s1)

    and ``phi = phi0 + phi0' t`` for c = k = 0. Rows whose discriminant is within
    ``1e-12 c^2`` of zero use the critical form.

    Parameters
    ----------
    t : array_like (n,), [s]
    phi0, phi0_dot : array_like (m,)
        Errors at t = 0 [m or -] and their rates [m/s or 1/s].
    c, k : array_like (m,), [1/s], [1/s^2]
        Gains, ``c, k >= 0``.

    Returns
    -------
    ndarray (n, m)
    """
    t = np.asarray(t, dtype=float)[:, None]
    phi0, phi0_dot, c, k = (
        np.broadcast_to(np.asarray(x, dtype=float), np.shape(phi0)) for x in (phi0, phi0_dot, c, k)
    )
    if np.any(c < 0) or np.any(k < 0):
        raise ValueError('`c` and `k` must be >= 0')
    half = 0.5 * c
    disc = half**2 - k  # (c^2 - 4k) / 4
    out = np.empty((t.shape[0], phi0.size))
    critical = np.abs(disc) <= 1e-12 * half**2
    under = ~critical & (disc < 0)
    over = ~critical & (disc > 0)
    slope = phi0_dot + half * phi0
    decay = np.exp(-half * t)
    out[:, critical] = ((phi0 + slope * t) * decay)[:, critical]
    if np.any(under):
        w = np.sqrt(-disc[under])
        wt = w * t
        out[:, under] = decay[:, under] * (
            phi0[under] * np.cos(wt) + slope[under] * np.sin(wt) / w
        )
    if np.any(over):
        root = np.sqrt(disc[over])
        s1, s2 = -half[over] + root, -half[over] - root
        p0, p1 = phi0[over], phi0_dot[over]
        out[:, over] = ((s2 * p0 - p1) * np.exp(s1 * t) + (p1 - s1 * p0) * np.exp(s2 * t)) / (
            s2 - s1
        )
    return out


def _scaled_pinv(G: np.ndarray, rcond: float | None) -> tuple[np.ndarray, int, np.ndarray]:
    """``(G^+, rank, null)`` via the Jacobi-scaled ``D G D``; null spans G's null space."""
    m = G.shape[0]
    if m == 0:
        return np.zeros((0, 0)), 0, np.zeros((0, 0))
    d = 1.0 / np.sqrt(np.diag(G))
    w, V = np.linalg.eigh(G * d[:, None] * d[None, :])
    cutoff = (m * _EPS if rcond is None else rcond) * w[-1]
    keep = w > cutoff
    Vk = V[:, keep] * d[:, None]
    pinv = (Vk / w[keep]) @ Vk.T
    null = V[:, ~keep] * d[:, None]  # G (D n) = 0 for D G D n = 0
    null = null / np.linalg.norm(null, axis=0, keepdims=True) if null.size else null
    return 0.5 * (pinv + pinv.T), int(np.count_nonzero(keep)), null


# --- instability ---------------------------------------------------------------------------


class BeamInstabilityError(FloatingPointError):
    """A beam run went unstable; the message names the time, the step and the limit.

    A `FloatingPointError` (as `gyro.GyroSingularity`): ``ucm run`` reports it in one line.
    """


@dataclass(eq=False)
class InstabilityGuard:
    """Observer ``guard(t, f, f')`` that raises `BeamInstabilityError` when a run goes bad.

    Checks at each call (pass it as the ``observer`` of `integrators.integrate`, or call it
    from a plant's tick):

    - every entry of f and f' finite;
    - every node position within ``reach * L`` of the clamp (the beam cannot be there);
    - the total energy T + U_el + V_grav did not jump: ``|E_k - E_(k-1)| <= jump * (max_j
      |E_j| + E_0)`` with ``E_0 = rho A L max(g, 1 m/s^2) L`` (the gravity scale, 0.09 J for
      the thesis beam); the controlled beam exchanges energy with the control, but smoothly;
    - optionally, every `limit_period` seconds, ``dt <= stability.stable_step(model, method,
      f)`` of the deformed beam (spec §15; about 60 ms of work per check for 30 elements).

    The error names the time, the step number ``t / dt``, ``dt``, the method and the
    estimated stable step at the last good state. State lives here, in the caller's guard.

    Parameters
    ----------
    model : BeamPhysics
    dt : float or None, [s]
        Fixed step (None for adaptive methods: no step number or limit).
    method : str
    jump : float
        Allowed energy change per call relative to the energy scale.
    reach : float
        Allowed node distance from the clamp in beam lengths.
    limit_period : float or None, [s]
        Period of the stability-limit check (None: off).
    record_period : float or None, [s]
        The period the guard is called at, if the integrator shortens its steps to land on
        it (`integrators.integrate` does): then the step number and the step actually taken
        are exact, ``ceil(P / dt)`` steps per period.
    control_period : float or None, [s]
        Sample-and-hold (the force held over each period, ``ceil(P / dt)`` fine steps of
        ``P / ceil(P / dt)``): the step number and the step taken come from it (instead of
        `record_period`), and the message names P. When the fine step is below the
        estimated stable step, the integrator is not what diverged: the message says the
        held force over P is the cause (the period's limit is measured by
        ``scripts/bench beam-control``, docs/beam.md).
    """

    model: BeamPhysics
    dt: float | None
    method: str = 'verlet'
    jump: float = 1.0e3
    reach: float = 4.0
    limit_period: float | None = None
    record_period: float | None = None
    control_period: float | None = None
    _last: tuple | None = field(default=None, init=False, repr=False)
    _peak: float = field(default=0.0, init=False, repr=False)
    _next_limit: float = field(default=0.0, init=False, repr=False)

    def __post_init__(self) -> None:
        p = self.model.params
        self._scale = p.density * p.width * p.height * p.length * max(p.gravity, 1.0) * p.length

    def _limit(self, q: np.ndarray) -> float:
        if self.dt is None or self.method not in stability.STABILITY_FACTORS:
            return math.nan
        try:
            return stability.stable_step(self.model, self.method, q)
        except (ValueError, np.linalg.LinAlgError):
            return math.nan

    def _fail(self, t: float, reason: str) -> None:
        where = f't = {t:.6g} s'
        period = self.control_period or self.record_period
        h = self.dt
        if self.dt is not None and period is not None:
            per = math.ceil(period / self.dt - 1e-9)
            step = round(t / period) * per
            h = period / per
            where += f' (step {step} of {h:.4g} s, dt = {self.dt:.4g} s, {self.method}'
            if self.control_period is not None:
                where += f'; sample-and-hold, control period {self.control_period:.4g} s'
            where += ')'
        elif self.dt is not None:
            where += f' (step {round(t / self.dt)}, dt = {self.dt:.4g} s, {self.method})'
        estimate = ''
        if self._last is not None:
            limit = self._limit(self._last[1])
            if math.isfinite(limit):
                estimate = (
                    f'; estimated stable step at the last good state (t = {self._last[0]:.6g} '
                    f's) {limit:.4g} s'
                )
                if self.control_period is not None and h <= limit:
                    estimate += (
                        f', above the step taken, so the control period '
                        f'{self.control_period:.4g} s is the cause (the force held over '
                        f'{per} steps): shorten `run.control_period`'
                    )
        raise BeamInstabilityError(f'beam run unstable at {where}: {reason}{estimate}')

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray) -> None:
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
            self._fail(t, 'non-finite state')
        positions = self.model.nodes(q)[:, 0]
        far = float(np.max(np.linalg.norm(positions, axis=1)))
        if far > self.reach * self.model.params.length:
            self._fail(t, f'a node is {far:.3g} m from the clamp')
        energy = self.model.energy(q, v)
        if self._last is not None:
            change = abs(energy - self._last[2])
            if not math.isfinite(energy) or change > self.jump * (self._peak + self._scale):
                self._fail(t, f'energy jumped by {change:.3g} J')
        if self.limit_period is not None and self.dt is not None and t >= self._next_limit:
            limit = self._limit(q)
            if math.isfinite(limit) and self.dt > limit:
                self._last = None  # the limit just computed is the one to report
                self._fail(
                    t,
                    f'dt is above the {self.method} stability limit {limit:.4g} s of the '
                    'deformed beam',
                )
            self._next_limit = t + self.limit_period
        self._peak = max(self._peak, abs(energy))
        self._last = (t, np.array(q, copy=True), energy)


# --- drivers ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class TrackingRun:
    """A recorded controlled run.

    Attributes
    ----------
    t : ndarray (k,), [s]
    q, v : ndarray (k, n_f)
    u : ndarray (k, n_f)
        Control force at the record instants (continuous: the law at (t, q, v); sampled: the
        force held over the interval ending there, 0 at t = 0).
    phi, phi_dot : ndarray (k, m)
        Constraint errors per row (names in ``law.names``).
    nfev : int
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    u: np.ndarray
    phi: np.ndarray
    phi_dot: np.ndarray
    nfev: int


def _recorder(law: BeamTrackingLaw, guard: InstabilityGuard | None):
    rows: list[tuple] = []

    def record(t, q, v, u):
        if guard is not None:
            guard(t, q, v)
        _, phi, phi_dot = law.constraint_error(t, q, v)
        rows.append((t, np.array(q), np.array(v), np.array(u), phi, phi_dot))

    return rows, record


def _collect(rows: list[tuple], nfev: int) -> TrackingRun:
    columns = [np.array([row[i] for row in rows]) for i in range(6)]
    return TrackingRun(*columns, nfev=nfev)


def run_continuous(
    law: BeamTrackingLaw,
    q0: np.ndarray,
    v0: np.ndarray,
    duration: float,
    method: str,
    dt: float | None,
    record_period: float,
    *,
    fused: bool = True,
    guard: InstabilityGuard | bool | None = True,
) -> TrackingRun:
    """The law inside every integrator stage (the thesis's control), recorded periodically.

    ``fused`` uses `BeamTrackingLaw.closed_loop_accel` (one elastic force per stage);
    ``False`` uses ``model.accel(t, q, v, law(t, q, v))`` (two). ``guard=True`` builds an
    `InstabilityGuard` for `method` and `dt`.
    """
    model = law.model
    if guard is True:
        guard = InstabilityGuard(model, dt, method, record_period=record_period)
    rows, record = _recorder(law, guard or None)

    def generic(t, q, v):
        return model.accel(t, q, v, law(t, q, v))

    accel: Callable = law.closed_loop_accel if fused else generic
    trajectory: Trajectory = integrate(
        accel,
        (0.0, duration),
        q0,
        v0,
        method=method,
        dt=dt,
        record_period=record_period,
        observer=lambda t, q, v: record(t, q, v, law(t, q, v)),
    )
    return _collect(rows, trajectory.nfev)


def run_sampled(
    law: BeamTrackingLaw,
    q0: np.ndarray,
    v0: np.ndarray,
    duration: float,
    control_period: float,
    method: str,
    dt: float,
    record_period: float | None = None,
    *,
    guard: InstabilityGuard | bool | None = True,
) -> TrackingRun:
    """Sample-and-hold: the law every `control_period`, held over the plant's fine steps.

    Goes through `ucm_dynamics.simulate.simulate_sampled` (``integrators.step_interval``
    with u held), exactly what the plant node does in lockstep.
    """
    from ucm_dynamics.simulate import simulate_sampled

    model = law.model
    if guard is True:
        guard = InstabilityGuard(model, dt, method, control_period=control_period)
    rows, record = _recorder(law, guard or None)
    stats = simulate_sampled(
        model,
        law,
        q0,
        v0,
        duration,
        control_period,
        IntegratorConfig(method, dt),
        record_period,
        recorder=record,
    )
    return _collect(rows, stats.nfev)

"""Synchronisation of the slaves with the master by the fundamental equation (spec §3.4-3.5).

Constraints (thesis eq. 4.9-4.12, signs repaired in spec §3.4):

- no control on the master, ``θ_m'' = F^gyro_m``;
- tracking ``e_i = θ_m - θ_i``, stabilised as ``e_i'' + c e_i' + k e_i = 0`` (c, k > 0;
  c = 1, k = 2 in every example).

Stacked as ``A q'' = b`` with ``M = I``::

    A = [ 1        0_{1×n} ]      b = [ F^gyro_m                            ]
        [ 1_{n×1}  -I_n    ]          [ -c (θ_m' - θ_i') - k (θ_m - θ_i)     ]

``A^{-1} = A``, so the control of the fundamental equation is (eq. 4.13-4.15)::

    F_c = A^+ (b - A a) = A b - a
    F_c,m = 0,   F_c,i = c e_i' + k e_i + F^gyro_m - [F^gyro_i + T_i / I_i]

in acceleration units (torque / I); the physical torque is ``I_i F_c,i``. The closed loop
``θ_i'' = F^gyro_m + c e_i' + k e_i`` gives exactly ``e_i'' + c e_i' + k e_i = 0``, whatever
the master, the slaves and the coupling: `analytic_error` is the test oracle.

`SyncLaw` evaluates either the closed form or the general solver
(:func:`ucm_dynamics.fundamental.uk_force` with the rows built by
:mod:`ucm_dynamics.constraints`); they agree to round-off.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

import numpy as np

from ucm_dynamics import constraints, fundamental
from ucm_dynamics.law import Law
from ucm_dynamics.system import System

SOLVERS = ('closed_form', 'uk')


def _check_gain(value: float, name: str) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0):
        raise ValueError(
            f"`{name}` must be a finite number > 0 (the stabilised error e'' + c e' + k e = 0 "
            f'converges only for c, k > 0); got {value}'
        )
    return value


def tracking_matrix(n_slaves: int) -> np.ndarray:
    """``R = [1_{n×1}, -I_n]`` (n, n+1): ``R q = (θ_m - θ_i)_i``."""
    R = np.zeros((n_slaves, n_slaves + 1))
    R[:, 0] = 1.0
    R[:, 1:] = -np.eye(n_slaves)
    return R


@dataclass(frozen=True, eq=False)
class SyncLaw(Law):
    """Synchronisation law ``u = law(t, q, v)`` (pure), shape (n+1,), ``u[0] = 0``.

    Parameters
    ----------
    system : GyroSystem
        The gyros' `System` (`ucm_dynamics.gyro.model.GyroSystem`).
    c : float
        Damping gain of the error dynamics [1/s], > 0 (thesis: 1).
    k : float
        Stiffness gain [1/s^2], > 0 (thesis: 2).
    solver : {'closed_form', 'uk'}
        Closed form (eq. 4.15) or the general fundamental equation with A, b of eq. 4.12.
    """

    system: System
    c: float = 1.0
    k: float = 2.0
    solver: str = 'closed_form'
    _constraints: tuple = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not isinstance(self.system, System):
            raise ValueError(f'`system` must be a GyroSystem; got {type(self.system).__name__}')
        object.__setattr__(self, 'c', _check_gain(self.c, 'control.c'))
        object.__setattr__(self, 'k', _check_gain(self.k, 'control.k'))
        if self.solver not in SOLVERS:
            raise ValueError(
                f'`control.solver` must be one of {", ".join(SOLVERS)}; got {self.solver!r}'
            )
        tracking = constraints.LinearConstraint(
            tracking_matrix(self.system.n_slaves), c=self.c, k=self.k
        )
        object.__setattr__(self, '_constraints', (tracking,))

    @property
    def actuators(self) -> np.ndarray:
        """0-based actuated coordinates (the slaves)."""
        return self.system.actuated

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Generalised control ``F_c`` [rad/s^2] (acceleration units, M = I)."""
        if self.solver == 'uk':
            return self.force_uk(t, q, v)
        return self.force_closed_form(t, q, v)

    def force_closed_form(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``F_c = A b - a``: ``F_c,m = 0``, ``F_c,i = c e_i' + k e_i + a_m - a_i`` (eq. 4.15)."""
        a = self.system.applied_force(t, q, v)  # M = I: the unconstrained acceleration
        u = self.c * (v[0] - v) + self.k * (q[0] - q) + (a[0] - a)
        u[0] = 0.0
        return u

    def constraint_matrices(
        self, t: float, q: np.ndarray, v: np.ndarray, a: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """``A`` ((n+1)×(n+1)) and ``b`` of eq. 4.12, from the constraint library.

        Row 0: no control on the master (``N (M q'' - F) = 0`` with N selecting the
        master); rows 1..n: ``R q'' = -c R q' - k R q`` with ``R = [1, -I_n]``.
        """
        if a is None:
            a = self.system.applied_force(t, q, v)
        master = constraints.NoControlConstraint([0], self.system.mass(q).factorised, a)
        return constraints.stack((master, *self._constraints), t, q, v)

    def force_uk(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``F_c = M^{1/2} (A M^{-1/2})^+ (b - A a)`` by SVD (spec §1.3 with eq. 4.12)."""
        a = self.system.applied_force(t, q, v)
        A, b = self.constraint_matrices(t, q, v, a)
        return fundamental.uk_force(A, b, a, self.system.mass(q)).force

    def constraint_error(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(e, e')`` per slave: ``e_i = θ_m - θ_i`` [rad], ``e_i' = θ_m' - θ_i'`` [rad/s]."""
        q = np.asarray(q, dtype=float)
        v = np.asarray(v, dtype=float)
        return q[0] - q[1:], v[0] - v[1:]

    def torques(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Physical control torques ``I_i F_c,i`` [N m], shape (n+1,) (master 0)."""
        return self.system.torques(self(t, q, v))

    def closed_loop_jacobian(
        self, t: float, q: np.ndarray, v: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Jacobian of the closed loop ``q'' = A b``: row i = master row + error gains.

        ``θ_i'' = F^gyro_m + c (θ_m' - θ_i') + k (θ_m - θ_i)``, so the slave rows are the
        master's row of the uncontrolled Jacobian plus ``k (e_m - e_i)`` in ``dq`` and
        ``c (e_m - e_i)`` in ``dv`` (e_j the unit vectors). Its Lyapunov spectrum is the
        master's plus ``Re(-c/2 ± sqrt(c^2/4 - k))`` twice per slave.
        """
        dq_free, dv_free, dt_free = self.system.jacobian(t, q, v)
        n = self.system.n
        dq = np.tile(dq_free[0], (n, 1))
        dv = np.tile(dv_free[0], (n, 1))
        dt = np.full(n, dt_free[0])
        dq[1:, 0] += self.k
        dv[1:, 0] += self.c
        dq[1:, 1:] -= self.k * np.eye(n - 1)
        dv[1:, 1:] -= self.c * np.eye(n - 1)
        return dq, dv, dt

    def analytic_error(
        self, t: np.ndarray | float, e0: np.ndarray, e0_dot: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(e(t), e'(t))`` of ``e'' + c e' + k e = 0`` from ``(e0, e0')`` (`error_solution`)."""
        return error_solution(t, e0, e0_dot, self.c, self.k)


def error_solution(
    t: np.ndarray | float, e0: np.ndarray, e0_dot: np.ndarray, c: float = 1.0, k: float = 2.0
) -> tuple[np.ndarray, np.ndarray]:
    """Exact solution of ``e'' + c e' + k e = 0`` (spec §3.5), broadcast over t and slaves.

    Underdamped (``k > c^2/4``, the thesis's c = 1, k = 2: ``ω_d = √7/2``)::

        e(t) = e^{-ct/2} [ e0 cos(ω_d t) + (e0' + c e0/2) / ω_d sin(ω_d t) ]

    and the cosh/sinh (overdamped) or linear (critical) forms otherwise.

    Parameters
    ----------
    t : float or ndarray, shape (k,)
        Times [s] since the start.
    e0, e0_dot : ndarray, shape (n,)
        Initial errors [rad] and rates [rad/s].

    Returns
    -------
    e, e_dot : ndarray, shape (k, n) (or (n,) for scalar t)
    """
    t = np.asarray(t, dtype=float)
    tt = t[..., None]
    e0 = np.asarray(e0, dtype=float)
    e0_dot = np.asarray(e0_dot, dtype=float)
    sigma = 0.5 * c
    disc = k - sigma * sigma
    b = e0_dot + sigma * e0
    decay = np.exp(-sigma * tt)
    if disc > 0:
        w = math.sqrt(disc)
        cos, sin = np.cos(w * tt), np.sin(w * tt)
        e = decay * (e0 * cos + b / w * sin)
        e_dot = decay * (e0_dot * cos - (sigma * b + w * w * e0) / w * sin)
    elif disc < 0:
        w = math.sqrt(-disc)
        cosh, sinh = np.cosh(w * tt), np.sinh(w * tt)
        e = decay * (e0 * cosh + b / w * sinh)
        e_dot = decay * (e0_dot * cosh + (w * w * e0 - sigma * b) / w * sinh)
    else:
        e = decay * (e0 + b * tt)
        e_dot = decay * (e0_dot - sigma * b * tt)
    return e, e_dot


@dataclass(frozen=True, eq=False)
class ClosedLoop:
    """The synchronised system ``q'' = a + F_c`` as a model: ``accel`` and ``jacobian``.

    For :func:`ucm_dynamics.lyapunov.spectrum`: its spectrum is the master's plus
    ``Re(-c/2 ± sqrt(c^2/4 - k))`` twice per slave (-0.5 for c = 1, k = 2).
    """

    law: SyncLaw

    def accel(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return self.law.system.accel(t, q, v, self.law(t, q, v))

    def jacobian(
        self, t: float, q: np.ndarray, v: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.law.closed_loop_jacobian(t, q, v)


@dataclass(frozen=True)
class NoControl(Law):
    """The uncontrolled system: ``u = 0`` (``control.law: none``)."""

    n: int
    is_zero = True

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return np.zeros(self.n)

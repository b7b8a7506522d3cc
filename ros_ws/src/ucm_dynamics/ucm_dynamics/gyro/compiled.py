"""Compiled gyro right-hand sides on the shared compiled DOP853 (spec §3.1-3.5, §3.7).

- :func:`simulate_fast`: the closed loop ``q'' = a(t, q, q') + F_c`` of a `GyroSystem`
  under the closed-form `SyncLaw` (or uncontrolled) in :mod:`ucm_dynamics.compiled_dop853`,
  scipy's DOP853 step for step, with the singularity guard on every accepted step;
- :func:`closed_loop_rhs`: the same rhs called from Python (tests);
- :func:`variational_kernels`: the uncontrolled equations with their variational equations
  ``Φ' = J Φ`` and the divergence integral, for :mod:`ucm_dynamics.lyapunov`.

The physics is the formulas of :mod:`.dynamics`, compiled here and evaluated over arrays by
the model (`GyroGroup.accel`, `jacobian`), so the two agree to round-off (the coupling sums
differ in order only); the closed-form control is `SyncLaw.force_closed_form`'s expression.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
import math

from numba import njit
import numpy as np

from ucm_dynamics import compiled_dop853, jit_cache
from ucm_dynamics.gyro import dynamics
from ucm_dynamics.gyro.control import SyncLaw
from ucm_dynamics.gyro.dynamics import NON_SLEEPING, GyroSingularity
from ucm_dynamics.system import Segment, System

# ---------------------------------------------------------------------------------------
# right-hand sides


# the formulas of `dynamics`, compiled for one gyro or bond
_bond_force = njit(cache=True, inline='always')(dynamics.bond_force)
_gyroscopic = njit(cache=True, inline='always')(dynamics.gyroscopic)
_free_accel = njit(cache=True, inline='always')(dynamics.free_accel)
_gyroscopic_slope = njit(cache=True, inline='always')(dynamics.gyroscopic_slope)
_free_jacobian = njit(cache=True, inline='always')(dynamics.free_jacobian)


@njit(cache=True)
def _unconstrained(params, t, y, out):
    """``a = F^gyro + T(θ)/I`` of the ``N`` gyros of ``y = (θ, θ', ...)`` into ``out[:N]``."""
    non_sleeping = params[0]
    alpha2, beta, c, e, f, omega, inertia, p_phi, p_psi = params[1:10]
    bond_i, bond_j, bond_code, p1, p2 = params[10:15]
    N = alpha2.size
    for g in range(N):
        term, sin = _gyroscopic(non_sleeping, alpha2[g], p_phi[g], p_psi[g], y[g])
        out[g] = _free_accel(term, sin, y[N + g], beta[g], c[g], e[g], f[g], omega[g], t)
    for b in range(bond_i.size):
        i = bond_i[b]
        j = bond_j[b]
        force = _bond_force(bond_code[b], p1[b], p2[b], y[j] - y[i])[0]
        out[i] += force / inertia[i]
        out[j] -= force / inertia[j]


@njit(cache=True)
def _closed_loop(params, t, y, dydt):
    """``y = (θ, θ')`` -> ``(θ', a + F_c)`` with the closed-form sync control (eq. 4.15)."""
    N = params[1].size
    controlled, gain_c, gain_k = params[15:18]
    for g in range(N):
        dydt[g] = y[N + g]
    accel = dydt[N:]
    _unconstrained(params, t, y, accel)
    if controlled:
        a_m = accel[0]
        for g in range(1, N):
            u = gain_c * (y[N] - y[N + g]) + gain_k * (y[0] - y[g]) + (a_m - accel[g])
            accel[g] = accel[g] + u


@njit(cache=True)
def _guard(params, t, y):
    """Index of the first gyro outside its open θ interval (or not finite), -1 if none."""
    lo, hi = params[18:20]
    N = lo.size
    for g in range(N):
        theta = y[g]
        if not (theta > lo[g] and theta < hi[g]) or not math.isfinite(y[N + g]):
            return g
    return -1


@njit(cache=True)
def _variational(params, t, y, dydt):
    """State ``(θ, θ', τ, Φ (m×m row-major), ∫div)`` with ``m = 2N + 1``.

    ``x' = (θ', a(τ, θ, θ'), 1)``, ``Φ' = J Φ`` with
    ``J = [[0, I, 0], [∂a/∂θ, ∂a/∂θ', ∂a/∂τ], [0, 0, 0]]``, and the divergence
    ``tr J = Σ (-c_g - 3 e_g θ_g'^2)`` integrated in the last slot (spec §3.7).
    """
    non_sleeping = params[0]
    alpha2, beta, c, e, f, omega, inertia, p_phi, p_psi = params[1:10]
    bond_i, bond_j, bond_code, p1, p2 = params[10:15]
    N = alpha2.size
    m = 2 * N + 1
    tau = y[2 * N]
    for g in range(N):
        dydt[g] = y[N + g]
    _unconstrained(params, tau, y, dydt[N : 2 * N])
    dydt[2 * N] = 1.0
    # Jacobian blocks: dq (N×N), dv (diagonal), dt (N)
    dq = np.zeros((N, N))
    dv = np.empty(N)
    dt = np.empty(N)
    divergence = 0.0
    for g in range(N):
        slope, cos, sin = _gyroscopic_slope(non_sleeping, alpha2[g], p_phi[g], p_psi[g], y[g])
        dq[g, g], dv[g], dt[g] = _free_jacobian(
            slope, cos, sin, y[N + g], beta[g], c[g], e[g], f[g], omega[g], tau
        )
        divergence += dv[g]
    for bnd in range(bond_i.size):
        i = bond_i[bnd]
        j = bond_j[bnd]
        k = _bond_force(bond_code[bnd], p1[bnd], p2[bnd], y[j] - y[i])[1]
        dq[i, i] -= k / inertia[i]
        dq[i, j] += k / inertia[i]
        dq[j, j] -= k / inertia[j]
        dq[j, i] += k / inertia[j]
    base = m
    # rows 0..N-1 of Φ' are rows N..2N-1 of Φ
    for r in range(N):
        for col in range(m):
            dydt[base + r * m + col] = y[base + (N + r) * m + col]
    for r in range(N):
        for col in range(m):
            total = dv[r] * y[base + (N + r) * m + col] + dt[r] * y[base + 2 * N * m + col]
            for s in range(N):
                total += dq[r, s] * y[base + s * m + col]
            dydt[base + (N + r) * m + col] = total
    for col in range(m):
        dydt[base + 2 * N * m + col] = 0.0
    dydt[base + m * m] = divergence


@njit(cache=True)
def _held(params, t, y, dydt):
    """``y = (θ, θ')`` -> ``(θ', a + u)`` with the held control ``u = params[1]`` [rad/s²]
    (M = I: the torque ``I_i u_i`` over I_i; spec §3.1, §3.5).

    Checks every evaluation as the scipy path's model does (`GyroSystem.accel`): the
    first θ_g outside its interval ``(lo_g, hi_g)``, else the first non-finite
    acceleration, is written to ``params[2] = (g, t, θ_g)`` (kept until reset to
    ``g = -1``); `_held_guard` then stops the run at the next accepted step.
    """
    group, u, event = params
    lo, hi = group[18:20]
    N = u.size
    for g in range(N):
        dydt[g] = y[N + g]
    accel = dydt[N:]
    _unconstrained(group, t, y, accel)
    for g in range(N):
        accel[g] = accel[g] + u[g]
    if event[0] < 0.0:
        bad = -1
        for g in range(N):
            if not (y[g] > lo[g] and y[g] < hi[g]):
                bad = g
                break
        if bad < 0:
            for g in range(N):
                if not math.isfinite(accel[g]):
                    bad = g
                    break
        if bad >= 0:
            event[0] = bad
            event[1] = t
            event[2] = y[bad]


@njit(cache=True)
def _held_guard(params, t, y):
    """The gyro `_held` flagged (>= 0), or -1."""
    return int(params[2][0])


_SOURCES = [__file__, dynamics.__file__]
_CLOSED_LOOP = compiled_dop853.build(_closed_loop, _guard, name='gyro', sources=_SOURCES)
_VARIATIONAL = compiled_dop853.build(
    _variational, _guard, name='gyro_variational', sources=_SOURCES
)
_HELD = compiled_dop853.build(_held, _held_guard, name='gyro_held', sources=_SOURCES)


# ---------------------------------------------------------------------------------------
# parameters


def _group_params(group, lo: np.ndarray, hi: np.ndarray, law=None) -> tuple:
    gyros = group.gyros
    bond_i, bond_j, code, p1, p2 = group.coupling.arrays()
    controlled = isinstance(law, SyncLaw)
    gain_c = float(law.c) if controlled else 0.0
    gain_k = float(law.k) if controlled else 0.0

    def arr(x):
        return np.ascontiguousarray(x, dtype=float)

    return (
        gyros.form == NON_SLEEPING,
        arr(gyros.alpha * gyros.alpha),
        arr(gyros.beta),
        arr(gyros.c),
        arr(gyros.e),
        arr(gyros.f),
        arr(gyros.omega),
        arr(gyros.inertia),
        arr(gyros.p_phi),
        arr(gyros.p_psi),
        np.ascontiguousarray(bond_i),
        np.ascontiguousarray(bond_j),
        np.ascontiguousarray(code),
        arr(p1),
        arr(p2),
        controlled,
        gain_c,
        gain_k,
        arr(lo),
        arr(hi),
    )


def supports(system, law) -> bool:
    """True if :func:`simulate_fast` runs this pair (closed-form `SyncLaw`, no control)."""
    if not isinstance(system, System):
        return False
    if law is None or law.is_zero:
        return True
    return (
        isinstance(law, SyncLaw)
        and law.solver == 'closed_form'
        and law.system.same_physics(system)
    )


def kernel_params(system: System, law, q0: np.ndarray | None = None) -> tuple:
    """The system and law as the flat tuple the closed-loop kernel reads.

    ``q0`` fixes the guard's intervals (`GyroSystem.guard`); None disables the guard's
    interval (only non-finite states are refused).
    """
    if not supports(system, law):
        raise ValueError(
            "`law` must be None, NoControl or a SyncLaw of this system with solver='closed_form'"
        )
    if q0 is None:
        lo, hi = np.full(system.n, -np.inf), np.full(system.n, np.inf)
    else:
        guard = system.guard(q0)
        lo, hi = guard.lo, guard.hi
    law = law if isinstance(law, SyncLaw) else None
    return _group_params(system.group, lo, hi, law)


def closed_loop_rhs(system: System, law, t: float, y: np.ndarray) -> np.ndarray:
    """Compiled ``(θ', a + F_c)``, shape (2(n+1),): the model's closed loop to round-off."""
    y = np.ascontiguousarray(y, dtype=float)
    if y.shape != (2 * system.n,):
        raise ValueError(f'`y` must have shape ({2 * system.n},); got {y.shape}')
    dydt = np.empty_like(y)
    _closed_loop(kernel_params(system, law), float(t), y, dydt)
    return dydt


# ---------------------------------------------------------------------------------------
# runs


def simulate_fast(
    system: System,
    law,
    q0: np.ndarray,
    v0: np.ndarray,
    duration: float,
    rtol: float = 1e-9,
    atol: float = 1e-12,
    record_period: float = 0.01,
    progress: Callable[[float], None] | None = None,
    chunk: int = 2000,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int] | None:
    """Closed-loop gyro run with the compiled DOP853 (spec §3.3-3.5); None if unsupported.

    Integrates ``q'' = a(t, q, q') + F_c`` (``F_c`` of the closed-form `SyncLaw`, or 0) from
    ``t = 0`` to ``duration``, taking the steps scipy's DOP853 takes (to round-off) and
    sampling the dense output every ``record_period``, like ``simulate_continuous`` with
    ``IntegratorConfig('DOP853', rtol=rtol, atol=atol)``. Every accepted step is checked
    against the singularity guard of ``q0`` (`GyroSystem.guard`).

    Parameters
    ----------
    system : GyroSystem
    law : SyncLaw (closed_form), NoControl or None
    q0, v0 : ndarray, shape (n+1,)
        Initial θ [rad] and θ' [rad/s]; checked by `GyroSystem.check_initial`.
    duration : float
        End time [s], > 0.
    rtol, atol : float
        DOP853 tolerances (thesis: 1e-9, 1e-12).
    record_period : float
        Sampling period [s], > 0.
    progress : callable ``progress(t)``, optional
    chunk : int
        Record instants per compiled call.

    Returns
    -------
    (t, q, v, nfev) or None
        ``t`` (k,) [s], ``q`` and ``v`` (k, n+1), right-hand-side evaluations; None when
        `system`/`law` are not covered (e.g. ``solver='uk'``): use the scipy path.

    Raises
    ------
    GyroSingularity
        A gyro left the open interval it started in (reached a singularity).
    """
    if not supports(system, law):
        return None
    q0 = np.asarray(q0, dtype=float).ravel()
    v0 = np.asarray(v0, dtype=float).ravel()
    system.check_initial(q0, v0)
    params = kernel_params(system, law, q0)
    try:
        return compiled_dop853.integrate_second_order(
            _CLOSED_LOOP, params, q0, v0, duration, rtol, atol, float(record_period), progress,
            chunk,
        )  # fmt: skip
    except compiled_dop853.GuardTrippedError as exc:
        raise GyroSingularity(
            system.names[exc.code], exc.t, exc.y[exc.code], system.form
        ) from None


def segments_fast(
    system: System, law, q0, v0, duration: float, rtol: float, atol: float, record_period
) -> Iterator[Segment]:
    """`simulate_fast` as one `Segment` of the whole run (the run starts when the first
    segment is asked for)."""
    t, q, v, nfev = simulate_fast(system, law, q0, v0, duration, rtol, atol, record_period)
    yield Segment(t, q, v, nfev=nfev)


def variational_kernels(model, q0: np.ndarray) -> tuple:
    """``(kernels, params)`` of the variational system of an uncontrolled group or system.

    The state layout is ``(θ (N), θ' (N), τ, Φ ((2N+1)^2, row-major), ∫ div)``; the guard
    checks θ against the intervals of ``q0`` (`GyroGroup.guard`).
    """
    guard = model.guard(np.asarray(q0, dtype=float))
    group = model.group  # a GyroSystem's, or a GyroGroup itself
    return _VARIATIONAL, _group_params(group, guard.lo, guard.hi)


def held_stepper(system: System, guard, rtol: float, atol: float):
    """One sample-and-hold interval of the gyros with a held control, compiled
    (`compiled_dop853.HeldInterval`).

    ``stepper(u, t0, t1, q, v) -> (q1, v1, nfev)`` integrates ``q'' = a(t, q, q') + u``
    (spec §3.1, §3.5; ``u`` [rad/s²] constant, the torque ``I_i u_i``) from ``t0`` to
    ``t1`` [s]: what ``integrators.step_interval(solvers.held_accel(model, u), ...)``
    computes with scipy's DOP853 for the guarded system of a scenario
    (`GyroSystem.guarded`), the same steps to round-off. Like that system it raises
    `GyroSingularity` at the first evaluation with a θ outside the guard's interval or a
    non-finite acceleration (gyro, time and value). `GyroSystem.held_stepper` builds it.

    Parameters
    ----------
    system : GyroSystem
    guard : SingularityGuard or None
        The open intervals θ must stay in (`GyroSystem.guard` of the initial state); None:
        only a non-finite state or acceleration is refused (as `GyroSystem.accel` does).
    rtol, atol : float
        DOP853 tolerances.
    """
    if not isinstance(system, System):
        raise ValueError(f'`system` must be a GyroSystem; got {type(system).__name__}')
    n = system.n
    control, event = np.zeros(n), np.full(3, -1.0)
    if guard is None:
        lo, hi = np.full(n, -np.inf), np.full(n, np.inf)
    else:
        lo, hi = guard.lo, guard.hi
    group = _group_params(system.group, lo, hi)

    def reset() -> None:
        event[0] = -1.0

    def refused(error: Exception) -> Exception | None:
        if event[0] < 0.0:
            return None
        g = int(event[0])
        return GyroSingularity(system.names[g], event[1], event[2], system.form)

    return compiled_dop853.HeldInterval(
        _HELD, (group, control, event), control, rtol, atol, reset, refused
    )


jit_cache.drop_stale(
    [_unconstrained, _closed_loop, _guard, _variational, _held, _held_guard], _SOURCES
)

"""Compiled closed-loop lattice: numba right-hand side and DOP853 in one kernel.

The embedded run of a lattice under the closed-form energy law (lattice spec §2.3–2.6,
thesis eq. 3.4–3.18) spends its time in scipy's per-step Python bookkeeping, not in the
physics. This module compiles both:

- :func:`closed_loop_rhs`: ``x = (q, q')`` -> ``x' = (q', M^-1 (F(q) + F_C))`` with the
  spring force of :meth:`Lattice.force` (all seven families, per-spring kind, both
  boundaries) and the closed-form control (eq. 3.18)::

      F_C = -α0 (H(q, q') - H*) C^T C M q'

- :func:`simulate_energy_control_dop853`: the same Dormand–Prince 8(5,3) method as
  :class:`scipy.integrate.DOP853` (Hairer's coefficients, read from scipy at import
  time; the same error norm, step-size control and initial-step selection), with the
  7th-order dense output at the record instants, exactly as
  :func:`ucm_dynamics.integrators.integrate` drives scipy. The two paths take the same
  steps up to round-off, so their results agree to the integrator tolerance.

References
----------
E. Hairer, S. P. Nørsett, G. Wanner, *Solving Ordinary Differential Equations I:
Nonstiff Problems*, 2nd ed., Springer 1993, §II.4 (initial step), §II.10 (DOP853).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
import math

from numba import njit
import numpy as np
from scipy.integrate._ivp import dop853_coefficients as _dop853

from ucm_dynamics.integrators import record_times, validate_method
from ucm_dynamics.lattice.control import EnergyLaw
from ucm_dynamics.lattice.model import Lattice

# Hairer's DOP853 tableau, as scipy uses it: 12 stages plus the FSAL stage (row 12) and
# three extra stages (rows 13-15) for the dense output.
_N_STAGES = _dop853.N_STAGES
_A = np.ascontiguousarray(_dop853.A, dtype=float)
_B = np.ascontiguousarray(_dop853.B, dtype=float)
_C = np.ascontiguousarray(_dop853.C, dtype=float)
_E3 = np.ascontiguousarray(_dop853.E3, dtype=float)
_E5 = np.ascontiguousarray(_dop853.E5, dtype=float)
_D = np.ascontiguousarray(_dop853.D, dtype=float)
_TABLEAU = (_A, _B, _C, _E3, _E5, _D)

# scipy.integrate._ivp.rk constants
_SAFETY = 0.9
_MIN_FACTOR = 0.2
_MAX_FACTOR = 10.0
_ERROR_EXPONENT = -1.0 / 8.0  # -1 / (error estimator order 7 + 1)

# kernel status codes
_RUNNING, _FINISHED, _TOO_SMALL_STEP = 0, 1, -1
# slots of the scalar state vector carried between kernel calls
_T, _H_ABS, _T_OLD, _H_PREV, _NFEV, _NSTEPS, _STATUS, _HAS_DENSE = range(8)


# ---------------------------------------------------------------------------------------
# right-hand side


@njit(cache=True, inline='always')
def _spring(kind, a, b, x):
    """(tension f(x) [N], potential u(x) [J]) of one spring, as :mod:`.potentials`."""
    if kind == 6:
        e = math.expm1(b * x)
        return a * e, (a / b) * e - a * x
    x2 = x * x
    if kind == 1:
        return x * (a + b * x2), x2 * (0.5 * a + 0.25 * b * x2)
    if kind == 0:
        return a * x2 * x, 0.25 * a * x2 * x2
    if kind == 2:
        return a * x2 * x2 * x, a * x2 * x2 * x2 / 6.0
    if kind == 3:
        return x2 * x * (a + b * x2), x2 * x2 * (0.25 * a + b * x2 / 6.0)
    if kind == 4:
        return a * x2 * x2 * x2 * x, 0.125 * a * x2 * x2 * x2 * x2
    return x2 * x2 * x * (a + b * x2), x2 * x2 * x2 * (a / 6.0 + 0.125 * b * x2)


@njit(cache=True)
def _rhs(params, y, dydt):
    """Write ``x' = (q', M^-1 (F(q) + F_C))`` of the state ``y = (q, q')`` into ``dydt``."""
    masses, kinds, a, b, fixed_free, actuators, h_star, alpha0, controlled = params
    n = masses.size
    springs = kinds.size
    potential = 0.0
    previous = 0.0
    for j in range(springs):
        # spring j joins mass j-1 and mass j (index -1 and n are the walls)
        left = y[j - 1] if j > 0 else 0.0
        right = y[j] if j < n else 0.0
        f, u = _spring(kinds[j], a[j], b[j], right - left)
        potential += u
        if j > 0:
            dydt[n + j - 1] = f - previous  # F_i = f_{i+1} - f_i
        previous = f
    if fixed_free:
        dydt[2 * n - 1] = -previous
    for i in range(n):
        dydt[i] = y[n + i]
    if controlled:
        kinetic = 0.0
        for i in range(n):
            kinetic += masses[i] * (y[n + i] * y[n + i])
        gain = -alpha0 * (0.5 * kinetic + potential - h_star)
        for i in actuators:
            dydt[n + i] += gain * masses[i] * y[n + i]
    for i in range(n):
        dydt[n + i] /= masses[i]


@njit(cache=True)
def _energy(params, y):
    """Total energy H(q, q') [J] of the state ``y = (q, q')`` (eq. 3.3)."""
    masses, kinds, a, b, _, _, _, _, _ = params
    n = masses.size
    total = 0.0
    for j in range(kinds.size):
        left = y[j - 1] if j > 0 else 0.0
        right = y[j] if j < n else 0.0
        total += _spring(kinds[j], a[j], b[j], right - left)[1]
    for i in range(n):
        total += 0.5 * masses[i] * y[n + i] * y[n + i]
    return total


def kernel_params(lattice: Lattice, law: EnergyLaw | None) -> tuple:
    """The lattice and law as the flat tuple of arrays and scalars the kernels read.

    ``law=None`` is the uncontrolled lattice (``F_C = 0``). Only the closed-form energy
    law is compiled: its force equals the general UK solution to round-off (spec §2.6).
    """
    if not isinstance(lattice, Lattice):
        raise ValueError(f'`lattice` must be a Lattice; got {type(lattice).__name__}')
    if law is None:
        actuators, h_star, alpha0, controlled = np.zeros(0, dtype=np.int64), 0.0, 0.0, False
    elif isinstance(law, EnergyLaw) and law.solver == 'closed_form':
        if law.lattice.n != lattice.n:
            raise ValueError(
                f'`law` is for a lattice of {law.lattice.n} masses; `lattice` has {lattice.n}'
            )
        actuators = np.asarray(law.actuators, dtype=np.int64)
        h_star, alpha0, controlled = float(law.h_star), float(law.alpha0), True
    else:
        raise ValueError(
            "`law` must be None (uncontrolled) or an EnergyLaw with solver='closed_form'; "
            f'got {law!r:.80}'
        )
    return (
        np.ascontiguousarray(lattice.masses, dtype=float),
        np.ascontiguousarray(lattice.kinds, dtype=np.int64),
        np.ascontiguousarray(lattice.a, dtype=float),
        np.ascontiguousarray(lattice.b, dtype=float),
        lattice.boundary == 'fixed-free',
        np.ascontiguousarray(actuators),
        h_star,
        alpha0,
        controlled,
    )


def supports(law) -> bool:
    """True if :func:`simulate_energy_control_dop853` can run ``law`` (None or closed form)."""
    return law is None or (isinstance(law, EnergyLaw) and law.solver == 'closed_form')


def closed_loop_rhs(lattice: Lattice, law: EnergyLaw | None, y: np.ndarray) -> np.ndarray:
    """Compiled ``x' = (q', M^-1 (F(q) + F_C(q, q')))`` [m/s, m/s²], shape (2n,).

    Equals ``concatenate((v, lattice.accel(t, q, v, law(t, q, v))))`` to round-off.
    """
    y = np.ascontiguousarray(y, dtype=float)
    if y.shape != (2 * lattice.n,):
        raise ValueError(f'`y` must have shape ({2 * lattice.n},); got {y.shape}')
    dydt = np.empty_like(y)
    _rhs(kernel_params(lattice, law), y, dydt)
    return dydt


# ---------------------------------------------------------------------------------------
# DOP853 (scipy.integrate._ivp.rk.DOP853, step for step)


@njit(cache=True)
def _rms(x):
    return math.sqrt(np.sum(x * x) / x.size)


@njit(cache=True)
def _initial_step(params, t0, y0, f0, t_bound, rtol, atol):
    """scipy's ``select_initial_step`` (Hairer §II.4) for order 7; one rhs evaluation."""
    interval = abs(t_bound - t0)
    scale = atol + np.abs(y0) * rtol
    d0 = _rms(y0 / scale)
    d1 = _rms(f0 / scale)
    h0 = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
    h0 = min(h0, interval)
    y1 = y0 + h0 * f0
    f1 = np.empty_like(y0)
    _rhs(params, y1, f1)
    d2 = _rms((f1 - f0) / scale) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / 8.0)
    return min(100.0 * h0, h1, interval)


@njit(cache=True)
def _combine(K, stages, row, out):
    """``out = Σ_{j<stages} row_j K_j``, summed over j in order for every component.

    The per-component order of the sums is that of a plain dot product; the loop over
    components is innermost so it vectorises, and zero tableau entries are skipped
    (adding ``0 K_j`` changes nothing).
    """
    out[:] = 0.0
    for j in range(stages):
        c = row[j]
        if c != 0.0:
            for k in range(out.size):
                out[k] += K[j, k] * c


@njit(cache=True)
def _stage_state(K, stages, row, y, h, out):
    """``out = y + h Σ_{j<stages} row_j K_j`` (``y + np.dot(K[:s].T, a[:s]) * h``)."""
    _combine(K, stages, row, out)
    for k in range(y.size):
        out[k] = y[k] + out[k] * h


@njit(cache=True)
def _try_step(params, tableau, y, h, K, y_new, work, err5, err3, rtol, atol):
    """One DOP853 attempt of step ``h`` from ``y`` with ``K[0] = f(t, y)``.

    Fills ``K[1..12]`` (``K[12] = f(t + h, y_new)``), writes ``y_new`` and returns the
    scaled error norm of scipy's ``DOP853._estimate_error_norm``.
    """
    # the lattice is autonomous: the stage times (C) are not needed
    A, B, _, E3, E5, _ = tableau
    for s in range(1, _N_STAGES):
        _stage_state(K, s, A[s], y, h, work)
        _rhs(params, work, K[s])
    _stage_state(K, _N_STAGES, B, y, h, y_new)
    _rhs(params, y_new, K[_N_STAGES])
    _combine(K, _N_STAGES + 1, E5, err5)
    _combine(K, _N_STAGES + 1, E3, err3)
    err5_sq = 0.0
    err3_sq = 0.0
    for k in range(y.size):
        scale = atol + max(abs(y[k]), abs(y_new[k])) * rtol
        e5 = err5[k] / scale
        e3 = err3[k] / scale
        err5_sq += e5 * e5
        err3_sq += e3 * e3
    if err5_sq == 0.0 and err3_sq == 0.0:
        return 0.0
    return abs(h) * err5_sq / math.sqrt((err5_sq + 0.01 * err3_sq) * y.size)


@njit(cache=True)
def _prepare_dense(params, tableau, y_old, y, h, K, F, work):
    """Three extra stages and the interpolant coefficients ``F`` (scipy's Dop853 dense)."""
    A, _, _, _, _, D = tableau
    for s in range(_N_STAGES + 1, K.shape[0]):
        _stage_state(K, s, A[s], y_old, h, work)
        _rhs(params, work, K[s])
    for r in range(D.shape[0]):
        _combine(K, K.shape[0], D[r], F[3 + r])
    for k in range(y.size):
        dy = y[k] - y_old[k]
        F[0, k] = dy
        F[1, k] = h * K[0, k] - dy
        F[2, k] = 2.0 * dy - h * (K[_N_STAGES, k] + K[0, k])
        for r in range(D.shape[0]):
            F[3 + r, k] *= h


@njit(cache=True)
def _dense_at(t, t_old, t_new, y_old, F, out):
    """Evaluate the 7th-order interpolant at ``t`` in ``[t_old, t_new]``."""
    x = (t - t_old) / (t_new - t_old)
    for k in range(y_old.size):
        value = 0.0
        for i in range(F.shape[0]):
            value += F[F.shape[0] - 1 - i, k]
            value *= x if i % 2 == 0 else 1.0 - x
        out[k] = value + y_old[k]


@njit(cache=True)
def _start(params, t0, y0, t_bound, rtol, atol, y, f, scalars):
    """Initial derivative and step (scipy's ``RungeKutta.__init__``): 2 rhs evaluations."""
    y[:] = y0
    _rhs(params, y, f)
    scalars[_T] = t0
    scalars[_H_ABS] = _initial_step(params, t0, y, f, t_bound, rtol, atol)
    scalars[_NFEV] = 2.0
    scalars[_NSTEPS] = 0.0
    scalars[_STATUS] = _RUNNING
    scalars[_HAS_DENSE] = 0.0


@njit(cache=True)
def _advance(
    params,
    tableau,
    t_bound,
    rtol,
    atol,
    times,
    first,
    last,
    y,
    f,
    y_old,
    K,
    F,
    scalars,
    out,
    base,
    max_steps,
):
    """Step on until the record instants ``times[first:last]`` are written into
    ``out[first - base:last - base]``, or ``max_steps`` steps were taken.

    The integrator state (``y``, ``f = f(t, y)``, the stages ``K`` and interpolant
    ``y_old, F`` of the last step, and ``scalars``) carries over between calls, so a run
    cut into chunks takes the same steps as one call. Returns the index of the first
    instant not written: ``last`` on success, less after ``max_steps`` steps (the caller
    gets control back: progress, Ctrl-C) or if the step size fell below scipy's minimum
    (status ``_TOO_SMALL_STEP``).
    """
    n_state = y.size
    work = np.empty(n_state)
    y_new = np.empty(n_state)
    err5 = np.empty(n_state)
    err3 = np.empty(n_state)
    i = first
    steps = 0
    while i < last:
        t = scalars[_T]
        finished = scalars[_STATUS] == _FINISHED
        if scalars[_HAS_DENSE] == 1.0 and (times[i] <= t or finished):
            if times[i] == t:
                out[i - base, :] = y
            else:
                _dense_at(times[i], scalars[_T_OLD], t, y_old, F, out[i - base])
            i += 1
            continue
        if finished or steps >= max_steps:
            break
        steps += 1
        # --- one accepted step (scipy's RungeKutta._step_impl) ---
        min_step = 10.0 * abs(np.nextafter(t, np.inf) - t)
        h_abs = scalars[_H_ABS]
        if h_abs < min_step:
            h_abs = min_step
        rejected = False
        while True:
            if h_abs < min_step:
                scalars[_STATUS] = _TOO_SMALL_STEP
                return i
            t_new = t + h_abs
            if t_new - t_bound > 0:
                t_new = t_bound
            h = t_new - t
            h_abs = abs(h)
            K[0, :] = f
            error_norm = _try_step(params, tableau, y, h, K, y_new, work, err5, err3, rtol, atol)
            scalars[_NFEV] += _N_STAGES
            if error_norm < 1.0:
                if error_norm == 0.0:
                    factor = _MAX_FACTOR
                else:
                    factor = min(_MAX_FACTOR, _SAFETY * error_norm**_ERROR_EXPONENT)
                if rejected:
                    factor = min(1.0, factor)
                h_abs *= factor
                break
            factor = _SAFETY * error_norm**_ERROR_EXPONENT
            # max(MIN_FACTOR, factor) as Python evaluates it (a NaN factor gives MIN_FACTOR)
            h_abs *= factor if factor > _MIN_FACTOR else _MIN_FACTOR
            rejected = True
        y_old[:] = y
        y[:] = y_new
        f[:] = K[_N_STAGES]
        scalars[_T_OLD] = t
        scalars[_T] = t_new
        scalars[_H_PREV] = h
        scalars[_H_ABS] = h_abs
        scalars[_NSTEPS] += 1.0
        scalars[_HAS_DENSE] = 0.0
        if t_new - t_bound >= 0:
            scalars[_STATUS] = _FINISHED
        if t_new >= times[i] or scalars[_STATUS] == _FINISHED:
            # the interpolant only where a record instant falls in the step (3 rhs calls)
            _prepare_dense(params, tableau, y_old, y, h, K, F, work)
            scalars[_NFEV] += 3.0
            scalars[_HAS_DENSE] = 1.0
    return i


# ---------------------------------------------------------------------------------------
# public run


#: bound of the record buffer of one kernel call [bytes]
_CHUNK_BYTES = 32 * 1024 * 1024
#: steps x state size per kernel call: the caller gets control back every few 0.1 s
_MAX_WORK = 500_000


@dataclass(frozen=True)
class Segment:
    """What one kernel call of `iter_energy_control_dop853` produced.

    Attributes
    ----------
    t : ndarray, shape (k,)
        The record instants reached in this call [s] (k may be 0).
    q, v : ndarray, shape (k, n)
        Displacements [m] and velocities [m/s] at ``t``.
    t_now : float
        Time the integrator has reached [s] (>= t[-1]).
    step : float
        Size of its last step [s] (0 before the first).
    nfev : int
        Right-hand-side evaluations so far (as scipy counts them).
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    t_now: float
    step: float
    nfev: int


def iter_energy_control_dop853(
    lattice: Lattice,
    law: EnergyLaw | None,
    q0: np.ndarray,
    v0: np.ndarray,
    duration: float,
    rtol: float = 1e-10,
    atol: float = 1e-13,
    record_period: float = 0.01,
    chunk: int = 2000,
    max_work: int = _MAX_WORK,
) -> Iterator[Segment]:
    """The run of `simulate_energy_control_dop853`, handed out as it goes (`Segment` s).

    Memory is bounded independently of the duration: one buffer of at most ``chunk`` record
    instants and 32 MiB; a segment's ``q`` and ``v`` are views of it, valid until the next
    segment is asked for (copy what you keep). Each kernel call returns after at most
    ``max_work / (2 n)`` steps, so a consumer regains control every few tenths of a second
    whatever the step size (a stiff run, e.g. a spring force of e^30: Ctrl-C, progress, the
    step size). The steps
    are those of one uninterrupted call (the integrator state carries over).
    """
    params = kernel_params(lattice, law)
    validate_method('DOP853', None, rtol, atol)
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f'`duration` must be positive [s]; got {duration}')
    if not (math.isfinite(record_period) and record_period > 0):
        raise ValueError(f'`record_period` must be positive [s]; got {record_period}')
    if int(chunk) < 1:
        raise ValueError(f'`chunk` must be a positive number of record instants; got {chunk}')
    n = lattice.n
    q0 = np.asarray(q0, dtype=float).ravel()
    v0 = np.asarray(v0, dtype=float).ravel()
    if q0.shape != (n,) or v0.shape != (n,):
        raise ValueError(f'`q0` and `v0` must have {n} values; got {q0.size} and {v0.size}')
    if not (np.all(np.isfinite(q0)) and np.all(np.isfinite(v0))):
        raise ValueError('`q0` and `v0` must be finite')
    times = record_times(0.0, float(duration), float(record_period))
    t_bound = float(duration)
    rows = max(1, min(int(chunk), _CHUNK_BYTES // (16 * n)))
    max_steps = max(1, int(max_work) // (2 * n))
    out = np.empty((rows, 2 * n))
    y = np.empty(2 * n)
    f = np.empty(2 * n)
    y_old = np.empty(2 * n)
    K = np.empty((_dop853.N_STAGES_EXTENDED, 2 * n))
    F = np.empty((_dop853.INTERPOLATOR_POWER, 2 * n))
    scalars = np.zeros(8)
    _start(params, 0.0, np.concatenate((q0, v0)), t_bound, rtol, atol, y, f, scalars)
    yield Segment(times[:1], q0[None, :].copy(), v0[None, :].copy(), 0.0, 0.0, 2)
    done = 1
    while done < times.size:
        last = min(done + rows, times.size)
        reached = _advance(
            params,
            _TABLEAU,
            t_bound,
            rtol,
            atol,
            times,
            done,
            last,
            y,
            f,
            y_old,
            K,
            F,
            scalars,
            out,
            done,
            max_steps,
        )
        if scalars[_STATUS] == _TOO_SMALL_STEP:
            raise RuntimeError(
                f'integration failed at t = {scalars[_T]:.6g} s: required step size is less '
                'than spacing between numbers'
            )
        k = reached - done
        yield Segment(  # views of the buffer: valid until the next segment is asked for
            times[done:reached],
            out[:k, :n],
            out[:k, n:],
            float(scalars[_T]),
            abs(float(scalars[_H_PREV])),
            int(scalars[_NFEV]),
        )
        done = reached


def simulate_energy_control_dop853(
    lattice: Lattice,
    law: EnergyLaw | None,
    q0: np.ndarray,
    v0: np.ndarray,
    duration: float,
    rtol: float = 1e-10,
    atol: float = 1e-13,
    record_period: float = 0.01,
    progress: Callable[[float], None] | None = None,
    chunk: int = 2000,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Closed-loop lattice run with the compiled DOP853 (lattice spec §2.5–2.6).

    Integrates ``m_i q_i'' = f_i(q_{i+1} - q_i) - f_{i-1}(q_i - q_{i-1}) + F_C,i`` with
    ``F_C = -α0 (H - H*) C^T C M q'`` (eq. 3.18; ``law=None``: ``F_C = 0``) from
    ``t = 0`` to ``duration``, taking the steps scipy's DOP853 takes (to round-off) and
    sampling its 7th-order dense output every ``record_period``, like
    ``simulate_continuous`` with ``IntegratorConfig('DOP853', rtol=rtol, atol=atol)``.
    The samples come from `iter_energy_control_dop853` (memory: the whole trajectory;
    iterate that for a bounded one).

    Parameters
    ----------
    lattice : Lattice
    law : EnergyLaw or None
        A closed-form energy law of this lattice, or None for the uncontrolled lattice.
    q0, v0 : ndarray, shape (n,)
        Initial displacements [m] and velocities [m/s].
    duration : float
        End time [s], > 0.
    rtol, atol : float
        DOP853 tolerances (thesis: 1e-10, 1e-13).
    record_period : float
        Sampling period [s] of the returned trajectory, > 0.
    progress : callable ``progress(t)``, optional
        Called with the sim time [s] of the last record instant reached after every
        kernel call that reached one.
    chunk : int
        Record instants per compiled call at most.

    Returns
    -------
    t : ndarray, shape (k,)
        Record instants [s]: ``0, P, 2P, ...`` and ``duration``.
    q, v : ndarray, shape (k, n)
        Displacements [m] and velocities [m/s] at ``t``.
    nfev : int
        Right-hand-side evaluations (as scipy counts them).
    """
    segments = []
    for seg in iter_energy_control_dop853(
        lattice, law, q0, v0, duration, rtol, atol, record_period, chunk
    ):
        segments.append(Segment(seg.t, seg.q.copy(), seg.v.copy(), seg.t_now, seg.step, seg.nfev))
        if progress is not None and seg.t.size and len(segments) > 1:
            progress(float(seg.t[-1]))
    return (
        np.concatenate([s.t for s in segments]),
        np.concatenate([s.q for s in segments]),
        np.concatenate([s.v for s in segments]),
        segments[-1].nfev,
    )


@njit(cache=True)
def _energies(params, states, out):
    for k in range(states.shape[0]):
        out[k] = _energy(params, states[k])


def energies(lattice: Lattice, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """H(q, q') [J] of each row of ``q, v`` (shape (k, n)), compiled (eq. 3.3)."""
    states = np.ascontiguousarray(np.hstack((np.atleast_2d(q), np.atleast_2d(v))), dtype=float)
    if states.shape[1] != 2 * lattice.n:
        raise ValueError(f'`q` and `v` must have {lattice.n} columns; got {states.shape}')
    out = np.empty(states.shape[0])
    _energies(kernel_params(lattice, None), states, out)
    return out


def control_forces(lattice: Lattice, law: EnergyLaw, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Closed-form ``F_C = -α0 (H - H*) C^T C M q'`` [N] for each row of ``q, v`` (k, n).

    The force the compiled run applied at the record instants (eq. 3.18), row for row
    what ``law(t, q, v)`` returns.
    """
    kernel_params(lattice, law)  # validates the pair
    q = np.atleast_2d(q)
    v = np.atleast_2d(v)
    gain = -law.alpha0 * (energies(lattice, q, v) - law.h_star)
    force = np.zeros_like(v, dtype=float)
    act = law.actuators
    force[:, act] = gain[:, None] * lattice.masses[act] * v[:, act]
    return force

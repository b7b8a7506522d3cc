"""A compiled DOP853 integrator for any plant with a numba right-hand side.

scipy's DOP853 spends an embedded closed-loop run in per-step Python bookkeeping, not in
the physics. This module compiles the whole step loop around a plant's numba rhs: the same
Dormand–Prince 8(5,3) method as :class:`scipy.integrate.DOP853` (Hairer's coefficients,
read from scipy at import time; the same stage times, error norm, step-size control and
initial-step selection), with the 7th-order dense output at the record instants, exactly
as :func:`ucm_dynamics.integrators.integrate` drives scipy. The two paths take the same
steps up to round-off.

The same kernels serve sample-and-hold runs: `IntervalStepper` integrates one interval
``t0 -> t1``, restarting the method at ``t0`` as ``solve_ivp`` does (what
:func:`ucm_dynamics.integrators.step_interval` calls), with its work buffers allocated once
and a few microseconds of Python per call (`ucm_dynamics.simulate.advance_held`).

A plant supplies two numba functions and gets its own compiled kernels from `build`:

- ``rhs(params, t, y, dydt)``: write ``y' = f(t, y)`` into ``dydt``; ``params`` is any
  tuple of arrays and scalars numba can type;
- ``guard(params, t, y) -> int`` (optional): called on every accepted state; a value
  ``>= 0`` stops the run and is reported by `GuardTrippedError` (e.g. the index of a gyro
  that reached a singularity); ``-1`` means the state is fine.

How the kernels are specialised and cached: numba cannot cache a kernel that receives
the rhs as an argument (the dispatcher's type differs in every process), and a 19 s
compile per process is not acceptable. `build` therefore copies the template functions
below with their own globals (``_plant_rhs``, ``_plant_guard`` and the other kernels)
and compiles the copies with ``cache=True``. The cache entry of a copy is named after
the plant and a digest of this file and the plant's source files, so editing either
recompiles instead of loading a stale kernel (numba itself only checks the file of the
cached function).

References
----------
E. Hairer, S. P. Nørsett, G. Wanner, *Solving Ordinary Differential Equations I:
Nonstiff Problems*, 2nd ed., Springer 1993, §II.4 (initial step), §II.10 (DOP853).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
import hashlib
import importlib.util
import math
from pathlib import Path
import threading
import types
from typing import NamedTuple

import numba
from numba import njit
import numpy as np

from ucm_dynamics.integrators import (
    MAX_INTERVAL_STEPS,
    StepLimitError,
    record_times,
    step_limit_error,
    validate_method,
)
from ucm_dynamics.jit_notice import CompileNotice
from ucm_dynamics.system import Segment


def _scipy_dop853_tableau() -> types.ModuleType:
    """scipy's own DOP853 coefficients module, loaded from its file.

    ``import scipy.integrate._ivp.dop853_coefficients`` would first import the whole
    ``scipy.integrate`` package (scipy.special, optimize, sparse, linalg: about 1.5 s of CPU
    here, a third of an embedded run's start-up) for a file that needs only numpy. Loading
    that file by path gives the very same arrays (`tests/unit/test_start_up.py` compares
    them with the imported module).
    """
    scipy_spec = importlib.util.find_spec('scipy')  # finds the package, imports nothing
    if scipy_spec is None or not scipy_spec.submodule_search_locations:
        raise ImportError('scipy is required for the DOP853 tableau')
    path = Path(scipy_spec.submodule_search_locations[0], 'integrate', '_ivp',
                'dop853_coefficients.py')  # fmt: skip
    spec = importlib.util.spec_from_file_location('ucm_dynamics._scipy_dop853', path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


_dop853 = _scipy_dop853_tableau()
# Hairer's DOP853 tableau, as scipy uses it: 12 stages plus the FSAL stage (row 12) and
# three extra stages (rows 13-15) for the dense output; C holds all 16 stage times.
N_STAGES = _dop853.N_STAGES
N_STAGES_EXTENDED = _dop853.N_STAGES_EXTENDED
INTERPOLATOR_POWER = _dop853.INTERPOLATOR_POWER
_A = np.ascontiguousarray(_dop853.A, dtype=float)
_B = np.ascontiguousarray(_dop853.B, dtype=float)
_C = np.ascontiguousarray(_dop853.C, dtype=float)
_E3 = np.ascontiguousarray(_dop853.E3, dtype=float)
_E5 = np.ascontiguousarray(_dop853.E5, dtype=float)
_D = np.ascontiguousarray(_dop853.D, dtype=float)
TABLEAU = (_A, _B, _C, _E3, _E5, _D)
_N_STAGES = N_STAGES

# scipy.integrate._ivp.rk constants
_SAFETY = 0.9
_MIN_FACTOR = 0.2
_MAX_FACTOR = 10.0
_ERROR_EXPONENT = -1.0 / 8.0  # -1 / (error estimator order 7 + 1)

# kernel status codes
RUNNING, FINISHED, TOO_SMALL_STEP, GUARD_TRIPPED, BAD_STATE, TOO_MANY_STEPS = 0, 1, -1, -2, -3, -4
# slots of the scalar state vector carried between kernel calls
_T, _H_ABS, _T_OLD, _H_PREV, _NFEV, _NSTEPS, _STATUS, _HAS_DENSE, _GUARD = range(9)
N_SCALARS = 9


class GuardTrippedError(RuntimeError):
    """The plant's guard refused an accepted state.

    Attributes
    ----------
    code : int
        What the guard returned (>= 0).
    t : float
        Time of the refused state [s].
    y : ndarray
        The refused state.
    """

    def __init__(self, code: int, t: float, y: np.ndarray):
        self.code, self.t, self.y = int(code), float(t), np.array(y)
        super().__init__(f'the state guard refused the state at t = {t:.9g} s (code {code})')


# ---------------------------------------------------------------------------------------
# helpers that do not call the plant (compiled once, shared by every plant)


@njit(cache=True)
def _rms(x):
    return math.sqrt(np.sum(x * x) / x.size)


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
def no_guard(params, t, y):
    """The default guard: every state is fine."""
    return -1


# ---------------------------------------------------------------------------------------
# templates: copied per plant by `build`, with `_plant_rhs` and `_plant_guard` bound


def _plant_rhs(params, t, y, dydt):  # pragma: no cover - replaced in every copy
    raise NotImplementedError('bound per plant by build()')


def _plant_guard(params, t, y):  # pragma: no cover - replaced in every copy
    raise NotImplementedError('bound per plant by build()')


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
    _plant_rhs(params, t0 + h0, y1, f1)
    d2 = _rms((f1 - f0) / scale) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / 8.0)
    return min(100.0 * h0, h1, interval)


def _try_step(params, tableau, t, y, h, K, y_new, work, err5, err3, rtol, atol):
    """One DOP853 attempt of step ``h`` from ``(t, y)`` with ``K[0] = f(t, y)``.

    Fills ``K[1..12]`` (``K[12] = f(t + h, y_new)``), writes ``y_new`` and returns the
    scaled error norm of scipy's ``DOP853._estimate_error_norm``.
    """
    A, B, C, E3, E5, _ = tableau
    for s in range(1, _N_STAGES):
        _stage_state(K, s, A[s], y, h, work)
        _plant_rhs(params, t + C[s] * h, work, K[s])
    _stage_state(K, _N_STAGES, B, y, h, y_new)
    _plant_rhs(params, t + h, y_new, K[_N_STAGES])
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


def _prepare_dense(params, tableau, t_old, y_old, y, h, K, F, work):
    """Three extra stages and the interpolant coefficients ``F`` (scipy's Dop853 dense)."""
    A, _, C, _, _, D = tableau
    for s in range(_N_STAGES + 1, K.shape[0]):
        _stage_state(K, s, A[s], y_old, h, work)
        _plant_rhs(params, t_old + C[s] * h, work, K[s])
    for r in range(D.shape[0]):
        _combine(K, K.shape[0], D[r], F[3 + r])
    for k in range(y.size):
        dy = y[k] - y_old[k]
        F[0, k] = dy
        F[1, k] = h * K[0, k] - dy
        F[2, k] = 2.0 * dy - h * (K[_N_STAGES, k] + K[0, k])
        for r in range(D.shape[0]):
            F[3 + r, k] *= h


def _start(params, t0, y0, t_bound, rtol, atol, y, f, scalars):
    """Initial derivative and step (scipy's ``RungeKutta.__init__``): 2 rhs evaluations."""
    y[:] = y0
    _plant_rhs(params, t0, y, f)
    scalars[_T] = t0
    scalars[_H_ABS] = _initial_step(params, t0, y, f, t_bound, rtol, atol)
    scalars[_NFEV] = 2.0
    scalars[_NSTEPS] = 0.0
    scalars[_STATUS] = RUNNING
    scalars[_HAS_DENSE] = 0.0
    scalars[_GUARD] = -1.0


def _step(params, tableau, t_bound, rtol, atol, y, f, y_old, K, scalars, work, y_new, err5,
          err3):  # fmt: skip
    """One accepted step from ``(scalars[_T], y)`` with ``f = f(t, y)`` (scipy's
    ``RungeKutta._step_impl`` and ``OdeSolver.step``), the last one clamped to ``t_bound``.

    On success ``y``, ``f`` hold the new state and its derivative, ``y_old`` and
    ``K`` the old state and the stages (for the interpolant), the step ``h`` is in
    ``scalars[_H_PREV]`` and the next step's size in ``scalars[_H_ABS]``; the status is
    ``FINISHED`` once ``t_bound`` is reached. Status ``TOO_SMALL_STEP``: the step size fell
    below scipy's minimum ``10 ulp(t)``; ``GUARD_TRIPPED``: the guard refused the accepted
    state (its code in ``scalars[_GUARD]``, ``y`` the refused state).
    """
    t = scalars[_T]
    min_step = 10.0 * abs(np.nextafter(t, np.inf) - t)
    h_abs = scalars[_H_ABS]
    if h_abs < min_step:
        h_abs = min_step
    rejected = False
    while True:
        if h_abs < min_step:
            scalars[_STATUS] = TOO_SMALL_STEP
            return
        t_new = t + h_abs
        if t_new - t_bound > 0:
            t_new = t_bound
        h = t_new - t
        h_abs = abs(h)
        K[0, :] = f
        error_norm = _try_step(params, tableau, t, y, h, K, y_new, work, err5, err3, rtol, atol)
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
    code = _plant_guard(params, t_new, y)
    if code >= 0:
        scalars[_GUARD] = code
        scalars[_STATUS] = GUARD_TRIPPED
        return
    if t_new - t_bound >= 0:
        scalars[_STATUS] = FINISHED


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
    ``out[first - base:last - base]``, or ``max_steps`` steps were taken (the caller gets
    control back: progress, Ctrl-C, the step size of a stiff run).

    The integrator state (``y``, ``f = f(t, y)``, the stages ``K`` and interpolant
    ``y_old, F`` of the last step, and ``scalars``) carries over between calls, so a run
    cut into chunks takes the same steps as one call. Returns the index of the first
    instant not written: ``last`` on success, less if the step size fell below scipy's
    minimum (status ``TOO_SMALL_STEP``) or the guard refused an accepted state (status
    ``GUARD_TRIPPED``, the guard's code in ``scalars[_GUARD]``, ``y`` the refused state).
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
        finished = scalars[_STATUS] == FINISHED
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
        _step(params, tableau, t_bound, rtol, atol, y, f, y_old, K, scalars, work, y_new,
              err5, err3)  # fmt: skip
        status = scalars[_STATUS]
        if status < RUNNING:  # TOO_SMALL_STEP or GUARD_TRIPPED
            return i
        if scalars[_T] >= times[i] or status == FINISHED:
            # the interpolant only where a record instant falls in the step (3 rhs calls)
            _prepare_dense(
                params, tableau, scalars[_T_OLD], y_old, y, scalars[_H_PREV], K, F, work
            )
            scalars[_NFEV] += 3.0
            scalars[_HAS_DENSE] = 1.0
    return i


def _interval(params, tableau, t0, t1, rtol, atol, y0, K, V, scalars):
    """One restarted run ``t0 -> t1`` (what ``solve_ivp(method='DOP853')`` does without
    ``t_eval`` or dense output): the initial step selection at ``t0``, then accepted steps
    until the last one, clamped, lands on ``t1``. No interpolant, no allocation.

    ``K`` (16, m) holds the stages; ``V`` (7, m) the vectors: row 0 the state (``y0`` on
    entry, the state at ``t1`` on success), then ``f``, ``y_old``, ``work``, ``y_new``,
    ``err5``, ``err3``. Returns the status: ``FINISHED``, ``TOO_SMALL_STEP``,
    ``GUARD_TRIPPED`` or ``BAD_STATE`` (``y0`` not finite); the rhs evaluations (as scipy
    counts them) are in ``scalars[_NFEV]``.
    """
    for k in range(y0.size):
        if not math.isfinite(y0[k]):
            scalars[_STATUS] = BAD_STATE
            return BAD_STATE
    y, f, y_old, work, y_new, err5, err3 = V[0], V[1], V[2], V[3], V[4], V[5], V[6]
    _start(params, t0, y0, t1, rtol, atol, y, f, scalars)
    while scalars[_STATUS] == RUNNING:
        if scalars[_NSTEPS] >= MAX_INTERVAL_STEPS:
            scalars[_STATUS] = TOO_MANY_STEPS
            break
        _step(params, tableau, t1, rtol, atol, y, f, y_old, K, scalars, work, y_new, err5,
              err3)  # fmt: skip
    return scalars[_STATUS]


_TEMPLATES = (_initial_step, _try_step, _prepare_dense, _start, _step, _advance, _interval)


class Kernels(NamedTuple):
    """A plant's compiled DOP853: ``start`` and ``advance`` (a run with record instants)
    and ``interval`` (one restarted interval, `IntervalStepper`); see the templates."""

    name: str
    rhs: Callable
    guard: Callable
    start: Callable
    advance: Callable
    interval: Callable


def _digest(sources: Sequence[str | Path]) -> str:
    """sha256 of this file and the plant's source files (or of their names if unreadable)."""
    hasher = hashlib.sha256()
    for path in (__file__, *sources):
        try:
            hasher.update(Path(path).read_bytes())
        except OSError:
            hasher.update(str(path).encode())
    return hasher.hexdigest()[:16]


def specialise(
    templates: Sequence[Callable], module_globals: dict, bindings: dict, key: str
) -> tuple[dict, dict]:
    """numba copies of `templates` whose globals are `module_globals` with `bindings`
    (the functions they call by name), compiled with ``cache=True`` under the cache name
    ``<key>.<template>`` (module docstring: one cache entry per key).

    Returns ``(namespace, compiled)``: the copies' globals (each copy bound in it under its
    template's name, so the copies call one another) and ``{name: dispatcher}``.
    """
    namespace = dict(module_globals)
    namespace.update(bindings)
    compiled = {}
    for template in templates:
        copy = types.FunctionType(
            template.__code__, namespace, template.__name__, template.__defaults__
        )
        copy.__qualname__ = f'{key}.{template.__name__}'
        copy.__module__ = module_globals['__name__']
        copy.__doc__ = template.__doc__
        # nogil: an embedded run encodes and writes one segment in a thread while the
        # kernel integrates the next (`ucm_bringup.embedded`)
        jitted = njit(cache=True, nogil=True)(copy)
        namespace[template.__name__] = jitted
        compiled[template.__name__] = jitted
    return namespace, compiled


def build(
    rhs: Callable, guard: Callable | None = None, *, name: str, sources: Sequence[str | Path]
) -> Kernels:
    """Compile (or load from numba's cache) DOP853 kernels around a plant's rhs.

    Parameters
    ----------
    rhs : numba dispatcher ``rhs(params, t, y, dydt)``
        The plant's right-hand side (``@njit``; ``cache=True`` recommended).
    guard : numba dispatcher ``guard(params, t, y) -> int``, optional
        Checked on every accepted state (default: none).
    name : str
        Plant name (an identifier), part of the cache key.
    sources : sequence of paths
        The files that define `rhs` and `guard`; their content is part of the cache key.

    Returns
    -------
    Kernels
    """
    if not name.isidentifier():
        raise ValueError(f'`name` must be an identifier; got {name!r}')
    key = f'{name}_{_digest(sources)}'
    bindings = {'_plant_rhs': rhs, '_plant_guard': guard if guard is not None else no_guard}
    namespace, compiled = specialise(_TEMPLATES, globals(), bindings, key)
    # a first run compiles the copies: 28 s of CPU measured for the lattice (empty cache)
    _NOTICES[name] = CompileNotice(f'{name} kernels', 30, compiled['_start'], compiled['_advance'])
    _INTERVAL_NOTICES[name] = CompileNotice(f'{name} interval kernel', 20, compiled['_interval'])
    return Kernels(
        name,
        rhs,
        namespace['_plant_guard'],
        compiled['_start'],
        compiled['_advance'],
        compiled['_interval'],
    )


#: plant name -> the notice said before its kernels' first dispatch (`build`, `iterate`)
_NOTICES: dict[str, CompileNotice] = {}
#: plant name -> the notice said before its interval kernel's first dispatch
_INTERVAL_NOTICES: dict[str, CompileNotice] = {}


def integrate(
    kernels: Kernels,
    params: tuple,
    y0: np.ndarray,
    t_span: tuple[float, float],
    rtol: float,
    atol: float,
    record_period: float | None,
    progress: Callable[[float], None] | None = None,
    chunk: int = 2000,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Integrate ``y' = rhs(params, t, y)`` with the compiled DOP853.

    Takes the steps scipy's DOP853 takes (to round-off) and samples the 7th-order dense
    output at ``record_times(t0, t1, record_period)``, like `integrators.integrate`.

    Parameters
    ----------
    kernels : Kernels
        From `build`.
    params : tuple
        The plant's parameters as its rhs reads them.
    y0 : ndarray, shape (m,)
        Initial state, finite.
    t_span : (float, float)
        Start and end time [s], ``t1 > t0``.
    rtol, atol : float
        DOP853 tolerances.
    record_period : float or None
        Sampling period [s] (None: only the two ends).
    progress : callable ``progress(t)``, optional
        Called with the sim time [s] after every ``chunk`` record instants.
    chunk : int
        Record instants per compiled call (only matters for ``progress``).

    Returns
    -------
    t : ndarray, shape (k,)
        Record instants [s].
    y : ndarray, shape (k, m)
        States at ``t``.
    nfev : int
        Right-hand-side evaluations (as scipy counts them).

    Raises
    ------
    GuardTrippedError
        The guard refused an accepted state.
    RuntimeError
        The step size fell below the spacing of floating-point numbers.
    """
    segments = iterate(kernels, params, y0, t_span, rtol, atol, record_period, chunk)
    times, states, nfev = [], [], 0
    for segment in segments:
        times.append(segment.t)
        states.append(np.hstack((segment.q, segment.v)))
        nfev = segment.nfev
        if progress is not None and segment.t.size and len(times) > 1:
            progress(float(segment.t[-1]))
    return np.concatenate(times), np.concatenate(states), nfev


def integrate_second_order(
    kernels: Kernels,
    params: tuple,
    q0: np.ndarray,
    v0: np.ndarray,
    duration: float,
    rtol: float,
    atol: float,
    record_period: float | None,
    progress: Callable[[float], None] | None = None,
    chunk: int = 2000,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """`integrate` of a mechanical plant whose state is ``y = (q, v)``, from t = 0 to
    `duration` [s]: returns ``(t, q, v, nfev)``, ``q`` and ``v`` of shape (k, n) (copies)."""
    n = q0.size
    times, out, nfev = integrate(
        kernels,
        params,
        np.concatenate((q0, v0)),
        (0.0, float(duration)),
        rtol,
        atol,
        record_period,
        progress,
        chunk,
    )
    return times, out[:, :n].copy(), out[:, n:].copy(), nfev


#: bound of the record buffer of one kernel call [bytes]
CHUNK_BYTES = 32 * 1024 * 1024
#: steps x state size per kernel call: the caller regains control every few 0.1 s
MAX_WORK = 500_000


def iterate(
    kernels: Kernels,
    params: tuple,
    y0: np.ndarray,
    t_span: tuple[float, float],
    rtol: float,
    atol: float,
    record_period: float | None,
    chunk: int = 2000,
    max_work: int = MAX_WORK,
    positions: int | None = None,
) -> Iterator[Segment]:
    """`integrate`, handed out as it goes: memory bounded whatever the duration (one buffer
    of at most `chunk` instants and `CHUNK_BYTES`), and each kernel call returns after at
    most ``max_work / m`` steps, so the consumer regains control every few tenths of a
    second even when the step size collapses. The steps are those of one uninterrupted
    call (the integrator state carries over).

    Each `Segment` holds the states at its record instants split as ``q = y[:, :positions]``
    and ``v = y[:, positions:]`` (default ``positions = m // 2``: a mechanical state
    ``y = (q, v)``), views of the bounded buffer valid until the next segment."""
    validate_method('DOP853', None, rtol, atol)
    t0, t1 = float(t_span[0]), float(t_span[1])
    if not (math.isfinite(t0) and math.isfinite(t1) and t1 > t0):
        raise ValueError(f'`duration` must be positive [s]; got {t1 - t0}')
    if record_period is not None and not (math.isfinite(record_period) and record_period > 0):
        raise ValueError(f'`record_period` must be positive [s]; got {record_period}')
    if int(chunk) < 1:
        raise ValueError(f'`chunk` must be a positive number of record instants; got {chunk}')
    y0 = np.ascontiguousarray(y0, dtype=float).ravel()
    if not np.all(np.isfinite(y0)):
        raise ValueError('`y0` must be finite')
    m = y0.size
    n = m // 2 if positions is None else int(positions)
    times = record_times(t0, t1, None if record_period is None else float(record_period))
    rows = max(1, min(int(chunk), CHUNK_BYTES // (8 * m)))
    max_steps = max(1, int(max_work) // m)
    out = np.empty((rows, m))
    y = np.empty(m)
    f = np.empty(m)
    y_old = np.empty(m)
    K = np.empty((N_STAGES_EXTENDED, m))
    F = np.empty((INTERPOLATOR_POWER, m))
    scalars = np.zeros(N_SCALARS)
    notice = _NOTICES.get(kernels.name)
    if notice is not None and notice.pending:
        notice()
    kernels.start(params, t0, y0, t1, rtol, atol, y, f, scalars)
    first = y0[None, :].copy()
    yield Segment(times[:1], first[:, :n], first[:, n:], t0, 0.0, int(scalars[_NFEV]))
    done = 1
    while done < times.size:
        last = min(done + rows, times.size)
        reached = kernels.advance(
            params, TABLEAU, t1, rtol, atol, times, done, last, y, f, y_old, K, F, scalars,
            out, done, max_steps,
        )  # fmt: skip
        if scalars[_STATUS] == GUARD_TRIPPED:
            raise GuardTrippedError(int(scalars[_GUARD]), scalars[_T], y)
        if scalars[_STATUS] == TOO_SMALL_STEP:
            raise RuntimeError(
                f'integration failed at t = {scalars[_T]:.6g} s: required step size is less '
                'than spacing between numbers'
            )
        k = reached - done
        yield Segment(
            times[done:reached],
            out[:k, :n],
            out[:k, n:],
            float(scalars[_T]),
            abs(float(scalars[_H_PREV])),
            int(scalars[_NFEV]),
            int(scalars[_NSTEPS]),
        )
        done = reached


#: rows of an `IntervalStepper`'s vector buffer: y, f, y_old, work, y_new, err5, err3
_INTERVAL_VECTORS = 7


class IntervalStepper:
    """One restarted interval ``t0 -> t1`` of ``y' = rhs(params, t, y)`` in compiled code.

    What `integrators.step_interval` does with ``solve_ivp(method='DOP853')`` (a
    sample-and-hold interval: the method restarts at ``t0``, where the held input jumps):
    the initial step selection of Hairer §II.4 at ``t0``, scipy's step-size control, the
    last step clamped to ``t1``, no dense output. The two take the same steps up to
    round-off and count the same right-hand-side evaluations.

    Everything but the interval is validated once, here; the work buffers are allocated
    once and reused by every call (no allocation in the kernel), so a call costs the
    kernel plus a few microseconds of dispatch. One stepper serves one thread at a time.
    Deterministic: the same ``(t0, t1, y0)`` (and ``params`` content) give the same bits.

    Parameters
    ----------
    kernels : Kernels
        From `build`.
    params : tuple
        The plant's parameters as its rhs reads them. Arrays in it may be changed in place
        between calls (e.g. a held input), not replaced.
    size : int
        State dimension m.
    rtol, atol : float
        DOP853 tolerances.
    """

    def __init__(self, kernels: Kernels, params: tuple, size: int, rtol: float, atol: float):
        if not isinstance(kernels, Kernels):
            raise ValueError(f'`kernels` must come from build(); got {type(kernels).__name__}')
        if not isinstance(params, tuple):
            raise ValueError(f'`params` must be a tuple; got {type(params).__name__}')
        validate_method('DOP853', None, rtol, atol)
        if int(size) != size or size < 1:
            raise ValueError(f'`size` must be a positive number of states; got {size}')
        size = int(size)
        self.kernels = kernels
        self.params = params
        self.size = size
        self.rtol, self.atol = float(rtol), float(atol)
        self._shape = (size,)
        self._K = np.empty((N_STAGES_EXTENDED, size))
        self._V = np.empty((_INTERVAL_VECTORS, size))
        self._scalars = np.zeros(N_SCALARS)
        self._run = kernels.interval

    def prepare(self) -> None:
        """Load the kernel from numba's cache, or compile it (saying so) now rather than in
        the first call: a node pays this before its first tick."""
        notice = _INTERVAL_NOTICES.get(self.kernels.name)
        if notice is not None and notice.pending:
            notice()
        args = (self.params, TABLEAU, 0.0, 1.0, self.rtol, self.atol, np.zeros(self.size),
                self._K, self._V, self._scalars)  # fmt: skip
        self._run.compile(tuple(numba.typeof(a) for a in args))

    @property
    def steps(self) -> int:
        """Accepted steps of the last call."""
        return int(self._scalars[_NSTEPS])

    def __call__(self, t0: float, t1: float, y0: np.ndarray) -> tuple[np.ndarray, int]:
        """Integrate from ``y(t0) = y0`` to ``t1`` [s]; -> ``(y(t1), nfev)``.

        ``y0``: shape (m,), finite; ``t1 > t0``, both finite. ``y(t1)`` is a new array.

        Raises
        ------
        GuardTrippedError
            The plant's guard refused an accepted state.
        RuntimeError
            The step size fell below the spacing of floating-point numbers.
        """
        t0, t1 = float(t0), float(t1)
        if not (t1 > t0 and math.isfinite(t0) and math.isfinite(t1)):
            raise ValueError(f'`t1` must be finite and after `t0`; got t0 = {t0}, t1 = {t1} [s]')
        y0 = np.ascontiguousarray(y0, dtype=np.float64)
        if y0.shape != self._shape:
            raise ValueError(f'`y0` must have shape {self._shape}; got {y0.shape}')
        scalars = self._scalars
        status = self._run(
            self.params, TABLEAU, t0, t1, self.rtol, self.atol, y0, self._K, self._V, scalars
        )
        if status != FINISHED:
            self._fail(status, t0, t1)
        return self._V[0].copy(), int(scalars[_NFEV])

    def _fail(self, status: int, t0: float, t1: float):
        scalars = self._scalars
        if status == BAD_STATE:
            raise ValueError('`y0` must be finite')
        if status == GUARD_TRIPPED:
            raise GuardTrippedError(int(scalars[_GUARD]), scalars[_T], self._V[0])
        if status == TOO_MANY_STEPS:
            raise step_limit_error(t0, t1, scalars[_T], scalars[_H_ABS])
        raise StepLimitError(
            f'integration failed on [{t0}, {t1}]: Required step size is less than spacing '
            'between numbers.'
        )


class HeldInterval:
    """A mechanical plant's sample-and-hold interval ``held(u, t0, t1, q, v) -> (q1, v1,
    nfev)``: an `IntervalStepper` over ``y = (q, v)`` whose rhs reads the held force from
    the array ``force`` inside ``params`` (written here before every call). The held force
    and the buffers are this object's: one call at a time (a lock).

    Parameters
    ----------
    kernels : Kernels
    params : tuple
        The plant's parameters, ``force`` among them.
    force : ndarray, shape (n,)
        The held force as the rhs reads it.
    rtol, atol : float
        DOP853 tolerances.
    reset : callable, optional
        Called before every interval (e.g. to clear a guard's event record).
    refused : callable ``refused(error) -> Exception or None``, optional
        The plant's error for a failed interval (a tripped guard), or None: the error as is.
    """

    def __init__(self, kernels: Kernels, params: tuple, force: np.ndarray, rtol: float,
                 atol: float, reset: Callable[[], None] | None = None,
                 refused: Callable[[Exception], Exception | None] | None = None):  # fmt: skip
        self.n = force.size
        self._force, self._reset, self._refused = force, reset, refused
        self._lock = threading.Lock()
        self._stepper = IntervalStepper(kernels, params, 2 * self.n, rtol, atol)

    def prepare(self) -> None:
        """Load (or compile) the kernel now, not in the first interval."""
        self._stepper.prepare()

    def __call__(self, u, t0: float, t1: float, q, v) -> tuple[np.ndarray, np.ndarray, int]:
        """``(q(t1), v(t1), nfev)`` from ``q(t0) = q``, ``v(t0) = v`` under the force ``u``."""
        n = self.n
        with self._lock:
            self._force[:] = u
            if self._reset is not None:
                self._reset()
            try:
                y, nfev = self._stepper(t0, t1, np.concatenate((q, v)))
            except RuntimeError as exc:  # GuardTrippedError, or the step size collapsed
                error = None if self._refused is None else self._refused(exc)
                if error is not None:
                    raise error from None
                raise
        return y[:n], y[n:], nfev

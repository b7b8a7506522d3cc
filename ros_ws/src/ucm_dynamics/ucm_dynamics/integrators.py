"""Time integration of second-order systems ``q'' = accel(t, q, v)``.

One facade, :func:`integrate`, over fixed-step methods (Störmer–Verlet, the modified
predictor–corrector Verlet of the beam spec §11 / thesis app. H, classical RK4) and the
adaptive methods of :func:`scipy.integrate.solve_ivp` (DOP853 by default, as the thesis's
``ode113`` runs with ``RelTol = 1e-10``, ``AbsTol = 1e-13``).

:func:`step_interval` advances one sample-and-hold interval. Plant nodes and the in-process
sampled-data simulation both call it, so a lockstep ROS run reproduces the in-process run
bit for bit.

The implicit ``'generalized_alpha'`` method (`ucm_dynamics.generalized_alpha`) needs more than
an acceleration callback: a model with a mass matrix, a force and a banded tangent stiffness
(`ImplicitSystem`). It runs through :func:`integrate_implicit` (or its generator form
:func:`implicit_segments`) and :func:`step_interval_implicit`, which take such a system in
place of ``accel``; `integrate` and `step_interval` refuse it with a message saying so. A
plant's `ucm_dynamics.system.System` gives it (``implicit_system()``), which generic code
asks through :func:`implicit_system`.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
import math

import numpy as np

from ucm_dynamics import generalized_alpha as galpha
from ucm_dynamics.integrator_config import (  # noqa: F401 (the settings, re-exported)
    ADAPTIVE_METHODS,
    FIXED_STEP_METHODS,
    IMPLICIT_METHODS,
    METHODS,
    IntegratorConfig,
    validate_method,
)
from ucm_dynamics.system import Segment

Accel = Callable[[float, np.ndarray, np.ndarray], np.ndarray]
Observer = Callable[[float, np.ndarray, np.ndarray], None]
Progress = Callable[[float], None]


def _scipy_solver(method: str):
    """scipy's OdeSolver class of an adaptive method, imported on first use: importing
    scipy.integrate costs ~0.6-2.5 s, which every node of a run would pay at start-up even
    when it never integrates (the clock, the recorder, the controller)."""
    import scipy.integrate

    return getattr(scipy.integrate, method)


#: the result of a whole run: a `Segment` of every record instant
Trajectory = Segment

#: most steps of one adaptive sample-and-hold interval (scipy's and the compiled one,
#: `ucm_dynamics.compiled_dop853.IntervalStepper`): a held force that drives the plant
#: unstable can shrink the step without end; this bounds a call to seconds
MAX_INTERVAL_STEPS = 100_000


class StepLimitError(RuntimeError, ArithmeticError):
    """An interval's step size collapsed (one-line message; an `ArithmeticError` like the
    plants' instability errors, so that ``ucm run`` stops with it and keeps the recording)."""


def step_limit_error(t0: float, t1: float, t: float, step: float) -> StepLimitError:
    """The error of an interval ``[t0, t1]`` [s] that took `MAX_INTERVAL_STEPS` steps and
    reached ``t`` [s] with step ``step`` [s]."""
    return StepLimitError(
        f'integration failed on [{t0:.6g}, {t1:.6g}] s: {MAX_INTERVAL_STEPS} steps '
        f'reached t = {t:.6g} s (step {step:.3g} s): the held '
        'force drives the plant unstable; use a shorter control period or a smaller gain'
    )


# ---------------------------------------------------------------------------------------
# Fixed-step methods. Each advances (t, q, v, a) by one step and returns the new tuple,
# where `a` is the acceleration at the returned state (re-used by the next Verlet step).


def _verlet_step(accel: Accel, t, q, v, a, dt):
    """Störmer–Verlet, velocity form (beam spec §11): one force evaluation per step.

    Meant for ``a = a(q, t)``, where it is symplectic and second order. The acceleration
    is handed the old velocity; for velocity-dependent forces (feedback control) it drops
    to first order: use ``modified_verlet`` there.
    """
    q_new = q + dt * v + (0.5 * dt * dt) * a
    a_new = accel(t + dt, q_new, v)
    v_new = v + (0.5 * dt) * (a + a_new)
    return t + dt, q_new, v_new, a_new


def _modified_verlet_step(accel: Accel, t, q, v, a, dt):
    """Modified Störmer–Verlet (thesis app. H): predictor ``v* = v + a dt``, then corrector."""
    q_new = q + dt * v + (0.5 * dt * dt) * a
    a_new = accel(t + dt, q_new, v + dt * a)
    v_new = v + (0.5 * dt) * (a + a_new)
    return t + dt, q_new, v_new, a_new


def _rk4_step(accel: Accel, t, q, v, a, dt):
    """Classical 4-stage Runge–Kutta on x = (q, v); ``a`` is the first stage."""
    h2 = 0.5 * dt
    q2, v2 = q + h2 * v, v + h2 * a
    a2 = accel(t + h2, q2, v2)
    q3, v3 = q + h2 * v2, v + h2 * a2
    a3 = accel(t + h2, q3, v3)
    q4, v4 = q + dt * v3, v + dt * a3
    a4 = accel(t + dt, q4, v4)
    q_new = q + (dt / 6.0) * (v + 2.0 * v2 + 2.0 * v3 + v4)
    v_new = v + (dt / 6.0) * (a + 2.0 * a2 + 2.0 * a3 + a4)
    t_new = t + dt
    return t_new, q_new, v_new, accel(t_new, q_new, v_new)


_FIXED_STEPPERS = {
    'verlet': (_verlet_step, 1),
    'modified_verlet': (_modified_verlet_step, 1),
    'rk4': (_rk4_step, 4),
}


def _refuse_implicit(method: str, instead: str) -> None:
    if method in IMPLICIT_METHODS:
        raise ValueError(
            f'`method` {method!r} needs a model with a mass matrix and a tangent stiffness, '
            f'not an acceleration callback: use ucm_dynamics.integrators.{instead}'
        )


def _check_state(q0, v0) -> tuple[np.ndarray, np.ndarray]:
    q0 = np.array(q0, dtype=float).ravel()
    v0 = np.array(v0, dtype=float).ravel()
    if q0.shape != v0.shape:
        raise ValueError(f'`q0` and `v0` must have the same length; got {q0.size} and {v0.size}')
    if not (np.all(np.isfinite(q0)) and np.all(np.isfinite(v0))):
        raise ValueError('`q0` and `v0` must be finite')
    return q0, v0


def _fixed_steps(t0: float, t1: float, dt: float) -> tuple[int, float]:
    """Number of steps and the uniform step that lands exactly on ``t1`` (≤ ``dt``)."""
    steps = max(1, math.ceil((t1 - t0) / dt - 1e-9))
    return steps, (t1 - t0) / steps


def step_interval(
    accel: Accel,
    t0: float,
    t1: float,
    q0: np.ndarray,
    v0: np.ndarray,
    config: IntegratorConfig,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Advance ``(q0, v0)`` from ``t0`` to ``t1`` [s]; returns ``(q1, v1, nfev)``.

    Fixed-step methods take ``ceil((t1 - t0)/dt)`` equal steps ending exactly on ``t1``;
    adaptive methods restart at ``t0`` (as a sample-and-hold plant must: the held control
    jumps at ``t0``). Deterministic: the same inputs give bit-identical outputs.
    """
    _refuse_implicit(config.method, 'step_interval_implicit')
    q0 = np.asarray(q0, dtype=float)
    v0 = np.asarray(v0, dtype=float)
    if config.method in _FIXED_STEPPERS:
        stepper, per_step = _FIXED_STEPPERS[config.method]
        steps, h = _fixed_steps(t0, t1, config.dt)
        t, q, v = t0, q0, v0
        a = accel(t, q, v)
        nfev = 1
        for _ in range(steps):
            t, q, v, a = stepper(accel, t, q, v, a, h)
        return q, v, nfev + per_step * steps
    n = q0.size

    def rhs(t, x):
        return np.concatenate((x[n:], accel(t, x[:n], x[n:])))

    # solve_ivp's loop without its list of every step, and at most MAX_INTERVAL_STEPS
    solver = _scipy_solver(config.method)(
        rhs, float(t0), np.concatenate((q0, v0)), float(t1), rtol=config.rtol, atol=config.atol
    )
    steps = 0
    while solver.status == 'running':
        if steps >= MAX_INTERVAL_STEPS:
            raise step_limit_error(t0, t1, solver.t, solver.step_size)
        message = solver.step()
        steps += 1
    if solver.status == 'failed':
        raise RuntimeError(f'integration failed on [{t0}, {t1}]: {message}')
    x1 = solver.y
    return x1[:n].copy(), x1[n:].copy(), int(solver.nfev)


def record_times(t0: float, t1: float, record_period: float | None) -> np.ndarray:
    """Record instants ``t0, t0 + P, ...`` and ``t1`` [s] (only the two ends without P)."""
    if record_period is None:
        return np.array([t0, t1])
    count = math.floor((t1 - t0) / record_period + 1e-9)
    times = t0 + record_period * np.arange(count + 1)
    if t1 - times[-1] > 1e-9 * record_period:
        times = np.append(times, t1)
    return times


def integrate(
    accel: Accel,
    t_span: tuple[float, float],
    q0: np.ndarray,
    v0: np.ndarray,
    *,
    method: str = 'DOP853',
    dt: float | None = None,
    rtol: float = 1e-10,
    atol: float = 1e-13,
    record_period: float | None = None,
    observer: Observer | None = None,
    progress: Progress | None = None,
    on_step: Callable[[float, float], None] | None = None,
    store: bool = True,
) -> Trajectory:
    """Integrate ``q'' = accel(t, q, v)`` over ``t_span``.

    Parameters
    ----------
    accel : callable ``accel(t, q, v) -> ndarray, shape (n,)``
        Acceleration [m/s² or rad/s²]; must not modify its arguments.
    t_span : (float, float)
        Start and end time [s], ``t1 > t0``.
    q0, v0 : ndarray, shape (n,)
        Initial coordinates and velocities.
    method : str
        ``'verlet'``, ``'modified_verlet'``, ``'rk4'`` (fixed step ``dt``) or a
        :func:`scipy.integrate.solve_ivp` method (``'DOP853'`` default).
    dt : float, optional
        Fixed step [s]; required by the fixed-step methods.
    rtol, atol : float
        Tolerances of the adaptive methods.
    record_period : float, optional
        Sampling period [s] of the returned trajectory (default: only the two ends).
        Fixed-step methods sample at the step nearest each instant's grid (the step is
        shortened so that every record instant is a step boundary); adaptive methods
        evaluate their dense output.
    observer : callable ``observer(t, q, v)``, optional
        Called at every record instant, in order.
    progress : callable ``progress(t)``, optional
        Called at every record instant with the current time (for progress bars).
    on_step : callable ``on_step(t, h)``, optional
        Adaptive methods: called after every segment (`segments`: at most `SEGMENT_STEPS`
        accepted steps) with the time reached and the last step size [s] (a stiff run shows
        as h collapsing; ``ucm run`` reports it).
    store : bool
        Keep the samples in the returned `Trajectory` (False: ``q``, ``v`` are empty and
        memory does not grow with the run; the observer gets every sample).

    Returns
    -------
    Trajectory
    """
    parts = segments(accel, t_span, q0, v0, method=method, dt=dt, rtol=rtol, atol=atol,
                     record_period=record_period)  # fmt: skip
    kept, last = [], None
    for last in parts:
        if store:
            kept.append(last)
        for t, q, v in zip(last.t, last.q, last.v, strict=True):
            if observer is not None:
                observer(t, q, v)
            if progress is not None:
                progress(t)
        if on_step is not None and last.step:
            on_step(last.t_now, last.step)
    n = last.q.shape[1]
    times = record_times(float(t_span[0]), float(t_span[1]), record_period)
    qs = np.concatenate([p.q for p in kept]) if store else np.empty((0, n))
    vs = np.concatenate([p.v for p in kept]) if store else np.empty((0, n))
    return Segment(times, qs, vs, last.t_now, last.step, last.nfev, last.nsteps)


#: a generic run's segment holds at most this many record instants, and is handed out after
#: at most `SEGMENT_STEPS` adaptive steps (a stiff run's progress shows between them)
SEGMENT_INSTANTS = 2000
SEGMENT_STEPS = 200


def segments(
    accel: Accel,
    t_span: tuple[float, float],
    q0: np.ndarray,
    v0: np.ndarray,
    *,
    method: str = 'DOP853',
    dt: float | None = None,
    rtol: float = 1e-10,
    atol: float = 1e-13,
    record_period: float | None = None,
) -> Iterator[Segment]:
    """`integrate` as a generator of `Segment` s (bounded memory; a caller can show
    progress or stop between them): the same steps and samples, the first segment holding
    the start. An adaptive method's segment ends after `SEGMENT_STEPS` steps with ``step``
    its last step size; a fixed-step one's has ``step = 0``."""
    t0, t1 = (float(t_span[0]), float(t_span[1]))
    if not (math.isfinite(t0) and math.isfinite(t1) and t1 > t0):
        raise ValueError(f'`t_span` must be finite with t1 > t0; got {t_span}')
    if record_period is not None and not (math.isfinite(record_period) and record_period > 0):
        raise ValueError(f'`record_period` must be positive [s]; got {record_period}')
    validate_method(method, dt, rtol, atol)
    _refuse_implicit(method, 'integrate_implicit')
    q0, v0 = _check_state(q0, v0)
    times = record_times(t0, t1, record_period)
    n = q0.size
    yield Segment(times[:1], q0[None, :].copy(), v0[None, :].copy(), t0, 0.0, 0, 0)

    if method in _FIXED_STEPPERS:
        stepper, per_step = _FIXED_STEPPERS[method]
        t, q, v = t0, q0, v0
        a = accel(t, q, v)
        nfev, nsteps, i = 1, 0, 1
        while i < times.size:
            chunk = times[i : i + SEGMENT_INSTANTS]
            qs, vs = np.empty((chunk.size, n)), np.empty((chunk.size, n))
            for j in range(chunk.size):
                steps, h = _fixed_steps(times[i + j - 1], times[i + j], dt)
                for _ in range(steps):
                    t, q, v, a = stepper(accel, t, q, v, a, h)
                t = times[i + j]  # keep the clock on the grid (no drift from summing h)
                nfev += per_step * steps
                nsteps += steps
                qs[j], vs[j] = q, v
            i += chunk.size
            yield Segment(chunk, qs, vs, t, 0.0, nfev, nsteps)
        return

    def rhs(t, x):
        return np.concatenate((x[n:], accel(t, x[:n], x[n:])))

    # Drive scipy's OdeSolver step by step (what solve_ivp does inside), handing out the
    # samples as the integration goes on.
    solver = _scipy_solver(method)(
        rhs, t0, np.concatenate((q0, v0)), t1, rtol=rtol, atol=atol, vectorized=False
    )
    i, nsteps = 1, 0
    reached, qs, vs, taken = [], [], [], 0
    while i < times.size:
        message = solver.step()
        if solver.status == 'failed':
            raise RuntimeError(f'integration failed at t = {solver.t:.6g} s: {message}')
        nsteps += 1
        taken += 1
        if solver.t >= times[i] or solver.status == 'finished':
            dense = solver.dense_output()
            while i < times.size and (times[i] <= solver.t or solver.status == 'finished'):
                x = solver.y if times[i] == solver.t else dense(times[i])
                reached.append(times[i])
                qs.append(x[:n])
                vs.append(x[n:])
                i += 1
        if taken >= SEGMENT_STEPS or len(reached) >= SEGMENT_INSTANTS or i == times.size:
            k = len(reached)
            yield Segment(
                np.array(reached),
                np.array(qs).reshape(k, n),
                np.array(vs).reshape(k, n),
                float(solver.t),
                abs(solver.step_size or 0.0),
                int(solver.nfev),
                nsteps,
            )
            reached, qs, vs, taken = [], [], [], 0


# ---------------------------------------------------------------------------------------
# Implicit integration (generalized-alpha) of an ImplicitSystem.


def implicit_system(model) -> galpha.ImplicitSystem:
    """The `ImplicitSystem` of ``model`` (its `System.implicit_system`); ValueError naming
    ``integrator.method`` when it has none."""
    from ucm_dynamics.system import System

    system = model.implicit_system() if isinstance(model, System) else None
    if system is None:
        raise ValueError(
            f"`integrator.method` 'generalized_alpha' needs a model with a banded mass and "
            f'tangent stiffness; {type(model).__name__} has none (use verlet, rk4 or DOP853)'
        )
    return system


def implicit_segments(
    system: galpha.ImplicitSystem,
    t_span: tuple[float, float],
    q0: np.ndarray,
    v0: np.ndarray,
    *,
    dt: float,
    rho_inf: float = galpha.DEFAULT_RHO_INF,
    newton_tol: float = galpha.DEFAULT_NEWTON_TOL,
    u: np.ndarray | None = None,
    law: galpha.Law | None = None,
    law_linearisation: galpha.Linearisation | None = None,
    law_from_force: galpha.ForceLaw | None = None,
    record_period: float | None = None,
    cache: galpha.NewtonCache | None = None,
    max_iterations: int = galpha.MAX_ITERATIONS,
    samples_per_segment: int = 20,
):
    """`integrate_implicit` as a generator of `Segment` s (bounded memory; a caller can
    show progress or stop between segments), each with the Newton work so far in
    ``stats`` (`generalized_alpha.NewtonStats`). Same arguments, same bits. A `NewtonError`
    comes after the segment of the instants reached before it."""
    t0, t1 = (float(t_span[0]), float(t_span[1]))
    if not (math.isfinite(t0) and math.isfinite(t1) and t1 > t0):
        raise ValueError(f'`t_span` must be finite with t1 > t0; got {t_span}')
    if record_period is not None and not (math.isfinite(record_period) and record_period > 0):
        raise ValueError(f'`record_period` must be positive [s]; got {record_period}')
    validate_method(
        'generalized_alpha',
        dt,
        1e-10,
        1e-13,
        rho_inf=rho_inf,
        newton_tol=newton_tol,
        max_iterations=max_iterations,
    )
    q0, v0 = _check_state(q0, v0)
    stepper = galpha.GeneralizedAlpha(
        system,
        rho_inf,
        newton_tol,
        u=u,
        law=law,
        law_linearisation=law_linearisation,
        law_from_force=law_from_force,
        cache=cache,
        max_iterations=int(max_iterations),
    )
    times = record_times(t0, t1, record_period)
    state = stepper.start(t0, q0, v0)
    nsteps, h, i = 0, 0.0, 0
    while i < times.size:
        chunk = times[i : i + samples_per_segment]
        qs = np.empty((chunk.size, q0.size))
        vs = np.empty((chunk.size, q0.size))
        for j in range(chunk.size):
            if i + j > 0:
                steps, h = _fixed_steps(times[i + j - 1], times[i + j], dt)
                try:
                    state = stepper.advance(state, h, steps, nsteps)
                    nsteps += steps
                except galpha.NewtonError:
                    if j:  # hand out the instants reached, then stop
                        stats = stepper.stats
                        yield Segment(chunk[:j], qs[:j], vs[:j], state.t, h,
                                      stats.force_evaluations, stats.steps, stats)  # fmt: skip
                    raise
                state.t = times[i + j]  # keep the clock on the grid (no drift from summing h)
            qs[j], vs[j] = state.q, state.v
        i += chunk.size
        stats = stepper.stats
        yield Segment(chunk, qs, vs, state.t, h, stats.force_evaluations, stats.steps, stats)


def integrate_implicit(
    system: galpha.ImplicitSystem,
    t_span: tuple[float, float],
    q0: np.ndarray,
    v0: np.ndarray,
    *,
    dt: float,
    rho_inf: float = galpha.DEFAULT_RHO_INF,
    newton_tol: float = galpha.DEFAULT_NEWTON_TOL,
    u: np.ndarray | None = None,
    law: galpha.Law | None = None,
    law_linearisation: galpha.Linearisation | None = None,
    law_from_force: galpha.ForceLaw | None = None,
    record_period: float | None = None,
    observer: Observer | None = None,
    progress: Progress | None = None,
    cache: galpha.NewtonCache | None = None,
    max_iterations: int = galpha.MAX_ITERATIONS,
) -> Segment:
    """Integrate M q̈ = Q(t, q, v) + u over ``t_span`` with generalized-alpha.

    The method, its Newton iteration and the error it raises are described in
    `ucm_dynamics.generalized_alpha`. Steps and record instants are handled as for the
    fixed-step methods of `integrate` (equal steps <= ``dt`` ending on every record instant).

    Parameters
    ----------
    system : ImplicitSystem
        E.g. ``ucm_dynamics.beam.implicit.BeamSystem.of(model)``.
    t_span, q0, v0, record_period, observer, progress
        As for `integrate`.
    dt : float
        Step [s].
    rho_inf : float in [0, 1]
        High-frequency spectral radius (default 0.9; 1 is the trapezoidal rule).
    newton_tol : float
        A step is accepted when its last Newton correction has ‖Δq‖∞ <= newton_tol.
    u : ndarray, optional
        Held generalised force (added to Q over the whole span).
    law : callable ``law(t, q, v) -> u``, optional
        Control law, evaluated at the new state inside every residual.
    law_linearisation : callable ``(t, q, v, K) -> (U, Vq, Vv)``, optional
        Low-rank ∂u/∂q ≈ U Vqᵀ, ∂u/∂v ≈ U Vvᵀ for the iteration matrix, given the plant's
        refreshed tangent band K (default: the law's Jacobian is ignored there). A stiff
        law needs it: the Ex. 3 tip-circle UK law does not converge without it.
    law_from_force : callable ``(t, q, v, Q) -> u``, optional
        The law given the force Q(t, q, v) just evaluated (saves a force per residual).
    cache : NewtonCache, optional
        Reuse (and update) a factorisation across calls.
    max_iterations : int
        Newton corrections allowed per step.

    Raises
    ------
    NewtonError
        A step did not converge (one line with t, step, dt, correction, residual, advice).
    """
    segments = implicit_segments(
        system,
        t_span,
        q0,
        v0,
        dt=dt,
        rho_inf=rho_inf,
        newton_tol=newton_tol,
        u=u,
        law=law,
        law_linearisation=law_linearisation,
        law_from_force=law_from_force,
        record_period=record_period,
        cache=cache,
        max_iterations=max_iterations,
    )
    parts = []
    for segment in segments:
        parts.append(segment)
        for t, q, v in zip(segment.t, segment.q, segment.v, strict=True):
            if observer is not None:
                observer(t, q, v)
            if progress is not None:
                progress(t)
    last = parts[-1]
    times = np.concatenate([p.t for p in parts])
    qs = np.concatenate([p.q for p in parts])
    vs = np.concatenate([p.v for p in parts])
    return Segment(times, qs, vs, last.t_now, last.step, last.nfev, last.nsteps, last.stats)


def step_interval_implicit(
    system: galpha.ImplicitSystem,
    t0: float,
    t1: float,
    q0: np.ndarray,
    v0: np.ndarray,
    config: IntegratorConfig,
    *,
    u: np.ndarray | None = None,
    law: galpha.Law | None = None,
    law_linearisation: galpha.Linearisation | None = None,
    cache: galpha.NewtonCache | None = None,
) -> tuple[np.ndarray, np.ndarray, int]:
    """`step_interval` for ``config.method == 'generalized_alpha'``: ``(q1, v1, nfev)``.

    Takes ``ceil((t1 − t0)/dt)`` equal steps ending exactly on ``t1``, restarting the
    method at ``t0`` (a_0 = q̈(t0), as a sample-and-hold interval must: the held force ``u``
    jumps there). Without ``cache`` every call factorises afresh and is deterministic on its
    own; with one, the factor is carried over calls (deterministic for the same sequence).
    """
    if config.method not in IMPLICIT_METHODS:
        raise ValueError(
            f'`method` must be one of {", ".join(IMPLICIT_METHODS)} for '
            f'step_interval_implicit; got {config.method!r} (use step_interval)'
        )
    q0 = np.asarray(q0, dtype=float)
    v0 = np.asarray(v0, dtype=float)
    stepper = galpha.GeneralizedAlpha(
        system,
        config.rho_inf,
        config.newton_tol,
        u=u,
        law=law,
        law_linearisation=law_linearisation,
        cache=cache,
        max_iterations=int(config.max_iterations),
    )
    steps, h = _fixed_steps(t0, t1, config.dt)
    state = stepper.start(t0, q0, v0)
    state = stepper.advance(state, h, steps)
    return state.q, state.v, stepper.stats.force_evaluations

"""Closed-loop simulation of a scenario in one process (the ``embedded`` mode).

Two timings of the same law ``u = law(t, q, v)``:

- continuous: the law is evaluated inside the integrator at every right-hand-side call
  (the thesis's control, exact to the integrator tolerance);
- sample-and-hold with period P: at tick ``t_k = k P`` the law is evaluated once and the
  force held over ``[t_k, t_{k+1})``. A lockstep ROS run does exactly this, with the plant
  node calling :func:`advance_held` and the clock using :func:`tick_time`, so the two
  agree bit for bit.

A held interval with DOP853 runs in compiled code when the model (a
`ucm_dynamics.system.System`) has a ``held_stepper``: scipy's steps to round-off, without
solve_ivp's per-call Python (a 202-state plant: ~1-4 ms -> ~0.1 ms per interval).
Otherwise, and for the other methods, scipy or the fixed-step integrators run it.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
import os

import numpy as np

from ucm_dynamics.integrators import (
    IMPLICIT_METHODS,
    IntegratorConfig,
    implicit_system,
    integrate,
    step_interval,
    step_interval_implicit,
)
from ucm_dynamics.system import HeldStepper, Segment, System
from ucm_dynamics.ticks import period_ns, tick_time

__all__ = [
    'advance_held',
    'held_stepper',
    'period_ns',
    'prepare_held',
    'simulate_continuous',
    'simulate_sampled',
    'tick_time',
]

#: called at every record instant with (t, q, v, u): u is the control force applied at t.
#: A recorder with a ``block(t, q, v)`` attribute gets a compiled run's samples a segment at
#: a time instead (``t`` (k,), ``q, v`` (k, n); the law's force is its to evaluate).
Recorder = Callable[[float, np.ndarray, np.ndarray, np.ndarray], None]


def held_accel(model, u: np.ndarray):
    """Acceleration of the plant with the control force ``u`` held constant."""

    def accel(t, q, v):
        return model.accel(t, q, v, u)

    return accel


#: (id(model), config) -> (model, stepper or None): one stepper per plant and integrator
_HELD_CACHE: dict[tuple[int, IntegratorConfig], tuple[object, HeldStepper | None]] = {}
_HELD_CACHE_SIZE = 8
_last_held: tuple = (None, None, None)  # (model, config, stepper) of the last call


#: environment variable: ``scipy`` makes `advance_held` take the generic path for every
#: model (an A/B switch for benchmarks; every process of a run must see the same value)
HELD_PATH_VARIABLE = 'UCM_HELD_PATH'


def held_stepper(model, config: IntegratorConfig) -> HeldStepper | None:
    """The compiled interval of ``model`` under ``config`` (`System.held_stepper`; None:
    the generic path), built once per model and configuration and reused (its buffers
    too)."""
    global _last_held
    last = _last_held  # one tuple, replaced whole: consistent whichever thread wrote it
    if model is last[0] and config is last[1]:
        return last[2]
    stepper = None
    if config.method == 'DOP853' and os.environ.get(HELD_PATH_VARIABLE) != 'scipy':
        key = (id(model), config)
        cached = _HELD_CACHE.get(key)
        if cached is not None and cached[0] is model:
            stepper = cached[1]
        else:
            if isinstance(model, System):
                stepper = model.held_stepper(config)
            if len(_HELD_CACHE) >= _HELD_CACHE_SIZE:
                _HELD_CACHE.pop(next(iter(_HELD_CACHE)))
            _HELD_CACHE[key] = (model, stepper)
    _last_held = (model, config, stepper)
    return stepper


def prepare_held(model, config: IntegratorConfig) -> bool:
    """Pay now what the first `advance_held` would: build the compiled interval of
    ``model`` and load its kernel from numba's cache, or compile it (one line on stderr
    says so). A plant node calls this before its first tick, so that no watchdog sees the
    compile. True if `advance_held` will use a compiled interval."""
    stepper = held_stepper(model, config)
    if stepper is None:
        return False
    stepper.prepare()
    return True


def advance_held(model, u, t0, t1, q, v, config: IntegratorConfig):
    """One sample-and-hold interval ``[t0, t1]`` [s] with force ``u`` [N]; -> (q1, v1, nfev).

    The method restarts at ``t0`` (the held force jumps there), so every interval is
    deterministic on its own. DOP853 runs the plant's compiled interval when it has one
    (`System.held_stepper`: scipy's steps to round-off, the same nfev), scipy's otherwise
    (`integrators.step_interval`). An implicit method integrates the model's
    `integrators.implicit_system` (a fresh Newton factor per interval)."""
    if config.method in IMPLICIT_METHODS:
        system = implicit_system(model)
        return step_interval_implicit(system, t0, t1, q, v, config, u=np.asarray(u, float))
    stepper = held_stepper(model, config)
    if stepper is not None and t1 > t0:  # an empty or backward span: as scipy treats it
        return stepper(u, t0, t1, q, v)
    return step_interval(held_accel(model, u), t0, t1, q, v, config)


@dataclass(frozen=True)
class RunStats:
    nfev: int
    ticks: int


def simulate_continuous(
    model,
    law,
    q0: np.ndarray,
    v0: np.ndarray,
    duration: float,
    config: IntegratorConfig,
    record_period: float,
    recorder: Recorder | None = None,
    progress: Callable[[float], None] | None = None,
    fast: Callable[[], Iterator[Segment] | None] | None = None,
    on_step: Callable[[float, float], None] | None = None,
) -> RunStats:
    """Integrate with the law inside the right-hand side; record every ``record_period``.

    ``fast``, if given, is tried first: ``fast()`` returns the samples at the record
    instants of a plant's compiled run (`System.continuous_run`: `Segment` s as the run
    goes), or None when it does not cover this model, law or integrator; then the generic
    path runs (scipy's solver stepped here, samples kept only by the recorder).
    ``on_step(t, h)`` gets the time reached and the last step size [s] after every step
    (generic path) or segment (compiled path); a segment with a ``note`` (one line on the
    integrator's work so far) calls ``on_step(t, h, note)``. A
    recorder with a ``block`` attribute (`Recorder`) gets the compiled path's samples a
    segment at a time (``progress`` then hears of the segment's last instant).
    """
    samples = fast() if fast is not None else None
    if samples is not None:
        nfev = 0
        block = getattr(recorder, 'block', None)
        for seg in samples:
            if block is not None:
                block(seg.t, seg.q, seg.v)
                if progress is not None and len(seg.t):
                    progress(seg.t[-1])
            else:
                for t, q, v in zip(seg.t, seg.q, seg.v, strict=True):
                    if recorder is not None:
                        recorder(t, q, v, law(t, q, v))
                    if progress is not None:
                        progress(t)
            if on_step is not None and seg.step:
                note = seg.note  # e.g. the Newton work of an implicit run
                on_step(seg.t_now, seg.step, *((note,) if note else ()))
            nfev = seg.nfev
        return RunStats(nfev, 0)

    closed_loop = getattr(law, 'closed_loop_accel', None)  # a law may fuse model and force

    def accel(t, q, v):
        if closed_loop is not None:
            return closed_loop(t, q, v)
        return model.accel(t, q, v, law(t, q, v))

    def observe(t, q, v):
        if recorder is not None:
            recorder(t, q, v, law(t, q, v))

    traj = integrate(
        accel,
        (0.0, duration),
        q0,
        v0,
        method=config.method,
        dt=config.dt,
        rtol=config.rtol,
        atol=config.atol,
        record_period=record_period,
        observer=observe,
        progress=progress,
        on_step=on_step,
        store=False,
    )
    return RunStats(traj.nfev, 0)


def simulate_sampled(
    model,
    law,
    q0: np.ndarray,
    v0: np.ndarray,
    duration: float,
    control_period: float,
    config: IntegratorConfig,
    record_period: float | None = None,
    recorder: Recorder | None = None,
    progress: Callable[[float], None] | None = None,
) -> RunStats:
    """Sample-and-hold closed loop; records at ticks that are multiples of ``record_period``.

    At tick k the recorder receives ``(t_k, q_k, v_k, u_{k-1})``: the force applied over
    the interval that ends at ``t_k`` (as the plant's state message carries it; zero at
    k = 0). The tick count is ``round(duration / control_period)``.
    """
    p_ns = period_ns(control_period)
    if p_ns <= 0:
        raise ValueError(f'`control_period` must be at least 1 ns; got {control_period}')
    ticks = round(duration * 1e9 / p_ns)
    every = 1 if record_period is None else max(1, round(record_period * 1e9 / p_ns))
    q, v = np.array(q0, dtype=float), np.array(v0, dtype=float)
    applied = np.zeros_like(q)
    nfev = 0
    prepare_held(model, config)
    for k in range(ticks + 1):
        t = tick_time(k, p_ns)
        if recorder is not None and (k % every == 0 or k == ticks):
            recorder(t, q, v, applied)
        if progress is not None and k % every == 0:
            progress(t)
        if k == ticks:
            break
        u = np.asarray(law(t, q, v), dtype=float)
        q, v, used = advance_held(model, u, t, tick_time(k + 1, p_ns), q, v, config)
        nfev += used
        applied = u
    return RunStats(nfev, ticks)


def simulate_scenario(
    scenario,
    duration: float | None = None,
    control_period: float | None = None,
    recorder: Recorder | None = None,
    progress: Callable[[float], None] | None = None,
    on_step: Callable[[float, float], None] | None = None,
) -> RunStats:
    """Run a `Scenario` in-process: continuous (its system's compiled run if it has one)
    or, with a control period [s], sample-and-hold. Defaults come from the scenario. The
    system's ``run_check`` (if any) checks every recorded sample first. ``on_step(t, h)``:
    the integrator's progress and step size (continuous runs)."""
    duration = scenario.duration if duration is None else duration
    model = scenario.model
    check = model.run_check(scenario.integrator, scenario.record_period, scenario.control_period)
    if check is not None:
        record = recorder

        def recorder(t, q, v, u):
            check(t, q, v)
            if record is not None:
                record(t, q, v, u)

        record_block = getattr(record, 'block', None)
        if record_block is not None:

            def checked_block(t, q, v):
                for i in range(len(t)):
                    try:
                        check(t[i], q[i], v[i])
                    except Exception:
                        record_block(t[:i], q[:i], v[:i])  # what was good, then the error
                        raise
                record_block(t, q, v)

            recorder.block = checked_block

    if control_period is None:
        control_period = scenario.control_period
    args = (model, scenario.law, scenario.q0, scenario.v0, duration)
    if control_period is not None:
        return simulate_sampled(
            *args, control_period, scenario.integrator, scenario.record_period, recorder, progress
        )

    def fast_run():
        return model.continuous_run(
            scenario.law, scenario.q0, scenario.v0, duration, scenario.integrator,
            scenario.record_period,
        )  # fmt: skip

    return simulate_continuous(
        *args, scenario.integrator, scenario.record_period, recorder, progress, fast_run, on_step
    )

"""Closed-loop simulation of a scenario in one process (the ``embedded`` mode).

Two timings of the same law ``u = law(t, q, v)``:

- continuous: the law is evaluated inside the integrator at every right-hand-side call
  (the thesis's control, exact to the integrator tolerance);
- sample-and-hold with period P: at tick ``t_k = k P`` the law is evaluated once and the
  force held over ``[t_k, t_{k+1})``. A lockstep ROS run does exactly this, with the plant
  node calling :func:`advance_held` and the clock using :func:`tick_time`, so the two
  agree bit for bit.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
import math

import numpy as np

from ucm_dynamics.integrators import IntegratorConfig, integrate, step_interval

#: called at every record instant with (t, q, v, u): u is the control force applied at t
Recorder = Callable[[float, np.ndarray, np.ndarray, np.ndarray], None]


def period_ns(period: float) -> int:
    """A period [s] as integer nanoseconds (the sim clock's unit)."""
    return round(period * 1e9)


def tick_time(k: int, period_in_ns: int) -> float:
    """Sim time [s] of tick k; the one definition both the clock and embedded runs use."""
    return (k * period_in_ns) * 1e-9


def held_accel(model, u: np.ndarray):
    """Acceleration of the plant with the control force ``u`` held constant."""

    def accel(t, q, v):
        return model.accel(t, q, v, u)

    return accel


def advance_held(model, u, t0, t1, q, v, config: IntegratorConfig):
    """One sample-and-hold interval ``[t0, t1]`` [s] with force ``u`` [N]; -> (q1, v1, nfev)."""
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
    compiled: bool = True,
) -> RunStats:
    """Integrate with the law inside the right-hand side; record every ``record_period``.

    With ``compiled`` (default), a lattice under the closed-form energy law (or none) with
    DOP853 runs on the compiled integrator of `ucm_dynamics.lattice.compiled`, which takes
    scipy's DOP853 steps to round-off about 13x faster; ``compiled=False`` forces the scipy
    path (tests compare the two).
    """
    if compiled and config.method == 'DOP853':
        fast = _compiled_run(model, law, q0, v0, duration, config, record_period)
        if fast is not None:
            times, qs, vs, nfev = fast
            # the integration takes well under a second; handing the samples on (to an
            # MCAP writer) is what takes time, so that is what progress reports
            for t, q, v in zip(times, qs, vs, strict=True):
                if recorder is not None:
                    recorder(t, q, v, law(t, q, v))
                if progress is not None:
                    progress(t)
            return RunStats(nfev, 0)

    def accel(t, q, v):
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
    )
    return RunStats(traj.nfev, 0)


def _compiled_run(model, law, q0, v0, duration, config, record_period):
    """The compiled DOP853 lattice run, or None when it does not cover this model/law."""
    from ucm_dynamics.lattice import Lattice, compiled

    kernel_law = None if getattr(law, 'is_zero', False) else law
    if not isinstance(model, Lattice) or not compiled.supports(kernel_law):
        return None
    return compiled.simulate_energy_control_dop853(
        model, kernel_law, q0, v0, duration, config.rtol, config.atol, record_period
    )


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


def check_duration(duration: float) -> None:
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f'`run.duration` must be positive [s]; got {duration}')

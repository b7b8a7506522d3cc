"""Closed-loop simulation of a scenario in one process (the ``embedded`` mode).

Two timings of the same law ``u = law(t, q, v)``:

- continuous: the law is evaluated inside the integrator at every right-hand-side call
  (the thesis's control, exact to the integrator tolerance);
- sample-and-hold with period P: at tick ``t_k = k P`` the law is evaluated once and the
  force held over ``[t_k, t_{k+1})``. A lockstep ROS run does exactly this, with the plant
  node calling the same `ucm_dynamics.solvers.Solver.advance_to` and the clock using
  :func:`tick_time`, so the two agree bit for bit.

Both drive a `ucm_dynamics.solvers.Solver` (what integrates, compiled or not, is its
business).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ucm_dynamics.integrators import IntegratorConfig
from ucm_dynamics.solvers import (
    HELD_PATH_VARIABLE,
    Solver,
    advance_held,
    held_accel,
    held_stepper,
    prepare_held,
)
from ucm_dynamics.ticks import period_ns, tick_time

__all__ = [
    'HELD_PATH_VARIABLE',
    'Recorder',
    'advance_held',
    'as_recorder',
    'held_accel',
    'held_stepper',
    'period_ns',
    'prepare_held',
    'simulate_continuous',
    'simulate_sampled',
    'tick_time',
]


@dataclass(frozen=True)
class Recorder:
    """Where a run's samples go.

    ``sample(t, q, v, u)`` at every record instant (``u`` the control force applied at t);
    ``block(t, q, v)``, if given, gets a continuous run's samples a segment at a time
    instead (``t`` (k,), ``q, v`` (k, n); the law's force is its to evaluate). A plain
    function is a recorder of samples (`as_recorder`).
    """

    sample: Callable[[float, np.ndarray, np.ndarray, np.ndarray], None]
    block: Callable[[np.ndarray, np.ndarray, np.ndarray], None] | None = None

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray, u: np.ndarray) -> None:
        self.sample(t, q, v, u)


def as_recorder(recorder) -> Recorder | None:
    """``recorder`` as a `Recorder`: None stays None, a function records samples."""
    if recorder is None or isinstance(recorder, Recorder):
        return recorder
    return Recorder(recorder)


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
    on_step: Callable[[float, float], None] | None = None,
    compiled_run: bool = False,
) -> RunStats:
    """Integrate with the law inside the right-hand side; record every ``record_period``.

    A `Solver` hands out the run a `Segment` at a time: the generic integrators, or with
    ``compiled_run`` the system's compiled run when it has one. ``on_step(t, h)`` gets the
    time reached and the last step size [s] after every segment; a segment with a ``note``
    (one line on the integrator's work so far) calls ``on_step(t, h, note)``. A `Recorder`
    with a ``block`` gets the samples a segment at a time (``progress`` then hears of the
    segment's last instant); otherwise it gets ``(t, q, v, law(t, q, v))`` per sample.
    """
    solver = Solver(model, config, q0, v0, t_bound=duration, law=law,
                    record_period=record_period, compiled_run=compiled_run)  # fmt: skip
    recorder = as_recorder(recorder)
    block = None if recorder is None else recorder.block
    law = solver.law
    while not solver.finished:
        seg = solver.advance_to(duration)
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
    return RunStats(solver.nfev, 0)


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
    solver = Solver(model, config, q0, v0)
    applied = np.zeros_like(solver.q)
    solver.prepare()
    for k in range(ticks + 1):
        t, q, v = tick_time(k, p_ns), solver.q, solver.v
        if recorder is not None and (k % every == 0 or k == ticks):
            recorder(t, q, v, applied)
        if progress is not None and k % every == 0:
            progress(t)
        if k == ticks:
            break
        u = np.asarray(law(t, q, v), dtype=float)
        solver.advance_to(tick_time(k + 1, p_ns), held_force=u)
        applied = u
    return RunStats(solver.nfev, ticks)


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
        recorder = _checked(as_recorder(recorder), check)
    if control_period is None:
        control_period = scenario.control_period
    args = (model, scenario.law, scenario.q0, scenario.v0, duration)
    if control_period is not None:
        return simulate_sampled(
            *args, control_period, scenario.integrator, scenario.record_period, recorder, progress
        )

    return simulate_continuous(
        *args, scenario.integrator, scenario.record_period, recorder, progress, on_step,
        compiled_run=True,
    )  # fmt: skip


def _checked(record: Recorder | None, check: Callable) -> Recorder:
    """`record` behind the system's ``check(t, q, v)`` of every sample: a block whose
    sample i fails is recorded up to i, then the error raised."""

    def sample(t, q, v, u):
        check(t, q, v)
        if record is not None:
            record(t, q, v, u)

    if record is None or record.block is None:
        return Recorder(sample)

    def block(t, q, v):
        for i in range(len(t)):
            try:
                check(t[i], q[i], v[i])
            except Exception:
                record.block(t[:i], q[:i], v[:i])  # what was good, then the error
                raise
        record.block(t, q, v)

    return Recorder(sample, block)

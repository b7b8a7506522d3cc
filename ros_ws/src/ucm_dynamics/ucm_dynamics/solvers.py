"""One solver interface over every integrator: `Solver`, shaped like scipy's ``OdeSolver``.

A `Solver` is made from a `ucm_dynamics.system.System` and the ``integrator.*`` fields
(`IntegratorConfig`); ``advance_to(t, held_force=None)`` returns the states it reached as
one `ucm_dynamics.system.Segment`. Two timings of a law ``u = law(t, q, v)``:

- sample-and-hold (``held_force`` given): one interval ``[t_now, t]`` with the force held,
  the method restarted at ``t_now`` (the held force jumps there), so every interval is
  deterministic on its own. The embedded sampled run (`ucm_dynamics.simulate`) and the
  plant node make this same call, so a lockstep ROS run equals the embedded one bit for
  bit. DOP853 runs the system's compiled interval when it has one
  (`System.held_stepper`: scipy's steps to round-off, without solve_ivp's per-call Python;
  a 202-state plant: ~1-4 ms -> ~0.1 ms per interval), scipy's otherwise
  (`integrators.step_interval`); an implicit method integrates the system's
  `System.implicit_system` (a fresh Newton factor per interval);
- continuous (no ``held_force``; the solver's law inside the right-hand side): the run
  from the start to ``t_bound`` handed out a segment per call (bounded memory and work,
  the states at the record instants), by the system's compiled run when it has one
  (`System.continuous_run`), else by the generic integrators (`integrators.segments`:
  scipy's methods and the fixed-step ones).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
import os

import numpy as np

from ucm_dynamics.integrators import (
    IMPLICIT_METHODS,
    IntegratorConfig,
    implicit_system,
    segments,
    step_interval,
    step_interval_implicit,
)
from ucm_dynamics.law import Law, as_law
from ucm_dynamics.system import HeldStepper, Segment, System

__all__ = [
    'HELD_PATH_VARIABLE',
    'Solver',
    'advance_held',
    'held_accel',
    'held_stepper',
    'prepare_held',
]

#: environment variable: ``scipy`` makes `advance_held` take the generic path for every
#: model (an A/B switch for benchmarks; every process of a run must see the same value)
HELD_PATH_VARIABLE = 'UCM_HELD_PATH'

#: (id(model), config) -> (model, stepper or None): one stepper per plant and integrator
_HELD_CACHE: dict[tuple[int, IntegratorConfig], tuple[object, HeldStepper | None]] = {}
_HELD_CACHE_SIZE = 8
_last_held: tuple = (None, None, None)  # (model, config, stepper) of the last call


def held_accel(model, u: np.ndarray) -> Callable:
    """Acceleration of the plant with the control force ``u`` held constant."""

    def accel(t, q, v):
        return model.accel(t, q, v, u)

    return accel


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
    says so). True if `advance_held` will use a compiled interval."""
    stepper = held_stepper(model, config)
    if stepper is None:
        return False
    stepper.prepare()
    return True


def advance_held(model, u, t0, t1, q, v, config: IntegratorConfig):
    """One sample-and-hold interval ``[t0, t1]`` [s] with force ``u``; -> (q1, v1, nfev)
    (module docstring: what runs it)."""
    if config.method in IMPLICIT_METHODS:
        system = implicit_system(model)
        return step_interval_implicit(system, t0, t1, q, v, config, u=np.asarray(u, float))
    stepper = held_stepper(model, config)
    if stepper is not None and t1 > t0:  # an empty or backward span: as scipy treats it
        return stepper(u, t0, t1, q, v)
    return step_interval(held_accel(model, u), t0, t1, q, v, config)


class Solver:
    """A system's state ``(t_now, q, v)`` advanced by one integrator (module docstring).

    Parameters
    ----------
    system : System
    config : IntegratorConfig
        The ``integrator.*`` fields.
    q0, v0 : ndarray, shape (n,)
        The state at ``t0``.
    t0 : float
        Start time [s] (a continuous run starts at 0).
    t_bound : float, optional
        End of a continuous run [s] (needed without a held force).
    law : Law or callable ``law(t, q, v) -> u``, optional
        The continuous run's control (None: none; a function is wrapped by `law.as_law`).
    record_period : float, optional
        The continuous run's sampling period [s] (None: its two ends).
    compiled_run : bool
        Let the system's compiled continuous run serve (default); False: the generic
        integrators always (the reference path of the benchmarks).

    Attributes
    ----------
    t_now : float
        Time reached [s].
    q, v : ndarray, shape (n,)
        State at ``t_now`` (a sample-and-hold interval's end; a continuous run's last
        record instant).
    nfev : int
        Right-hand-side (or force) evaluations so far.
    finished : bool
        A continuous run reached ``t_bound``.
    """

    def __init__(
        self,
        system: System,
        config: IntegratorConfig,
        q0: np.ndarray,
        v0: np.ndarray,
        *,
        t0: float = 0.0,
        t_bound: float | None = None,
        law: Law | Callable | None = None,
        record_period: float | None = None,
        compiled_run: bool = True,
    ) -> None:
        self.system, self.config, self.law = system, config, as_law(law)
        self.compiled_run = compiled_run
        self.t_bound, self.record_period = t_bound, record_period
        self.t_now = float(t0)
        self.q = np.array(q0, dtype=float)
        self.v = np.array(v0, dtype=float)
        self.nfev = 0
        self.finished = False
        self._run: Iterator[Segment] | None = None
        self._rest: Segment | None = None  # instants of a segment past the last target

    @classmethod
    def for_scenario(
        cls, scenario, *, continuous: bool = False, duration: float | None = None
    ) -> Solver:
        """The solver of a `Scenario`'s system from its initial state: its law inside a
        continuous run to ``duration`` (default the scenario's) when ``continuous``, for
        held intervals otherwise."""
        return cls(
            scenario.model,
            scenario.integrator,
            scenario.q0,
            scenario.v0,
            t_bound=scenario.duration if duration is None else duration,
            law=scenario.law if continuous else None,
            record_period=scenario.record_period,
        )

    def prepare(self) -> bool:
        """Load or compile a held interval's kernel now (a plant node does so before its
        first tick, out of every watchdog's way). True if the intervals are compiled."""
        return prepare_held(self.system, self.config)

    def set_state(self, t: float, q: np.ndarray, v: np.ndarray) -> None:
        """Start the next held interval from ``(t, q, v)``."""
        self.t_now, self.q, self.v = float(t), q, v

    def advance_to(self, t: float, held_force: np.ndarray | None = None) -> Segment:
        """Advance towards ``t`` [s] and return the states reached.

        With ``held_force`` (the generalised force held over ``[t_now, t]``): the one
        instant ``t``, always reached. Without: the continuous run's next segment (its
        record instants up to ``t``, the first segment starting with the start; a solver
        returns after a bounded amount of work, so the caller repeats the call until
        `finished` or ``t_now >= t``).
        """
        if held_force is not None:
            q, v, used = advance_held(
                self.system, held_force, self.t_now, t, self.q, self.v, self.config
            )
            self.t_now, self.q, self.v = float(t), q, v
            self.nfev += used
            return Segment(np.array([float(t)]), q[None, :], v[None, :], float(t), 0.0,
                           self.nfev)  # fmt: skip
        return self._continue(float(t))

    # --- a continuous run ---------------------------------------------------------------

    def _start(self) -> Iterator[Segment]:
        system, config, law = self.system, self.config, self.law
        if self.t_bound is None:
            raise ValueError('`t_bound` must be given for a continuous run [s]')
        if self.compiled_run:
            run = system.continuous_run(law, self.q, self.v, self.t_bound, config,
                                        self.record_period)  # fmt: skip
            own = None if law is None else law.continuous_run  # a law compiled with its plant
            if run is None and own is not None and self.t_now == 0.0:
                run = own(self.q, self.v, self.t_bound, config, self.record_period)
            if run is not None:
                return run
        closed_loop = None if law is None else law.closed_loop_accel

        def accel(t, q, v):
            if closed_loop is not None:
                return closed_loop(t, q, v)
            if law is None:
                return system.accel(t, q, v)
            return system.accel(t, q, v, law(t, q, v))

        return segments(
            accel, (self.t_now, self.t_bound), self.q, self.v, method=config.method,
            dt=config.dt, rtol=config.rtol, atol=config.atol, record_period=self.record_period,
        )  # fmt: skip

    def _continue(self, t: float) -> Segment:
        if self._run is None:
            self._run = self._start()
        if self._rest is not None:
            segment, self._rest = self._rest, None
        else:
            segment = next(self._run, None)
            if segment is None:  # the run ended without an instant at t_bound
                self.finished = True
                n = self.q.size
                return Segment(np.zeros(0), np.zeros((0, n)), np.zeros((0, n)), self.t_now,
                               0.0, self.nfev)  # fmt: skip
        beyond = int(np.searchsorted(segment.t, t, side='right'))
        if beyond < len(segment.t):  # hand out up to t, keep the rest for the next call
            rest = Segment(segment.t[beyond:], segment.q[beyond:], segment.v[beyond:],
                           segment.t_now, segment.step, segment.nfev, segment.nsteps,
                           segment.stats)  # fmt: skip
            self._rest = rest
            segment = Segment(segment.t[:beyond], segment.q[:beyond], segment.v[:beyond],
                              t, segment.step, segment.nfev, segment.nsteps,
                              segment.stats)  # fmt: skip
        self.nfev = segment.nfev
        if len(segment.t):
            self.q, self.v = segment.q[-1].copy(), segment.v[-1].copy()
            self.finished = float(segment.t[-1]) >= self.t_bound  # its last record instant
        self.t_now = max(self.t_now, segment.t_now)
        return segment

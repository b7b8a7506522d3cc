"""Free (uncontrolled) beam runs through the shared integrators (spec §11).

A thin layer over `ucm_dynamics.integrators.integrate`: it starts from the rest state of §9,
refuses a fixed step above the linear stability limit (`stability.check_time_step`) and
passes the model's ``accel`` with a held control force.
"""

from __future__ import annotations

import numpy as np

from ucm_dynamics.beam import stability
from ucm_dynamics.beam.model import BeamModel
from ucm_dynamics.integrators import Trajectory, integrate


def simulate(
    model: BeamModel,
    duration: float,
    dt: float,
    *,
    method: str = 'verlet',
    record_period: float | None = None,
    q0: np.ndarray | None = None,
    v0: np.ndarray | None = None,
    u: np.ndarray | None = None,
    check_step: str | None = 'raise',
    observer=None,
    progress=None,
) -> Trajectory:
    """Integrate the beam from rest (or ``q0``, ``v0``) over ``[0, duration]`` [s].

    Parameters
    ----------
    model : BeamModel
    duration : float, [s]
    dt : float, [s]
        Fixed step of ``method``.
    method : str
        ``'verlet'`` (default), ``'modified_verlet'`` or ``'rk4'`` (or an adaptive
        `integrate` method, then ``dt`` is ignored).
    record_period : float, optional, [s]
    q0, v0 : ndarray, shape (n_f,), optional
        Initial state; default the horizontal rest state (spec §9).
    u : ndarray, shape (n_f,), optional
        Constant generalised control force.
    check_step : {'raise', 'warn', None}
        What to do when ``dt`` exceeds the stability limit at the initial state.
    """
    f0, fdot0 = model.initial_state()
    linearise_at = None if q0 is None else np.asarray(q0, dtype=float)  # None: cached rest
    q0 = f0 if q0 is None else np.asarray(q0, dtype=float)
    v0 = fdot0 if v0 is None else np.asarray(v0, dtype=float)
    if check_step is not None:
        stability.check_time_step(model, dt, method, linearise_at, action=check_step)

    def accel(t, q, v):
        return model.accel(t, q, v, u)

    fixed = method in stability.STABILITY_FACTORS
    return integrate(
        accel,
        (0.0, duration),
        q0,
        v0,
        method=method,
        dt=dt if fixed else None,
        record_period=record_period,
        observer=observer,
        progress=progress,
    )

"""Compiled closed-loop lattice: numba right-hand side and DOP853 in one kernel.

The embedded run of a lattice under the closed-form energy law (lattice spec §2.3–2.6,
thesis eq. 3.4–3.18) spends its time in scipy's per-step Python bookkeeping, not in the
physics. This module compiles both:

- :func:`closed_loop_rhs`: ``x = (q, q')`` -> ``x' = (q', M^-1 (F(q) + F_C))`` with the
  spring force of :mod:`.springs` (all seven families, per-spring kind, both boundaries;
  what `Lattice.force` returns) and the closed-form control (eq. 3.18)::

      F_C = -α0 (H(q, q') - H*) C^T C M q'

- :func:`simulate_energy_control_dop853`: that rhs in the shared compiled DOP853 of
  :mod:`ucm_dynamics.compiled_dop853` (scipy's DOP853 step for step, with the 7th-order
  dense output at the record instants, as :func:`ucm_dynamics.integrators.integrate`
  drives scipy). The two paths take the same steps up to round-off, so their results
  agree to the integrator tolerance.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

from numba import njit
import numpy as np

from ucm_dynamics import compiled_dop853, jit_cache
from ucm_dynamics.lattice import springs
from ucm_dynamics.lattice.control import EnergyLaw
from ucm_dynamics.system import Segment, System

#: the files whose compiled functions the kernels of this module call
SOURCES = (__file__, springs.__file__)

# ---------------------------------------------------------------------------------------
# right-hand side


#: one spring's (tension, potential): the model's formulas (`springs.spring`), compiled
_spring = njit(cache=True, inline='always')(springs.spring)


@njit(cache=True)
def _forces(params, y, dydt):
    """Write ``(q', F(q))`` of the state ``y = (q, q')`` into ``dydt``; return the spring
    potential energy [J]. ``F_i = f_{i+1}(q_{i+1} - q_i) - f_i(q_i - q_{i-1})`` (§2.3)."""
    masses, kinds, a, b, fixed_free = params[:5]
    n = masses.size
    count = kinds.size
    potential = 0.0
    previous = 0.0
    for j in range(count):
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
    return potential


@njit(cache=True)
def _rhs(params, y, dydt):
    """Write ``x' = (q', M^-1 (F(q) + F_C))`` of the state ``y = (q, q')`` into ``dydt``."""
    masses, _, _, _, _, actuators, h_star, alpha0, controlled = params
    n = masses.size
    potential = _forces(params, y, dydt)
    if controlled:
        kinetic = 0.0
        for i in range(n):
            kinetic += masses[i] * (y[n + i] * y[n + i])
        gain = -alpha0 * (0.5 * kinetic + potential - h_star)
        for i in actuators:
            dydt[n + i] += gain * masses[i] * y[n + i]
    for i in range(n):
        dydt[n + i] /= masses[i]


def _read_only(values, dtype) -> np.ndarray:
    """A contiguous read-only view of `values`: numba types a read-only array apart from a
    writable one, so every caller (a law's frozen actuators or none) gets one signature and
    one compiled copy of each kernel."""
    view = np.ascontiguousarray(values, dtype=dtype).view()
    view.flags.writeable = False
    return view


def kernel_params(lattice: System, law: EnergyLaw | None) -> tuple:
    """The lattice and law as the flat tuple of arrays and scalars the kernels read:
    masses, kinds, a, b, fixed-free, then the actuators, H*, α0 and whether the law is on.

    ``law=None`` is the uncontrolled lattice (``F_C = 0``). Only the closed-form energy
    law is compiled: its force equals the general UK solution to round-off (spec §2.6).
    """
    if law is None:
        actuators, h_star, alpha0, controlled = np.zeros(0, dtype=np.int64), 0.0, 0.0, False
    elif isinstance(law, EnergyLaw) and law.solver == 'closed_form':
        if law.lattice.n != lattice.n:
            raise ValueError(
                f'`law` is for a lattice of {law.lattice.n} masses; `lattice` has {lattice.n}'
            )
        actuators = law.actuators.astype(np.int64)
        h_star, alpha0, controlled = float(law.h_star), float(law.alpha0), True
    else:
        raise ValueError(
            "`law` must be None (uncontrolled) or an EnergyLaw with solver='closed_form'; "
            f'got {law!r:.80}'
        )
    actuators = _read_only(actuators, np.int64)
    return (
        _read_only(lattice.masses, float),
        _read_only(lattice.kinds, np.int64),
        _read_only(lattice.a, float),
        _read_only(lattice.b, float),
        lattice.boundary == 'fixed-free',
        actuators,
        h_star,
        alpha0,
        controlled,
    )


def supports(law) -> bool:
    """True if :func:`simulate_energy_control_dop853` can run ``law`` (None or closed form)."""
    return law is None or (isinstance(law, EnergyLaw) and law.solver == 'closed_form')


def closed_loop_rhs(lattice: System, law: EnergyLaw | None, y: np.ndarray) -> np.ndarray:
    """Compiled ``x' = (q', M^-1 (F(q) + F_C(q, q')))`` [m/s, m/s²], shape (2n,).

    Equals ``concatenate((v, lattice.accel(t, q, v, law(t, q, v))))`` to round-off.
    """
    y = np.ascontiguousarray(y, dtype=float)
    if y.shape != (2 * lattice.n,):
        raise ValueError(f'`y` must have shape ({2 * lattice.n},); got {y.shape}')
    dydt = np.empty_like(y)
    _rhs(kernel_params(lattice, law), y, dydt)
    return dydt


@njit(cache=True)
def _rhs_t(params, t, y, dydt):
    """:func:`_rhs` in the shared integrator's form ``rhs(params, t, y, dydt)`` (autonomous)."""
    _rhs(params, y, dydt)


_KERNELS = compiled_dop853.build(_rhs_t, name='lattice', sources=SOURCES)


@njit(cache=True)
def _held_rhs(params, t, y, dydt):
    """``x' = (q', M^-1 (F(q) + u))`` with the held force ``u = params[1]`` [N] (spec §2.3:
    the uncontrolled lattice plus a force constant over a sample-and-hold interval)."""
    lattice, u = params
    masses = lattice[0]
    n = masses.size
    _forces(lattice, y, dydt)
    for i in range(n):
        dydt[n + i] = (dydt[n + i] + u[i]) / masses[i]


_HELD_KERNELS = compiled_dop853.build(_held_rhs, name='lattice_held', sources=SOURCES)


# ---------------------------------------------------------------------------------------
# public run


def simulate_energy_control_dop853(
    lattice: System,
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
        Called with the sim time [s] after every ``chunk`` record instants.
    chunk : int
        Record instants per compiled call (only matters for ``progress``).

    Returns
    -------
    t : ndarray, shape (k,)
        Record instants [s]: ``0, P, 2P, ...`` and ``duration``.
    q, v : ndarray, shape (k, n)
        Displacements [m] and velocities [m/s] at ``t``.
    nfev : int
        Right-hand-side evaluations (as scipy counts them).
    """
    params = kernel_params(lattice, law)
    q0, v0 = _initial_state(lattice.n, q0, v0)
    return compiled_dop853.integrate_second_order(
        _KERNELS, params, q0, v0, duration, rtol, atol, float(record_period), progress, chunk
    )


def _initial_state(n: int, q0, v0) -> tuple[np.ndarray, np.ndarray]:
    """``q0``, ``v0`` as float vectors of the lattice's size, finite (one-line ValueError)."""
    q0 = np.asarray(q0, dtype=float).ravel()
    v0 = np.asarray(v0, dtype=float).ravel()
    if q0.shape != (n,) or v0.shape != (n,):
        raise ValueError(f'`q0` and `v0` must have {n} values; got {q0.size} and {v0.size}')
    if not (np.all(np.isfinite(q0)) and np.all(np.isfinite(v0))):
        raise ValueError('`q0` and `v0` must be finite')
    return q0, v0


def iter_energy_control_dop853(
    lattice: System,
    law: EnergyLaw | None,
    q0: np.ndarray,
    v0: np.ndarray,
    duration: float,
    rtol: float = 1e-10,
    atol: float = 1e-13,
    record_period: float = 0.01,
    chunk: int = 2000,
) -> Iterator[Segment]:
    """The run of `simulate_energy_control_dop853` handed out as it goes (bounded memory,
    control back every few tenths of a second even in a stiff run; the same steps)."""
    params = kernel_params(lattice, law)
    n = lattice.n
    q0, v0 = _initial_state(n, q0, v0)
    yield from compiled_dop853.iterate(
        _KERNELS,
        params,
        np.concatenate((q0, v0)),
        (0.0, float(duration)),
        rtol,
        atol,
        float(record_period),
        chunk,
        positions=n,
    )


def held_stepper(lattice: System, rtol: float, atol: float) -> compiled_dop853.HeldInterval:
    """One sample-and-hold interval of the lattice with a held force, compiled.

    ``stepper(u, t0, t1, q, v) -> (q1, v1, nfev)`` integrates ``m_i q_i'' = F_i(q) + u_i``
    (lattice spec §2.3, ``u`` [N] constant) from ``t0`` to ``t1`` [s]: what
    ``integrators.step_interval(solvers.held_accel(lattice, u), ...)`` computes with scipy's
    DOP853, the same steps to round-off (`Lattice.held_stepper`).
    """
    force = np.zeros(lattice.n)
    params = (kernel_params(lattice, None), force)
    return compiled_dop853.HeldInterval(_HELD_KERNELS, params, force, rtol, atol)


jit_cache.drop_stale([_forces, _rhs, _rhs_t, _held_rhs], SOURCES)

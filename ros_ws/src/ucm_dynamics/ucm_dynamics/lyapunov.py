"""Lyapunov spectra by Benettin's method with QR re-orthonormalisation (spec §3.7).

For a second-order model ``q'' = a(t, q, q')`` with an analytic Jacobian, the state is made
autonomous with a time coordinate τ (τ' = 1): ``x = (q, q', τ)``, ``m = 2n + 1``. The
variational equations

    Φ' = J Φ,   J = [[0, I, 0], [∂a/∂q, ∂a/∂q', ∂a/∂τ], [0, 0, 0]],   Φ(t0) = I

are integrated with x over intervals of ``Δt`` (1 s); at the end of each interval
``Φ = Q R`` (QR, diag(R) > 0), ``log R_ii`` is accumulated and Φ restarts from Q. The
exponents are ``λ_i = Σ log R_ii / T`` in the basis order ``(q, q', τ)``: with τ last, its
exponent is zero to round-off and the others are exactly those of the (q, q') block.

Check independent of the QR details (Liouville): ``Σ λ_i = (1/T) ∫ tr J dt``, the time
average of the divergence, integrated alongside as one more state (`LyapunovSpectrum.sum`
vs `LyapunovSpectrum.divergence_mean`).

The model only needs ``accel(t, q, v) -> (n,)`` and
``jacobian(t, q, v) -> (∂a/∂q (n, n), ∂a/∂q' (n, n), ∂a/∂t (n,))``. A caller that has the
compiled variational system of the same model (``variational = (kernels, params)``, the
state layout above, run on :mod:`ucm_dynamics.compiled_dop853`; the gyros build it with
``gyro.compiled.variational_kernels``) passes it and that path is used: same method,
compiled.

References
----------
G. Benettin, L. Galgani, A. Giorgilli, J.-M. Strelcyn, Meccanica 15 (1980) 9-30;
A. Wolf, J. B. Swift, H. L. Swinney, J. A. Vastano, Physica D 16 (1985) 285-317.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

from ucm_dynamics.integrators import validate_method


@dataclass(frozen=True)
class LyapunovSpectrum:
    """Result of `spectrum`.

    Attributes
    ----------
    exponents : ndarray, shape (m,)
        ``λ_i`` [1/s] in the basis order ``(q_1..q_n, q_1'..q_n', τ)``.
    divergence_mean : float
        ``(1/T) ∫ tr J dt`` [1/s], the time-averaged divergence of the flow.
    duration : float
        ``T`` [s].
    qr_period : float
        ``Δt`` [s].
    history : ndarray, shape (k, m)
        Running estimates after each QR (``k = T / Δt``): convergence.
    nfev : int
        Right-hand-side evaluations of the variational system.
    backend : str
        'compiled' or 'scipy'.
    """

    exponents: np.ndarray
    divergence_mean: float
    duration: float
    qr_period: float
    history: np.ndarray
    nfev: int
    backend: str

    @property
    def sum(self) -> float:
        """``Σ λ_i`` [1/s]; equals `divergence_mean` up to the integration error."""
        return float(np.sum(self.exponents))

    @property
    def divergence_error(self) -> float:
        """``|Σ λ_i - (1/T) ∫ tr J dt|`` [1/s]."""
        return abs(self.sum - self.divergence_mean)

    @property
    def tau_exponent(self) -> float:
        """The exponent of the time coordinate (last): zero to round-off."""
        return float(self.exponents[-1])

    @property
    def state_exponents(self) -> np.ndarray:
        """The (q, q') exponents without τ, sorted in descending order."""
        return np.sort(self.exponents[:-1])[::-1]

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly summary."""
        return {
            'exponents': self.exponents.tolist(),
            'state_exponents_sorted': self.state_exponents.tolist(),
            'tau_exponent': self.tau_exponent,
            'sum': self.sum,
            'divergence_mean': self.divergence_mean,
            'divergence_error': self.divergence_error,
            'duration_s': self.duration,
            'qr_period_s': self.qr_period,
            'nfev': self.nfev,
            'backend': self.backend,
        }


def _scipy_rhs(model, n: int):
    m = 2 * n + 1
    J = np.zeros((m, m))
    J[:n, n : 2 * n] = np.eye(n)

    def rhs(t, y):
        q, v, tau = y[:n], y[n : 2 * n], y[2 * n]
        Phi = y[m : m + m * m].reshape(m, m)
        a = model.accel(tau, q, v)
        dq, dv, dt = model.jacobian(tau, q, v)
        J[n : 2 * n, :n] = dq
        J[n : 2 * n, n : 2 * n] = dv
        J[n : 2 * n, 2 * n] = dt
        out = np.empty_like(y)
        out[:n] = v
        out[n : 2 * n] = a
        out[2 * n] = 1.0
        out[m : m + m * m] = (J @ Phi).ravel()
        out[-1] = np.trace(dv)
        return out

    return rhs


def spectrum(
    model,
    q0: np.ndarray,
    v0: np.ndarray,
    duration: float = 1000.0,
    qr_period: float = 1.0,
    *,
    t0: float = 0.0,
    rtol: float = 1e-9,
    atol: float = 1e-13,
    backend: str = 'auto',
    initial_basis: np.ndarray | None = None,
    variational: tuple | None = None,
) -> LyapunovSpectrum:
    """Lyapunov spectrum of ``q'' = model.accel(t, q, v)`` from ``(q0, v0)`` (spec §3.7).

    Parameters
    ----------
    model : object
        With ``accel(t, q, v)`` and ``jacobian(t, q, v) -> (dq, dv, dt)``.
    q0, v0 : ndarray, shape (n,)
        Initial coordinates and velocities.
    duration : float
        ``T`` [s] (thesis: 1000), a multiple of `qr_period`.
    qr_period : float
        ``Δt`` between re-orthonormalisations [s] (thesis: 1).
    t0 : float
        Start time [s] (the initial phase of the forcing).
    rtol, atol : float
        DOP853 tolerances for the whole variational state (thesis: 1e-9, 1e-13).
    backend : {'auto', 'compiled', 'scipy'}
        'auto' uses `variational` when it is given.
    initial_basis : ndarray, shape (m, m), optional
        Orthonormal ``Φ(t0)`` (default the identity, basis order ``(q, q', τ)``); the
        exponents come out in the order of its columns. Finite-time values depend on it
        through the transient only.
    variational : tuple, optional
        ``(kernels, params)`` of the compiled variational system of `model` from `q0`.

    Returns
    -------
    LyapunovSpectrum
    """
    validate_method('DOP853', None, rtol, atol)
    q0 = np.asarray(q0, dtype=float).ravel()
    v0 = np.asarray(v0, dtype=float).ravel()
    if q0.shape != v0.shape or q0.size == 0:
        raise ValueError(f'`q0` and `v0` must be 1-D of equal length; got {q0.size}, {v0.size}')
    if not (np.all(np.isfinite(q0)) and np.all(np.isfinite(v0))):
        raise ValueError('`q0` and `v0` must be finite')
    if not (math.isfinite(qr_period) and qr_period > 0):
        raise ValueError(f'`qr_period` must be positive [s]; got {qr_period}')
    if not (math.isfinite(duration) and duration >= qr_period):
        raise ValueError(f'`duration` must be >= `qr_period` [s]; got {duration}')
    intervals = round(duration / qr_period)
    if abs(intervals * qr_period - duration) > 1e-9 * duration:
        raise ValueError(
            f'`duration` must be a multiple of `qr_period` ({qr_period} s); got {duration}'
        )
    if backend not in ('auto', 'compiled', 'scipy'):
        raise ValueError(f"`backend` must be 'auto', 'compiled' or 'scipy'; got {backend!r}")
    if backend == 'compiled' and variational is None:
        raise ValueError('`backend` compiled needs `variational` (kernels, params)')
    use_compiled = variational is not None and backend != 'scipy'

    n = q0.size
    m = 2 * n + 1
    y = np.zeros(m + m * m + 1)
    y[:n], y[n : 2 * n], y[2 * n] = q0, v0, t0
    if initial_basis is None:
        basis = np.eye(m)
    else:
        basis = np.array(initial_basis, dtype=float)
        if basis.shape != (m, m) or not np.allclose(basis.T @ basis, np.eye(m), atol=1e-12):
            raise ValueError(f'`initial_basis` must be an orthonormal ({m}, {m}) matrix')
    logs = np.zeros(m)
    divergence = 0.0
    history = np.empty((intervals, m))
    nfev = 0
    if use_compiled:
        from ucm_dynamics import compiled_dop853

        kernels, params = variational
    else:
        rhs = _scipy_rhs(model, n)
    t = t0
    for k in range(intervals):
        t_next = t0 + (k + 1) * qr_period
        y[m : m + m * m] = basis.ravel()
        y[-1] = 0.0
        if use_compiled:
            _, states, used = compiled_dop853.integrate(
                kernels, params, y, (t, t_next), rtol, atol, None
            )
            y = states[-1].copy()
        else:
            sol = solve_ivp(rhs, (t, t_next), y, method='DOP853', rtol=rtol, atol=atol)
            if not sol.success:
                raise RuntimeError(
                    f'integration failed on [{t:.6g}, {t_next:.6g}] s: {sol.message}'
                )
            y = sol.y[:, -1].copy()
            used = sol.nfev
        nfev += int(used)
        divergence += y[-1]
        Q, R = np.linalg.qr(y[m : m + m * m].reshape(m, m))
        signs = np.sign(np.diag(R))
        signs[signs == 0] = 1.0
        basis = Q * signs
        logs += np.log(np.abs(np.diag(R)))
        history[k] = logs / (t_next - t0)
        t = t_next
    total = t - t0
    return LyapunovSpectrum(
        exponents=logs / total,
        divergence_mean=divergence / total,
        duration=total,
        qr_period=float(qr_period),
        history=history,
        nfev=nfev,
        backend='compiled' if use_compiled else 'scipy',
    )

"""Numpy oracle of the gyros' equations of motion and Jacobian (spec §3.1-3.3, §3.7).

The physics the plant runs is `ucm_dynamics.gyro.dynamics` (numba); this independent
numpy transcription is what the tests compare it against, to round-off. Functions take a
`Gyros` (parameters), a `Coupling` or a `GyroGroup`, vectorised over the gyros.
"""

from __future__ import annotations

import numpy as np

from ucm_dynamics.gyro.dynamics import LINEAR, SINE, TODA
from ucm_dynamics.gyro.model import SLEEPING


def law_force(code: int, delta: np.ndarray, p1: np.ndarray, p2: np.ndarray) -> np.ndarray:
    """``F(Δ)`` [N m] of the coupling law ``code`` (arrays broadcast)."""
    if code == SINE:
        return p1 * np.sin(delta)
    if code == TODA:
        return p1 * np.expm1(p2 * delta)
    if code == LINEAR:
        return p1 * delta
    return delta * (p1 + p2 * delta * delta)


def law_stiffness(code: int, delta: np.ndarray, p1: np.ndarray, p2: np.ndarray) -> np.ndarray:
    """``F'(Δ)`` [N m/rad] of the coupling law ``code``."""
    if code == SINE:
        return p1 * np.cos(delta)
    if code == TODA:
        return p1 * p2 * np.exp(p2 * delta)
    if code == LINEAR:
        return p1 + 0.0 * delta
    return p1 + 3.0 * p2 * delta * delta


def coupling_torques(coupling, theta: np.ndarray) -> np.ndarray:
    """``T_i = Σ_j Γ_ij F_ij`` [N m]: gyro j pulls i by ``F(θ_j - θ_i)``, i by -F on j."""
    out = np.zeros(coupling.n)
    for bond in coupling.bonds:
        p1, p2 = (*bond.params, 0.0)[:2]
        force = law_force(bond.code, theta[bond.j] - theta[bond.i], p1, p2)
        out[bond.i] += force
        out[bond.j] -= force
    return out


def coupling_stiffness(coupling, theta: np.ndarray) -> np.ndarray:
    """``∂T_a/∂θ_b`` [N m/rad], (n, n): symmetric, rows sum to zero."""
    out = np.zeros((coupling.n, coupling.n))
    for bond in coupling.bonds:
        p1, p2 = (*bond.params, 0.0)[:2]
        slope = law_stiffness(bond.code, theta[bond.j] - theta[bond.i], p1, p2)
        i, j = bond.i, bond.j
        out[i, i] -= slope
        out[j, j] -= slope
        out[i, j] += slope
        out[j, i] += slope
    return out


def gyroscopic(gyros, theta: np.ndarray) -> np.ndarray:
    """``G(θ)`` [1/s²]: sleeping ``α² sin(θ/2) / (2 cos³(θ/2))``, non-sleeping
    ``α² (p_φ - p_ψ cos θ)(p_ψ - p_φ cos θ) / sin³ θ``."""
    alpha2 = gyros.alpha**2
    if gyros.form == SLEEPING:
        return alpha2 * np.sin(theta / 2) / (2.0 * np.cos(theta / 2) ** 3)
    cos = np.cos(theta)
    return (
        alpha2
        * (gyros.p_phi - gyros.p_psi * cos)
        * (gyros.p_psi - gyros.p_phi * cos)
        / (np.sin(theta) ** 3)
    )


def gyroscopic_slope(gyros, theta: np.ndarray) -> np.ndarray:
    """``dG/dθ`` [1/s²]: sleeping ``α² (cos²(θ/2) + 3 sin²(θ/2)) / (4 cos⁴(θ/2))``,
    non-sleeping ``α² [(p_φ² + p_ψ² - 2 p_φ p_ψ C) S² - 3 N C] / S⁴``."""
    alpha2 = gyros.alpha**2
    if gyros.form == SLEEPING:
        c2, s2 = np.cos(theta / 2) ** 2, np.sin(theta / 2) ** 2
        return alpha2 * (c2 + 3.0 * s2) / (4.0 * c2 * c2)
    C, S = np.cos(theta), np.sin(theta)
    a, b = gyros.p_phi, gyros.p_psi
    N = (a - b * C) * (b - a * C)
    return alpha2 * ((a * a + b * b - 2.0 * a * b * C) * S**2 - 3.0 * N * C) / S**4


def group_accel(group, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``θ'' = -G - c θ' - e θ'³ + sin θ (β - f sin ω t) + T(θ)/I`` [rad/s²] (eq. 4.2, 4.8)."""
    g = group.gyros
    free = (
        -gyroscopic(g, q)
        - v * (g.c + g.e * v**2)
        + np.sin(q) * (g.beta - g.f * np.sin(g.omega * t))
    )
    return free + coupling_torques(group.coupling, q) / g.inertia


def group_jacobian(group, t: float, q: np.ndarray, v: np.ndarray):
    """``(∂a/∂θ, ∂a/∂θ', ∂a/∂t)`` of `group_accel`."""
    g = group.gyros
    d_theta = -gyroscopic_slope(g, q) + np.cos(q) * (g.beta - g.f * np.sin(g.omega * t))
    dq = np.diag(d_theta) + coupling_stiffness(group.coupling, q) / g.inertia[:, None]
    dv = np.diag(-g.c - 3.0 * g.e * v**2)
    dt = -g.f * g.omega * np.sin(q) * np.cos(g.omega * t)
    return dq, dv, dt

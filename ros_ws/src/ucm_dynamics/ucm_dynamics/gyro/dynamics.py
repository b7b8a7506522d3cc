"""The gyros' equations of motion and their Jacobian, compiled (spec §3.1-3.3, §3.7).

The one source of the gyros' accelerations: `GyroGroup` (the numpy-facing model) and the
compiled runs of :mod:`.compiled` call these numba functions. For gyro g::

    θ'' = -G(θ) - c θ' - e θ'^3 + sin θ (β - f sin ω t) + T_g(θ) / I_g

with the gyroscopic term ``G`` of `Gyros` (sleeping or non-sleeping form) and the coupling
torque ``T_g = Σ_bonds ±F(θ_j - θ_i)`` of :mod:`.coupling` (sine, Toda, linear,
linear-cubic). The kernels read the group as the tuple ``physics`` (`GyroGroup.physics`)::

    (non_sleeping, α², β, c, e, f, ω, I, p_φ, p_ψ, bond_i, bond_j, bond_code, p1, p2)
"""

from __future__ import annotations

import math

from numba import njit

from ucm_dynamics.gyro.coupling import LINEAR, SINE, TODA


@njit(cache=True, inline='always')
def bond_force(code, p1, p2, delta):
    """``(F(Δ), F'(Δ))`` [N m, N m/rad] of one coupling law (spec §3.2)."""
    if code == SINE:
        return p1 * math.sin(delta), p1 * math.cos(delta)
    if code == TODA:
        return p1 * math.expm1(p2 * delta), p1 * p2 * math.exp(p2 * delta)
    if code == LINEAR:
        return p1 * delta, p1
    return delta * (p1 + p2 * delta * delta), p1 + 3.0 * p2 * delta * delta


@njit(cache=True, inline='always')
def gyroscopic(non_sleeping, alpha2, p_phi, p_psi, theta):
    """``(G(θ), sin θ)`` [1/s², 1] of one gyro (spec §3.1).

    Sleeping ``G = α² sin(θ/2) / (2 cos³(θ/2))`` (smooth at 0); non-sleeping
    ``G = α² (p_φ - p_ψ cos θ)(p_ψ - p_φ cos θ) / sin³ θ``.
    """
    if non_sleeping:
        cos = math.cos(theta)
        sin = math.sin(theta)
        term = (alpha2 * (p_phi - p_psi * cos) * (p_psi - p_phi * cos)) / (sin * sin * sin)
        return term, sin
    half = 0.5 * theta
    cos_half = math.cos(half)
    return alpha2 * math.sin(half) / (2.0 * cos_half * cos_half * cos_half), math.sin(theta)


@njit(cache=True, inline='always')
def unconstrained(physics, t, theta, rate, out):
    """``a = F^gyro + T(θ)/I`` [rad/s²] of the gyros at ``θ, θ'`` into ``out`` (eq. 4.8)."""
    non_sleeping = physics[0]
    alpha2, beta, c, e, f, omega, inertia, p_phi, p_psi = physics[1:10]
    bond_i, bond_j, bond_code, p1, p2 = physics[10:15]
    for g in range(alpha2.size):
        term, sin = gyroscopic(non_sleeping, alpha2[g], p_phi[g], p_psi[g], theta[g])
        w = rate[g]
        out[g] = (
            -term - w * (c[g] + e[g] * w * w) + sin * (beta[g] - f[g] * math.sin(omega[g] * t))
        )
    for b in range(bond_i.size):
        i = bond_i[b]
        j = bond_j[b]
        force = bond_force(bond_code[b], p1[b], p2[b], theta[j] - theta[i])[0]
        out[i] += force / inertia[i]
        out[j] -= force / inertia[j]


@njit(cache=True, inline='always')
def jacobian(physics, t, theta, rate, dq, dv, dt):
    """The Jacobian of `unconstrained`: ``∂a/∂θ`` into ``dq`` (N, N, zeroed here), the
    diagonal ``∂a/∂θ'`` into ``dv`` (N,) and ``∂a/∂t`` into ``dt`` (N,); returns the
    divergence ``tr ∂a/∂θ' = Σ (-c_g - 3 e_g θ_g'²)`` [1/s] (spec §3.7)::

        ∂a_g/∂θ_g  = -G'(θ) + cos θ (β - f sin ω t) - Σ F'/I_g
        ∂a_g/∂θ_g' = -c - 3 e θ'²,     ∂a_g/∂t = -f ω sin θ cos ω t
    """
    non_sleeping = physics[0]
    alpha2, beta, c, e, f, omega, inertia, p_phi, p_psi = physics[1:10]
    bond_i, bond_j, bond_code, p1, p2 = physics[10:15]
    n = alpha2.size
    divergence = 0.0
    for g in range(n):
        for s in range(n):
            dq[g, s] = 0.0
        cos = math.cos(theta[g])
        sin = math.sin(theta[g])
        if non_sleeping:
            a = p_phi[g]
            b = p_psi[g]
            numerator = (a - b * cos) * (b - a * cos)
            s2 = sin * sin
            slope = alpha2[g] * ((a * a + b * b - 2.0 * a * b * cos) * s2 - 3.0 * numerator * cos)
            slope /= s2 * s2
        else:
            half = 0.5 * theta[g]
            c2 = math.cos(half) ** 2
            sh2 = math.sin(half) ** 2
            slope = alpha2[g] * (c2 + 3.0 * sh2) / (4.0 * c2 * c2)
        forcing = math.sin(omega[g] * t)
        dq[g, g] = -slope + cos * (beta[g] - f[g] * forcing)
        dv[g] = -c[g] - 3.0 * e[g] * rate[g] * rate[g]
        dt[g] = -f[g] * omega[g] * sin * math.cos(omega[g] * t)
        divergence += dv[g]
    for bnd in range(bond_i.size):
        i = bond_i[bnd]
        j = bond_j[bnd]
        k = bond_force(bond_code[bnd], p1[bnd], p2[bnd], theta[j] - theta[i])[1]
        dq[i, i] -= k / inertia[i]
        dq[i, j] += k / inertia[i]
        dq[j, j] -= k / inertia[j]
        dq[j, i] += k / inertia[j]
    return divergence


# the numpy-facing entry points: a singular state gives inf or nan (the model names the
# gyro), not a ZeroDivisionError


@njit(cache=True, error_model='numpy')
def accel_into(physics, t, theta, rate, out):
    """`unconstrained` called from Python."""
    unconstrained(physics, t, theta, rate, out)


@njit(cache=True, error_model='numpy')
def jacobian_into(physics, t, theta, rate, dq, dv, dt):
    """`jacobian` called from Python."""
    return jacobian(physics, t, theta, rate, dq, dv, dt)


@njit(cache=True, error_model='numpy')
def gyroscopic_into(non_sleeping, alpha2, p_phi, p_psi, theta, out):
    """``G(θ_k)`` into ``out`` (`gyroscopic`): of gyro k, or of the one gyro at every θ_k."""
    one = alpha2.size == 1
    for k in range(theta.size):
        g = 0 if one else k
        out[k] = gyroscopic(non_sleeping, alpha2[g], p_phi[g], p_psi[g], theta[k])[0]

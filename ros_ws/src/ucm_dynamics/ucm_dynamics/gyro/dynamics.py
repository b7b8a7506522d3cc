"""The formulas of the gyros' equations of motion and their derivatives (spec §3.1-3.2, §3.7).

The one source of the gyros' physics: `GyroGroup` (the numpy-facing model) evaluates these
functions over arrays of gyros or bonds, the compiled right-hand sides of :mod:`.compiled`
compile them for one gyro or bond. They are plain arithmetic and numpy ufuncs, and this
module imports no numba: a process that only evaluates the model (a controller node) does
not pay numba's import. For gyro g::

    θ'' = -G(θ) - c θ' - e θ'^3 + sin θ (β - f sin ω t) + T_g(θ) / I_g

with the gyroscopic term ``G`` (`gyroscopic`) and the coupling torque
``T_g = Σ_bonds ±F(θ_j - θ_i)`` of the laws of :mod:`.coupling` (`bond_force`). The two
forms and their singularities (`GyroSingularity`) are defined here too.
"""

from __future__ import annotations

import numpy as np

#: the coupling laws' codes (`coupling.TYPES` in this order)
SINE, TODA, LINEAR, LINEAR_CUBIC = 0, 1, 2, 3
SLEEPING, NON_SLEEPING = 'sleeping', 'non_sleeping'
FORMS = (SLEEPING, NON_SLEEPING)
#: where each form is singular, for messages
SINGULAR_AT = {SLEEPING: 'θ = ±π', NON_SLEEPING: 'θ = 0 and θ = ±π'}


class GyroSingularity(FloatingPointError):  # noqa: N818 (the name the issue fixes)
    """A gyro reached a singularity of its equation of motion (one-line message).

    Attributes
    ----------
    gyro : str
        Name of the gyro (``master``, ``slave1``, ...).
    t : float
        Time [s].
    theta : float
        Nutation angle there [rad].
    """

    def __init__(self, gyro: str, t: float, theta: float, form: str, what: str = 'reached'):
        self.gyro, self.t, self.theta, self.form = gyro, float(t), float(theta), form
        super().__init__(
            f'gyro `{gyro}` {what} θ = {theta:.9g} rad at t = {t:.9g} s: the {form} '
            f'equations are singular at {SINGULAR_AT[form]}'
        )


def bond_force(code: int, p1, p2, delta):
    """``(F(Δ), F'(Δ))`` [N m, N m/rad] of the coupling law ``code`` (spec §3.2)."""
    if code == SINE:
        return p1 * np.sin(delta), p1 * np.cos(delta)
    if code == TODA:
        return p1 * np.expm1(p2 * delta), p1 * p2 * np.exp(p2 * delta)
    if code == LINEAR:
        return p1 * delta, p1 + 0.0 * delta
    return delta * (p1 + p2 * delta * delta), p1 + 3.0 * p2 * delta * delta


def gyroscopic(non_sleeping: bool, alpha2, p_phi, p_psi, theta):
    """``(G(θ), sin θ)`` [1/s², 1] (spec §3.1).

    Sleeping ``G = α² sin(θ/2) / (2 cos³(θ/2))`` (smooth at 0); non-sleeping
    ``G = α² (p_φ - p_ψ cos θ)(p_ψ - p_φ cos θ) / sin³ θ``.
    """
    if non_sleeping:
        cos = np.cos(theta)
        sin = np.sin(theta)
        return (alpha2 * (p_phi - p_psi * cos) * (p_psi - p_phi * cos)) / (sin * sin * sin), sin
    half = 0.5 * theta
    cos_half = np.cos(half)
    return alpha2 * np.sin(half) / (2.0 * cos_half * cos_half * cos_half), np.sin(theta)


def free_accel(term, sin, rate, beta, c, e, f, omega, t):
    """``F^gyro = -G - c θ' - e θ'^3 + sin θ (β - f sin ω t)`` [rad/s²] (eq. 4.2), from
    ``(G, sin θ)`` of `gyroscopic`."""
    return -term - rate * (c + e * rate * rate) + sin * (beta - f * np.sin(omega * t))


def gyroscopic_slope(non_sleeping: bool, alpha2, p_phi, p_psi, theta):
    """``(dG/dθ, cos θ, sin θ)`` [1/s², 1, 1] (spec §3.1, §3.7).

    Sleeping ``α² (cos²(θ/2) + 3 sin²(θ/2)) / (4 cos⁴(θ/2))``; non-sleeping
    ``α² [(p_φ² + p_ψ² - 2 p_φ p_ψ C) S² - 3 N C] / S⁴`` with
    ``N = (p_φ - p_ψ C)(p_ψ - p_φ C)``, ``C = cos θ``, ``S = sin θ``.
    """
    cos = np.cos(theta)
    sin = np.sin(theta)
    if non_sleeping:
        numerator = (p_phi - p_psi * cos) * (p_psi - p_phi * cos)
        s2 = sin * sin
        slope = alpha2 * (
            (p_phi * p_phi + p_psi * p_psi - 2.0 * p_phi * p_psi * cos) * s2
            - 3.0 * numerator * cos
        )
        return slope / (s2 * s2), cos, sin
    half = 0.5 * theta
    c2 = np.cos(half) ** 2
    sh2 = np.sin(half) ** 2
    return alpha2 * (c2 + 3.0 * sh2) / (4.0 * c2 * c2), cos, sin


def free_jacobian(slope, cos, sin, rate, beta, c, e, f, omega, t):
    """``(∂F/∂θ, ∂F/∂θ', ∂F/∂t)`` of `free_accel` (spec §3.7), from `gyroscopic_slope`::

    ∂F/∂θ = -G'(θ) + cos θ (β - f sin ω t),  ∂F/∂θ' = -c - 3 e θ'^2,
    ∂F/∂t = -f ω sin θ cos ω t
    """
    d_theta = -slope + cos * (beta - f * np.sin(omega * t))
    d_rate = -c - 3.0 * e * rate * rate
    d_time = -f * omega * sin * np.cos(omega * t)
    return d_theta, d_rate, d_time

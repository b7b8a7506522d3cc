"""Tests of the constraint library (spec §1.2, §2.5) together with the fundamental equation.

Oracles: the stabilised error laws are linear ODEs with known solutions
(``phi'' + c phi' + k phi = 0``, ``psi' + gamma psi = 0``), checked at random states to
round-off and along integrated closed-loop trajectories; the lattice energy objective against
its closed form (spec eq. 3.18) and its invariants.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ucm_dynamics.constraints import (
    EnergyConstraint,
    HolonomicConstraint,
    LinearConstraint,
    NoControlConstraint,
    NonholonomicConstraint,
    complement,
    energy_control_constraints,
    errors,
    stack,
)
from ucm_dynamics.fundamental import MassMatrix, uk_force

GRAVITY = 9.81  # [m/s^2]


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(31415)


def closed_loop(constraints, masses, force):
    """``q'' = a + M^-1 F_C`` as a first-order right-hand side for solve_ivp."""
    mass = MassMatrix.from_diagonal(masses)

    def rhs(t, x):
        n = x.size // 2
        q, v = x[:n], x[n:]
        A, b = stack(constraints, t, q, v)
        return np.concatenate([v, uk_force(A, b, M=mass, F=force(t, q, v)).acceleration])

    return rhs


def damped_solution(t, x0, rate0, c, k):
    """Solution of ``x'' + c x' + k x = 0`` for an underdamped pair (c^2 < 4k)."""
    sigma, omega = c / 2.0, np.sqrt(k - c * c / 4.0)
    return np.exp(-sigma * t) * (
        x0 * np.cos(omega * t) + (rate0 + sigma * x0) / omega * np.sin(omega * t)
    )


# -- holonomic: a point mass on a circle --------------------------------------------------------

RADIUS = 1.0  # [m]


def circle(c, k):
    """``phi = x^2 + y^2 - R^2`` with ``Phi_q = 2 q^T`` and ``gamma_terms = 2 v.v``."""
    return HolonomicConstraint(
        phi=lambda t, q: np.array([q @ q - RADIUS**2]),
        jacobian=lambda t, q: 2.0 * q[None, :],
        gamma_terms=lambda t, q, v: np.array([2.0 * v @ v]),
        c=c,
        k=k,
    )


def gravity(mass):
    return lambda t, q, v: np.array([0.0, -mass * GRAVITY])


def test_circle_error_law_holds_at_random_states(rng):
    """phi'' + c phi' + k phi = 0 to round-off, phi'' from the definition 2 q.q'' + 2 v.v."""
    c, k, mass = 2.0, 5.0, 1.7
    constraint = circle(c, k)
    for _ in range(50):
        q, v = rng.normal(size=2) * 2.0, rng.normal(size=2) * 3.0
        A, b = stack([constraint], 0.0, q, v)
        qdd = uk_force(A, b, M=np.full(2, mass), F=gravity(mass)(0.0, q, v)).acceleration
        phi, rate = q @ q - RADIUS**2, 2.0 * q @ v
        law = 2.0 * q @ qdd + 2.0 * v @ v + c * rate + k * phi
        scale = abs(2.0 * q @ qdd) + 2.0 * v @ v + c * abs(rate) + k * abs(phi)
        assert abs(law) < 1e-14 * scale


def test_circle_offset_start_returns_with_linear_error_dynamics():
    """Start off the circle (radius 1.2, moving outwards); phi(t) follows the damped solution."""
    c, k, mass = 2.0, 5.0, 1.7
    q0, v0 = np.array([1.2, 0.0]), np.array([0.3, 1.5])
    rhs = closed_loop([circle(c, k)], np.full(2, mass), gravity(mass))
    times = np.linspace(0.0, 8.0, 41)
    sol = solve_ivp(rhs, (0, 8), np.r_[q0, v0], 'DOP853', times, rtol=1e-12, atol=1e-14)
    assert sol.success
    phi = np.sum(sol.y[:2] ** 2, axis=0) - RADIUS**2
    expected = damped_solution(times, q0 @ q0 - RADIUS**2, 2.0 * q0 @ v0, c, k)
    np.testing.assert_allclose(phi, expected, rtol=0, atol=1e-10)
    assert abs(phi[-1]) < 1e-3 * abs(phi[0])  # back on the manifold


def test_time_varying_circle_uses_phi_t_and_gamma_terms():
    """Radius R(t) = 1 + 0.3 sin(t): phi = |q|^2 - R^2, phi_t = -2 R R',
    gamma_terms = 2 v.v - 2 (R'^2 + R R''). phi(t), evaluated from q(t) and R(t) alone,
    must follow the damped solution."""
    c, k, mass = 1.0, 4.0, 1.0

    def R(t):
        return 1.0 + 0.3 * np.sin(t), 0.3 * np.cos(t), -0.3 * np.sin(t)

    constraint = HolonomicConstraint(
        phi=lambda t, q: np.array([q @ q - R(t)[0] ** 2]),
        jacobian=lambda t, q: 2.0 * q[None, :],
        gamma_terms=lambda t, q, v: np.array([2 * v @ v - 2 * (R(t)[1] ** 2 + R(t)[0] * R(t)[2])]),
        phi_t=lambda t, q: np.array([-2.0 * R(t)[0] * R(t)[1]]),
        c=c,
        k=k,
    )
    q0, v0 = np.array([0.0, 0.9]), np.array([-1.0, 0.2])
    phi0 = q0 @ q0 - 1.0
    rate0 = 2 * q0 @ v0 - 2 * R(0.0)[0] * R(0.0)[1]
    np.testing.assert_allclose(constraint.error_rate(0.0, q0, v0), [rate0])
    rhs = closed_loop([constraint], np.full(2, mass), gravity(mass))
    times = np.linspace(0.0, 6.0, 31)
    sol = solve_ivp(rhs, (0, 6), np.r_[q0, v0], 'DOP853', times, rtol=1e-12, atol=1e-14)
    phi = np.sum(sol.y[:2] ** 2, axis=0) - R(times)[0] ** 2
    np.testing.assert_allclose(phi, damped_solution(times, phi0, rate0, c, k), atol=1e-10)


def test_linear_constraint_tracks_a_moving_target(rng):
    """Three masses on springs; q0 - q1 must follow r(t) = 0.5 sin(2t), q2 = 0.2."""
    # c = k = 4 is critically damped: e(t) = (e0 + (e0' + 2 e0) t) exp(-2 t)
    constraint = LinearConstraint(
        [[1.0, -1.0, 0.0], [0.0, 0.0, 1.0]],
        target=lambda t: np.array([0.5 * np.sin(2 * t), 0.2]),
        target_dot=lambda t: np.array([np.cos(2 * t), 0.0]),
        target_ddot=lambda t: np.array([-2.0 * np.sin(2 * t), 0.0]),
        c=4.0,
        k=4.0,
    )
    stiffness = np.array([[2.0, -1.0, 0.0], [-1.0, 2.0, -1.0], [0.0, -1.0, 2.0]])
    masses = np.array([1.0, 2.0, 0.5])
    q0, v0 = np.array([0.3, 0.0, -0.1]), np.array([0.0, 0.5, 0.0])
    e0 = constraint.error(0.0, q0)
    rate0 = constraint.error_rate(0.0, q0, v0)
    rhs = closed_loop([constraint], masses, lambda t, q, v: -stiffness @ q)
    times = np.linspace(0.0, 5.0, 26)
    sol = solve_ivp(rhs, (0, 5), np.r_[q0, v0], 'DOP853', times, rtol=1e-12, atol=1e-14)
    error = np.array([constraint.error(t, sol.y[:3, i]) for i, t in enumerate(times)]).T
    expected = (e0[:, None] + (rate0 + 2 * e0)[:, None] * times) * np.exp(-2 * times)
    np.testing.assert_allclose(error, expected, atol=1e-10)


def test_linear_constraint_with_constant_target():
    constraint = LinearConstraint([1.0, 1.0], target=2.0, c=1.0, k=2.0)
    A, b = constraint.rows(0.0, np.array([0.5, 1.0]), np.array([1.0, 0.0]))
    np.testing.assert_array_equal(A, [[1.0, 1.0]])
    np.testing.assert_allclose(b, [-1.0 * 1.0 - 2.0 * (1.5 - 2.0)])


# -- nonholonomic --------------------------------------------------------------------------------


def test_speed_constraint_decays_exponentially():
    """psi = (|v|^2 - s^2)/2 with an anisotropic spring force: psi(t) = psi0 exp(-gamma t)."""
    speed, gamma = 1.0, 0.7
    constraint = NonholonomicConstraint(
        psi=lambda t, q, v: np.array([0.5 * (v @ v - speed**2)]),
        velocity_jacobian=lambda t, q, v: v[None, :],
        gamma=gamma,
    )
    stiffness = np.diag([1.0, 3.0, 0.5])
    masses = np.array([1.0, 0.5, 2.0])
    q0, v0 = np.array([1.0, 0.0, -0.5]), np.array([0.2, 1.5, 0.4])
    rhs = closed_loop([constraint], masses, lambda t, q, v: -stiffness @ q)
    times = np.linspace(0.0, 10.0, 21)
    sol = solve_ivp(rhs, (0, 10), np.r_[q0, v0], 'DOP853', times, rtol=1e-12, atol=1e-14)
    psi = 0.5 * (np.sum(sol.y[3:] ** 2, axis=0) - speed**2)
    np.testing.assert_allclose(psi, psi[0] * np.exp(-gamma * times), rtol=1e-8, atol=1e-13)


def test_knife_edge_uses_the_drift_term():
    """psi = v_x sin(th) - v_y cos(th) (no sideways slip): A = [sin, -cos, 0],
    drift = (v_x cos(th) + v_y sin(th)) v_th. The turning rate is driven by a torque."""
    gamma = 1.3
    constraint = NonholonomicConstraint(
        psi=lambda t, q, v: np.array([v[0] * np.sin(q[2]) - v[1] * np.cos(q[2])]),
        velocity_jacobian=lambda t, q, v: np.array([[np.sin(q[2]), -np.cos(q[2]), 0.0]]),
        drift=lambda t, q, v: np.array([(v[0] * np.cos(q[2]) + v[1] * np.sin(q[2])) * v[2]]),
        gamma=gamma,
    )
    masses = np.array([2.0, 2.0, 0.3])
    push = lambda t, q, v: np.array([1.0, 0.0, 0.4 * np.cos(t)])  # noqa: E731
    q0, v0 = np.zeros(3), np.array([0.5, 0.8, 1.0])
    psi0 = constraint.error(0.0, q0, v0)[0]
    rhs = closed_loop([constraint], masses, push)
    times = np.linspace(0.0, 6.0, 25)
    sol = solve_ivp(rhs, (0, 6), np.r_[q0, v0], 'DOP853', times, rtol=1e-12, atol=1e-14)
    psi = [constraint.error(t, sol.y[:3, i], sol.y[3:, i])[0] for i, t in enumerate(times)]
    np.testing.assert_allclose(psi, psi0 * np.exp(-gamma * times), rtol=1e-8, atol=1e-13)


# -- the lattice energy objective (spec §2.5) ---------------------------------------------------


class QuarticChain:
    """Fixed-fixed chain with springs u(x) = a x^2/2 + b x^4/4 (FPU-beta), built here so the
    test does not depend on the lattice package."""

    def __init__(self, rng: np.random.Generator, n: int):
        self.masses = rng.uniform(0.5, 1.5, n)
        self.a = rng.uniform(0.5, 1.5, n + 1)
        self.b = rng.uniform(0.5, 1.5, n + 1)

    def stretch(self, q):
        return np.diff(np.concatenate([[0.0], q, [0.0]]))

    def energy(self, q, v):
        x = self.stretch(q)
        return 0.5 * np.sum(self.masses * v * v) + np.sum(self.a * x**2 / 2 + self.b * x**4 / 4)

    def force(self, t, q, v):
        x = self.stretch(q)
        tension = self.a * x + self.b * x**3
        return tension[1:] - tension[:-1]  # -dU/dq


def test_chain_force_is_minus_the_gradient(rng):
    chain = QuarticChain(rng, 6)
    q, zero = rng.normal(size=6), np.zeros(6)
    step = 1e-6
    gradient = [
        (chain.energy(q + step * e, zero) - chain.energy(q - step * e, zero)) / (2 * step)
        for e in np.eye(6)
    ]
    np.testing.assert_allclose(chain.force(0.0, q, zero), -np.array(gradient), rtol=1e-7)


@pytest.mark.parametrize('actuated', [[0], [8], [3, 4], [0, 4, 8], list(range(9))])
def test_energy_objective_matches_closed_form(rng, actuated):
    """F_C = -alpha0 (H - H*) C^T C M q' (eq. 3.18), F_C[S_N] = 0, q'^T F_C = -gamma (H - H*)."""
    n, alpha0 = 9, 0.1
    chain = QuarticChain(rng, n)
    mass = MassMatrix.from_diagonal(chain.masses)
    unactuated = complement(n, actuated)
    for _ in range(20):
        q, v = rng.uniform(-2, 2, n), rng.uniform(-2, 2, n)
        h, h_star = chain.energy(q, v), rng.uniform(1.0, 40.0)
        constraints = energy_control_constraints(
            chain.energy, chain.force, mass, h_star, alpha0, actuated
        )
        A, b = stack(constraints, 0.0, q, v)
        assert A.shape == (n - len(actuated) + 1, n)
        result = uk_force(A, b, M=mass, F=chain.force(0.0, q, v))
        closed = np.zeros(n)
        closed[actuated] = -alpha0 * (h - h_star) * chain.masses[actuated] * v[actuated]
        scale = np.abs(closed).max()
        np.testing.assert_allclose(result.force, closed, rtol=0, atol=1e-10 * scale)
        assert np.abs(result.force[unactuated]).max(initial=0.0) <= 1e-13 * scale
        gamma = constraints[0].gamma(q, v)
        np.testing.assert_allclose(
            gamma, alpha0 * np.sum(chain.masses[actuated] * v[actuated] ** 2)
        )
        np.testing.assert_allclose(v @ result.force, -gamma * (h - h_star), rtol=1e-10)
        assert result.residual < 1e-12 * np.abs(b).max()


def test_energy_objective_with_arrays_equals_callables(rng):
    n = 5
    chain = QuarticChain(rng, n)
    q, v = rng.normal(size=n), rng.normal(size=n)
    force, energy = chain.force(0.0, q, v), chain.energy(q, v)
    by_callable = stack(
        energy_control_constraints(chain.energy, chain.force, chain.masses, 3.0, 0.2, [1, 2]),
        0.0,
        q,
        v,
    )
    by_value = stack(
        energy_control_constraints(energy, force, chain.masses, 3.0, 0.2, [1, 2]), 0.0, q, v
    )
    for left, right in zip(by_callable, by_value, strict=True):
        np.testing.assert_array_equal(left, right)


def test_energy_objective_with_dense_mass_keeps_its_invariants(rng):
    """Non-diagonal M: no closed form, but F_C[S_N] = 0 and q'^T F_C = -gamma (H - H*)."""
    n, alpha0, h_star = 5, 0.3, 2.0
    X = rng.normal(size=(n, n))
    M = X @ X.T + n * np.eye(n)
    stiffness = np.diag(np.full(n, 2.0)) - np.diag(np.ones(n - 1), 1) - np.diag(np.ones(n - 1), -1)

    def energy(q, v):
        return 0.5 * v @ M @ v + 0.5 * q @ stiffness @ q

    def force(t, q, v):
        return -stiffness @ q

    actuated = [1, 3]
    constraints = energy_control_constraints(energy, force, M, h_star, alpha0, actuated)
    for _ in range(10):
        q, v = rng.normal(size=n), rng.normal(size=n)
        A, b = stack(constraints, 0.0, q, v)
        result = uk_force(A, b, M=M, F=force(0.0, q, v))
        gamma = alpha0 * v[actuated] @ M[np.ix_(actuated, actuated)] @ v[actuated]
        np.testing.assert_allclose(constraints[0].gamma(q, v), gamma)
        np.testing.assert_allclose(v @ result.force, -gamma * (energy(q, v) - h_star), rtol=1e-10)
        assert np.abs(result.force[[0, 2, 4]]).max() < 1e-12 * np.abs(result.force).max()


def test_energy_follows_its_error_law_along_a_trajectory(rng):
    """d/dt ln|H - H*| = -gamma(t): with G(t) = int gamma dt integrated alongside,
    H(t) - H* = (H0 - H*) exp(-G(t)), with H evaluated from the state alone."""
    n, alpha0, h_star = 7, 0.1, 12.0
    chain = QuarticChain(rng, n)
    constraints = energy_control_constraints(
        chain.energy, chain.force, chain.masses, h_star, alpha0, [0, 1]
    )
    rhs_state = closed_loop(constraints, chain.masses, chain.force)

    def rhs(t, x):
        state = x[:-1]
        return np.append(rhs_state(t, state), constraints[0].gamma(state[:n], state[n:]))

    q0 = np.zeros(n)
    q0[3] = 1.0
    x0 = np.concatenate([q0, np.zeros(n), [0.0]])
    sol = solve_ivp(rhs, (0, 20), x0, 'DOP853', np.linspace(0, 20, 41), rtol=1e-11, atol=1e-13)
    h = np.array([chain.energy(x[:n], x[n : 2 * n]) for x in sol.y.T])
    h0 = chain.energy(q0, np.zeros(n))
    expected = (h0 - h_star) * np.exp(-sol.y[-1])
    np.testing.assert_allclose(h - h_star, expected, rtol=1e-8, atol=1e-10 * h_star)
    assert sol.y[-1, -1] > 1.0  # the control actually acted (energy moved a lot towards H*)


# -- stacking and validation ----------------------------------------------------------------------


def test_stack_concatenates_in_order(rng):
    q, v = rng.normal(size=3), rng.normal(size=3)
    first = LinearConstraint([1.0, 0.0, 0.0], k=1.0)
    second = LinearConstraint([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], c=2.0)
    A, b = stack([first, second], 0.0, q, v)
    np.testing.assert_array_equal(A, np.eye(3))
    np.testing.assert_allclose(b, [-q[0], -2.0 * v[1], -2.0 * v[2]])
    np.testing.assert_allclose(errors([first, second], 0.0, q, v), q)
    A, b = stack([], 0.0, q, v)
    assert A.shape == (0, 3) and b.shape == (0,)


def test_stack_rejects_a_constraint_with_wrong_width():
    wrong = NonholonomicConstraint(
        psi=lambda t, q, v: v[:1], velocity_jacobian=lambda t, q, v: np.ones((1, 2))
    )
    with pytest.raises(ValueError, match='NonholonomicConstraint'):
        stack([wrong], 0.0, np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match='`q` and `v`'):
        stack([], 0.0, np.zeros(3), np.zeros(2))


@pytest.mark.parametrize(
    ('build', 'message'),
    [
        (lambda: circle(-1.0, 1.0), '`c`'),
        (lambda: circle(1.0, np.nan), '`k`'),
        (lambda: HolonomicConstraint(1.0, lambda t, q: q, lambda t, q, v: q), '`phi`'),
        (
            lambda: NonholonomicConstraint(lambda t, q, v: v, lambda t, q, v: v, gamma=-0.1),
            '`gamma`',
        ),
        (lambda: LinearConstraint([1.0], target=np.sin), '`target_dot`'),
        (lambda: LinearConstraint([[np.inf]]), '`A_rows`'),
        (lambda: EnergyConstraint(1.0, np.zeros(3), np.ones(3), 0.0, 0.1, [0]), '`h_star`'),
        (lambda: EnergyConstraint(1.0, np.zeros(3), np.ones(3), 1.0, -0.1, [0]), '`alpha0`'),
        (lambda: EnergyConstraint(1.0, np.zeros(3), np.ones(3), 1.0, 0.1, [3]), '`actuated`'),
        (lambda: EnergyConstraint(1.0, np.zeros(3), np.ones(3), 1.0, 0.1, [1, 1]), '`actuated`'),
        (lambda: EnergyConstraint(1.0, np.zeros(3), np.ones(3), 1.0, 0.1, []), '`actuated`'),
        (lambda: EnergyConstraint(1.0, np.zeros(3), np.ones(3), 1.0, 0.1, [0.5]), '`actuated`'),
        (lambda: EnergyConstraint(1.0, np.zeros(3), -np.ones(3), 1.0, 0.1, [0]), '`masses`'),
        (lambda: NoControlConstraint([-1], np.ones(3), np.zeros(3)), '`unactuated`'),
        (lambda: NoControlConstraint([0], 1.0, np.zeros(3)), '`masses`'),
    ],
)
def test_invalid_constraint_parameters_name_the_argument(build, message):
    with pytest.raises(ValueError, match=message):
        build()

"""Generalized-alpha (issue 13): exact linear properties, second order on the beam, energy
with ρ∞ = 1, the Newton error, sample-and-hold and the law inside the residual."""

import math

import numpy as np
import pytest

from ucm_dynamics import band_kernels
from ucm_dynamics import generalized_alpha as ga
from ucm_dynamics.beam import BeamModel
from ucm_dynamics.beam.implicit import BeamSystem
from ucm_dynamics.beam.tangent import dense_to_banded
from ucm_dynamics.integrators import (
    IntegratorConfig,
    integrate,
    integrate_implicit,
    step_interval,
    step_interval_implicit,
)
from ucm_dynamics.system import MassOperator


class Chain(ga.ImplicitSystem):
    """Linear spring-mass system M q̈ = f − K q (an `ImplicitSystem` with a dense band)."""

    def __init__(self, M, K, f=None):
        self.M = np.atleast_2d(np.asarray(M, dtype=float))
        self.K = np.atleast_2d(np.asarray(K, dtype=float))
        self.f = np.zeros(self.M.shape[0]) if f is None else np.asarray(f, dtype=float)
        self.bandwidth = self.M.shape[0] - 1
        self.mass = MassOperator.banded(
            dense_to_banded(self.M, self.bandwidth),
            apply=lambda x: self.M @ x,
            solve=lambda rhs: np.linalg.solve(self.M, rhs),
        )

    @classmethod
    def springs(cls, masses, stiffnesses):
        """Masses in a row, spring i between mass i − 1 (or the wall) and mass i."""
        n = len(masses)
        K = np.zeros((n, n))
        for i, k in enumerate(stiffnesses):
            K[i, i] += k
            if i > 0:
                K[i - 1, i - 1] += k
                K[i - 1, i] -= k
                K[i, i - 1] -= k
        return cls(np.diag(masses), K)

    def energy(self, q, v):
        return 0.5 * v @ self.M @ v + 0.5 * q @ self.K @ q - self.f @ q

    def force(self, t, q, v):
        return self.f - self.K @ q

    def tangent_banded(self, t, q, v):
        return dense_to_banded(self.K, self.bandwidth)


# --- exact properties on linear systems ---------------------------------------------------


def test_coefficients_of_chung_hulbert():
    c = ga.AlphaCoefficients.from_rho_inf(1.0)
    assert (c.alpha_m, c.alpha_f, c.gamma, c.beta) == (0.5, 0.5, 0.5, 0.25)  # trapezoidal
    for rho in (0.0, 0.3, 0.9):
        c = ga.AlphaCoefficients.from_rho_inf(rho)
        assert c.gamma == pytest.approx(0.5 - c.alpha_m + c.alpha_f)  # second order
        assert c.beta == pytest.approx(0.25 * (0.5 + c.gamma) ** 2)  # unconditional stability


def test_trapezoidal_rule_has_its_exact_discrete_phase():
    """ρ∞ = 1 on q̈ = −ω² q from (1, 0): q_n = cos(n θ), tan(θ/2) = ω h/2 exactly."""
    omega, h = 3.0, 0.7
    system = Chain([1.0], [omega**2])
    run = integrate_implicit(
        system, (0.0, 50 * h), [1.0], [0.0], dt=h, rho_inf=1.0, record_period=h
    )
    theta = 2.0 * math.atan(omega * h / 2.0)
    np.testing.assert_allclose(run.q[:, 0], np.cos(theta * np.arange(51)), rtol=0, atol=1e-13)


@pytest.mark.parametrize('rho_inf', [0.0, 0.5, 0.9, 1.0])
def test_spectral_radius_at_infinite_frequency_is_rho_inf(rho_inf):
    """The one-step map of (q, v, a) at ω h = 1e6 has all three eigenvalues near −ρ∞."""
    system = Chain([1.0], [1e12])
    stepper = ga.GeneralizedAlpha(system, rho_inf, 1e-12)
    A = np.zeros((3, 3))
    for j, e in enumerate(np.eye(3)):
        state = ga._State(0.0, e[:1].copy(), e[1:2].copy(), e[2:3].copy(), -1e12 * e[:1])
        new = stepper.step(state, 1.0)
        A[:, j] = [new.q[0], new.v[0], new.a[0]]
    eigenvalues = np.linalg.eigvals(A)
    np.testing.assert_allclose(eigenvalues.real, -rho_inf, atol=1e-3)
    np.testing.assert_allclose(eigenvalues.imag, 0.0, atol=1e-3)


def test_rho_one_conserves_the_energy_of_a_linear_chain_to_the_tolerance():
    """Stiff and soft springs (ω h from 0.06 to 60): the trapezoidal rule keeps E exactly.
    Newton is exact after one correction (linear system, exact tangent); the next ones
    only remove round-off, which is ~1e-13 of the first (large: the stiff springs start
    with amplitude O(1), and the predictor is off by (ω h)² times that)."""
    system = Chain.springs([1.0, 2.0, 0.5, 1.0], [1.0, 1e4, 4e2, 1e6])
    rng = np.random.default_rng(1)
    q0, v0 = rng.standard_normal(4), rng.standard_normal(4)
    E0 = system.energy(q0, v0)
    run = integrate_implicit(
        system, (0.0, 30.0), q0, v0, dt=0.06, rho_inf=1.0, newton_tol=1e-10,
        record_period=0.6,
    )  # fmt: skip
    energies = np.array([system.energy(q, v) for q, v in zip(run.q, run.v, strict=True)])
    assert np.abs(energies - E0).max() <= 1e-10 * abs(E0)
    assert run.stats.max_iterations <= 3 and run.stats.factorizations == run.stats.refreshes
    # ρ∞ = 0.9 damps the stiff springs (ω h = 43, 60) and keeps the soft one (ω h = 0.06)
    damped = integrate_implicit(system, (0.0, 30.0), q0, v0, dt=0.06, rho_inf=0.9)
    assert system.energy(damped.q[-1], damped.v[-1]) < 0.5 * E0


# --- the beam -------------------------------------------------------------------------------


def _tip_spring(model, q_target, stiffness, damping):
    """u = −k (r_tip − r*) − c ṙ_tip on the tip position (and its low-rank Jacobian)."""
    i = model.free_index(model.params.n_elements, '1', 0)
    target = q_target[i : i + 3].copy()

    def law(t, q, v):
        u = np.zeros_like(q)
        u[i : i + 3] = -stiffness * (q[i : i + 3] - target) - damping * v[i : i + 3]
        return u

    def linearisation(t, q, v, K):
        U = np.zeros((q.size, 3))
        U[i : i + 3] = np.eye(3)
        return U, -stiffness * U, -damping * U

    return law, linearisation


@pytest.mark.parametrize('rho_inf', [0.9, 1.0])
@pytest.mark.parametrize('controlled', [False, True])
def test_second_order_on_the_beam(rho_inf, controlled):
    """Tip position after 0.02 s at h, h/2, h/4: successive differences shrink 4x.

    h = 4e-5 s resolves the shear modes the release excites (ω ~ 1e4 rad/s); the
    volumetric ones (ω_max = 7e5 rad/s, ω_max h = 28) are not, and need not be. With the
    tip spring-damper law evaluated inside the residual at the new state the order stays 2.
    """
    model = BeamModel.from_params(n_elements=4, backend='numba')
    q0, v0 = model.initial_state()
    law = _tip_spring(model, q0, 5.0, 0.5)[0] if controlled else None
    system = BeamSystem.of(model)
    tip = model.free_index(4, '1', 0)
    tips = [
        integrate_implicit(
            system, (0.0, 0.02), q0, v0, dt=h, rho_inf=rho_inf, newton_tol=1e-13, law=law
        ).q[-1, tip : tip + 3]
        for h in (4e-5, 2e-5, 1e-5)
    ]
    ratio = np.abs(tips[0] - tips[1]).max() / np.abs(tips[1] - tips[2]).max()
    assert 3.2 < ratio < 4.8


def test_newton_failure_is_one_line_with_time_step_residual_and_advice():
    model = BeamModel.from_params(n_elements=4, backend='numba')
    q0, v0 = model.initial_state()
    system = BeamSystem.of(model)
    with pytest.raises(ga.NewtonError) as info:  # a tolerance below round-off: never met
        integrate_implicit(system, (0.0, 1e-3), q0, v0, dt=1e-4, newton_tol=1e-30)
    message = str(info.value)
    assert '\n' not in message
    for part in ('t = 0.0001 s', 'step 0', 'dt = 0.0001 s', 'residual', 'use a smaller dt'):
        assert part in message
    # a stiff tip spring (k = 1e7 N/m > β' m_tip ~ 1e6 N/m at h = 1e-4 s) with its Jacobian
    # left out of S: the corrections grow, fresh factors do not help, Newton stops
    law, linearisation = _tip_spring(model, q0, 1e7, 0.0)
    with pytest.raises(ga.NewtonError, match=r'did not converge at t = 0\.0001 s .*smaller dt'):
        integrate_implicit(system, (0.0, 1e-3), q0, v0, dt=1e-4, law=law)
    # with its low-rank linearisation (Woodbury on the banded factor) it converges fast
    run = integrate_implicit(
        system, (0.0, 1e-3), q0, v0, dt=1e-4, law=law, law_linearisation=linearisation
    )
    assert run.stats.mean_iterations <= 3.0
    tip = model.free_index(4, '1', 0)
    assert np.abs(run.q[-1, tip : tip + 3] - q0[tip : tip + 3]).max() < 1e-6  # held there


def test_iteration_matrix_that_is_not_positive_definite_is_reported():
    system = Chain([1.0], [-1e9])  # an unstable spring, growth rate 3e4 1/s
    with pytest.raises(ga.NewtonError, match=r'not positive definite at t = 0\.01 s .*smaller dt'):
        integrate_implicit(system, (0.0, 1.0), [1.0], [0.0], dt=0.01)


def test_held_force_law_and_sample_and_hold_agree():
    """The compiled corrections (held u) and the Python ones (a law returning u) do the
    same arithmetic in two compilations, which may round differently by CPU target (seen
    under NUMBA_CPU_NAME=generic: 2.6e-14 apart): within 2 n newton_tol over n steps
    (`test_generalized_alpha_compiled`). One interval of step_interval_implicit is
    integrate_implicit (one path) bit for bit."""
    model = BeamModel.from_params(n_elements=6, backend='numba')
    q0, v0 = model.initial_state()
    system = BeamSystem.of(model)
    u = np.zeros(model.n_free)
    u[model.free_index(6, '1', 2)] = 0.05  # 50 mN up at the tip
    held = integrate_implicit(system, (0.0, 2e-3), q0, v0, dt=1e-4, u=u)
    by_law = integrate_implicit(system, (0.0, 2e-3), q0, v0, dt=1e-4, law=lambda t, q, v: u)
    bound = 2 * held.q.shape[0] * ga.DEFAULT_NEWTON_TOL
    np.testing.assert_allclose(held.q, by_law.q, rtol=0, atol=bound)
    np.testing.assert_allclose(held.v, by_law.v, rtol=0, atol=bound)
    config = IntegratorConfig('generalized_alpha', dt=1e-4)
    q1, v1, nfev = step_interval_implicit(system, 0.0, 2e-3, q0, v0, config, u=u)
    np.testing.assert_array_equal(q1, held.q[-1])
    np.testing.assert_array_equal(v1, held.v[-1])
    assert nfev == held.nfev
    # a carried cache: deterministic for the same sequence of intervals
    runs = []
    for _ in range(2):
        cache, q, v = ga.NewtonCache(), q0, v0
        for k in range(4):
            q, v, _ = step_interval_implicit(
                system, k * 1e-3, (k + 1) * 1e-3, q, v, config, u=u, cache=cache
            )
        runs.append(q)
    np.testing.assert_array_equal(runs[0], runs[1])


def test_newton_statistics_are_reported():
    model = BeamModel.from_params(n_elements=8, backend='numba')
    run = integrate_implicit(BeamSystem.of(model), (0.0, 0.01), *model.initial_state(), dt=1e-4)
    stats = run.stats
    assert stats.steps == run.nsteps == 100
    assert 2 <= stats.mean_iterations < 3 and stats.iterations + 1 == run.nfev
    assert 1 <= stats.full_refreshes <= stats.refreshes <= stats.factorizations


# --- configuration --------------------------------------------------------------------------


def test_configuration_and_validation():
    config = IntegratorConfig('generalized_alpha', dt=1e-4)
    assert (config.rho_inf, config.newton_tol) == (0.9, 1e-8)
    assert IntegratorConfig().rho_inf == 0.9  # the other methods ignore the new fields
    for kwargs, name in (
        ({'rho_inf': 1.5}, '`rho_inf` must lie in'),
        ({'rho_inf': -0.1}, '`rho_inf` must lie in'),
        ({'newton_tol': 0.0}, '`newton_tol` must be positive'),
        ({'dt': None}, '`dt` must be a positive step'),
    ):
        with pytest.raises(ValueError, match=name):
            IntegratorConfig('generalized_alpha', **{'dt': 1e-4, **kwargs})
    accel = lambda t, q, v: -q  # noqa: E731
    with pytest.raises(ValueError, match=r'use ucm_dynamics\.integrators\.integrate_implicit'):
        integrate(accel, (0.0, 1.0), [1.0], [0.0], method='generalized_alpha', dt=0.1)
    with pytest.raises(ValueError, match=r'use ucm_dynamics\.integrators\.step_interval_implicit'):
        step_interval(accel, 0.0, 1.0, np.ones(1), np.zeros(1), config)
    with pytest.raises(ValueError, match='either a held force `u` or a `law`'):
        integrate_implicit(Chain([1.0], [1.0]), (0, 1), [1], [0], dt=0.1, u=[0], law=accel)


def test_band_times_is_the_dense_product():
    rng = np.random.default_rng(6)
    A = rng.standard_normal((9, 9))
    A = A + A.T
    A[np.abs(np.subtract.outer(np.arange(9), np.arange(9))) > 2] = 0.0
    X = rng.standard_normal((9, 3))
    np.testing.assert_allclose(
        band_kernels.band_times(dense_to_banded(A, 2), X), A @ X, atol=1e-12
    )
    np.testing.assert_allclose(
        band_kernels.band_times(dense_to_banded(A, 2), X[:, 0]), A @ X[:, 0]
    )

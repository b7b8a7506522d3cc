"""Generalized-alpha in scenarios (issue 13): the fields, the routing of continuous and
sample-and-hold runs, the stop on a Newton failure, and the controlled Ex. 3 circle."""

import math

import numpy as np
import pytest
from test_generalized_alpha import Chain  # the linear spring chain (M q̈ = f − K q)

from ucm_dynamics import generalized_alpha as ga
from ucm_dynamics import scenarios
from ucm_dynamics.beam.implicit import BeamSystem, ImplicitUKLaw
from ucm_dynamics.beam.tangent import dense_to_banded
from ucm_dynamics.generalized_alpha import ImplicitSystem
from ucm_dynamics.integrators import (
    IntegratorConfig,
    implicit_system,
    integrate_implicit,
    step_interval_implicit,
)
from ucm_dynamics.scenarios import ScenarioError
from ucm_dynamics.simulate import simulate_scenario
from ucm_dynamics.system import MassOperator

ALPHA = ['integrator.method=generalized_alpha', 'integrator.dt=1e-4']
SMALL = ['beam.n_elements=4', 'run.duration=0.01', 'run.record_period=1e-3']


def _record(scenario, **kwargs):
    rows = []

    def recorder(t, q, v, u):
        rows.append((t, q.copy(), v.copy(), u.copy()))

    stats = simulate_scenario(scenario, recorder=recorder, **kwargs)
    return rows, stats


def test_fields_reach_the_integrator_config_and_are_checked():
    sc = scenarios.load(
        'beam_30_sri',
        [*ALPHA, 'integrator.rho_inf=1', 'integrator.newton_tol=1e-9',
         'integrator.max_iterations=4'],
    )  # fmt: skip
    assert sc.integrator == IntegratorConfig(
        'generalized_alpha', 1e-4, rho_inf=1.0, newton_tol=1e-9, max_iterations=4
    )
    assert scenarios.load('beam_30_sri').integrator.rho_inf == ga.DEFAULT_RHO_INF
    for item, name in (
        ('integrator.rho_inf=1.5', '`integrator.rho_inf` must lie in [0.0, 1.0]'),
        ('integrator.newton_tol=0', '`integrator.newton_tol` must lie in'),
        ('integrator.max_iterations=0', '`integrator.max_iterations` must lie in'),
    ):
        with pytest.raises(ScenarioError, match=name.replace('[', r'\[').replace('.', r'\.')):
            scenarios.load('beam_30_sri', [*ALPHA, item])
    with pytest.raises(ScenarioError, match=r'`integrator\.dt` must be a positive step'):
        scenarios.load('beam_30_sri', [ALPHA[0], 'integrator.dt=null'])


@pytest.mark.parametrize('name', ['ex1_homogeneous', 'gyro_ex1_sine_chain'])
def test_plants_without_an_implicit_system_refuse_the_method_in_one_line(name):
    with pytest.raises(ScenarioError) as info:
        scenarios.load(name, ['integrator.method=generalized_alpha', 'integrator.dt=1e-3'])
    message = str(info.value)
    assert '\n' not in message and message.startswith('`integrator.method` must be one of')
    # and the generic seam says the same of a model that is not an implicit system
    lattice = scenarios.load('ex1_homogeneous')
    with pytest.raises(ValueError, match=r"`integrator\.method` 'generalized_alpha' needs"):
        implicit_system(lattice.model)


def test_continuous_scenario_run_is_integrate_implicit_and_reports_newton():
    sc = scenarios.load('beam_30_sri', [*ALPHA, *SMALL, 'integrator.rho_inf=1'])
    notes = []
    rows, stats = _record(sc, on_step=lambda t, h, *note: notes.extend(note))
    run = integrate_implicit(
        BeamSystem.of(sc.model), (0.0, 0.01), sc.q0, sc.v0, dt=1e-4, rho_inf=1.0,
        record_period=1e-3,
    )  # fmt: skip
    assert [r[0] for r in rows] == list(run.t)
    np.testing.assert_array_equal(np.array([r[1] for r in rows]), run.q)
    np.testing.assert_array_equal(np.array([r[2] for r in rows]), run.v)
    assert stats.nfev == run.nfev
    assert notes[-1] == run.stats.summary() and 'Newton corrections/step' in notes[-1]


def test_sample_and_hold_goes_through_step_interval_implicit_bit_for_bit():
    sc = scenarios.load('beam_ctrl_ex3_circle_stabilised', [*ALPHA, 'run.duration=0.004'])
    rows, stats = _record(sc, control_period=1e-3)
    assert stats.ticks == 4
    system, config = BeamSystem.of(sc.model), sc.integrator
    q, v = sc.q0, sc.v0
    for k, (t, q_rec, v_rec, _) in enumerate(rows):
        np.testing.assert_array_equal(q_rec, q)
        np.testing.assert_array_equal(v_rec, v)
        if k < 4:
            u = sc.law(t, q, v)
            q, v, _ = step_interval_implicit(system, t, t + 1e-3, q, v, config, u=u)
    assert np.abs(rows[-1][3]).max() > 0.1  # a control force was held


def test_newton_failure_stops_the_run_after_the_instants_reached():
    sc = scenarios.load(
        'beam_30_sri',
        ['integrator.method=generalized_alpha', 'integrator.dt=1e-3',
         'integrator.max_iterations=1', 'run.duration=0.1'],
    )  # fmt: skip
    rows = []
    with pytest.raises(ga.NewtonError) as info:
        simulate_scenario(sc, recorder=lambda t, q, v, u: rows.append(t))
    message = str(info.value)
    assert '\n' not in message
    for part in ('did not converge at t = ', '(step ', 'residual', 'use a smaller dt',
                 'max_iterations = 1'):  # fmt: skip
        assert part in message
    failed_at = float(message.split('at t = ')[1].split(' s')[0])
    assert rows and rows[-1] < failed_at <= rows[-1] + 1e-3 + 1e-12  # nothing past the failure


class TrackedRows(ImplicitSystem):
    """ÿ = r̈ − c (ẏ − ṙ) − k (y − r) per row: what A_f f of the controlled beam obeys
    (an `ImplicitSystem` with M = 1; its ∂/∂ẏ is left out of S, as the beam's is)."""

    bandwidth = 2
    mass = MassOperator.banded(dense_to_banded(np.eye(3), 2), solve=lambda rhs: rhs)

    def __init__(self, target, c, k):
        self.target, self.c, self.k = target, c, k

    def force(self, t, y, v):
        r, r_dot, r_ddot = self.target(t)
        return r_ddot - self.c * (v - r_dot) - self.k * (y - r)

    def tangent_banded(self, t, y, v):
        return dense_to_banded(self.k * np.eye(3), 2)


def test_controlled_circle_meets_its_constraints_to_the_newton_tolerance():
    """Ex. 3 (tip on the circle x = L, y = R sin ωt, z = R cos ωt, φ̈ + 160 φ̇ + 6400 φ = 0).

    At every step the converged residual holds the UK law at the new state, so A_f f̈ = b_f
    there and the tip coordinates y = A_f f follow generalized-alpha applied to the linear
    error equation, step for step. That scalar run (an independent, 3-coordinate system)
    must agree with the 360-coordinate beam to the Newton tolerance, not to the
    integrator's truncation error, which is 1e3x larger here.
    """
    sc = scenarios.load('beam_ctrl_ex3_circle_stabilised')
    law = ImplicitUKLaw(sc.law)
    tol, dt, T = 1e-10, 5e-5, 0.006
    beam = integrate_implicit(
        BeamSystem.of(sc.model), (0.0, T), sc.q0, sc.v0, dt=dt, newton_tol=tol, law=law,
        law_linearisation=law.linearisation, law_from_force=law.from_force, record_period=1e-3,
    )  # fmt: skip
    R, w, L = 0.05, 200.0, 0.35

    def target(t):
        s, c = math.sin(w * t), math.cos(w * t)
        return (np.array([L, R * s, R * c]), np.array([0.0, R * w * c, -R * w * s]),
                np.array([0.0, -R * w * w * s, -R * w * w * c]))  # fmt: skip

    rows = sc.law._selection
    y0, v0 = sc.q0[rows], sc.v0[rows]
    _, phi0, _ = sc.law.constraint_error(0.0, sc.q0, sc.v0)
    np.testing.assert_allclose(phi0, y0 - target(0.0)[0], atol=1e-15)  # the same circle
    scalar = integrate_implicit(
        TrackedRows(target, 160.0, 6400.0), (0.0, T), y0, v0, dt=dt, newton_tol=1e-14,
        record_period=1e-3,
    )  # fmt: skip
    difference = np.abs(beam.q[:, rows] - scalar.q).max()
    assert difference < 50 * tol
    # the constraint error itself is nowhere near zero yet (it decays as (1 + 80 t) e^(-80 t))
    _, phi, _ = sc.law.constraint_error(beam.t[-1], beam.q[-1], beam.v[-1])
    assert 0.01 < np.abs(phi).max() < 0.05
    # Newton with the exact low-rank Jacobian of the law: 10.3 corrections per step before
    # the rank-3 Woodbury correction was fixed, 4.7 now (one correction with the last
    # factor, a refresh at that iterate, then quadratic convergence)
    assert beam.stats.mean_iterations < 5.5


def test_low_rank_jacobian_of_several_columns_makes_newton_exact_on_a_linear_system():
    """A spring chain with a dense rank-3 feedback u = −U (Vqᵀ q + Vvᵀ v): with the
    exact Woodbury-corrected S every step converges in one correction (the second one, the
    check, is at round-off), whatever the factor's age."""
    rng = np.random.default_rng(3)
    n = 8
    chain = Chain.springs(rng.uniform(1.0, 2.0, n), rng.uniform(1e3, 1e4, n))
    U, Vq, Vv = (rng.standard_normal((n, 3)) for _ in range(3))
    U *= 30.0

    def law(t, q, v):
        return -U @ (Vq.T @ q + Vv.T @ v)

    def linearisation(t, q, v, K):
        return -U, Vq, Vv

    run = integrate_implicit(
        chain, (0.0, 0.05), rng.standard_normal(n), np.zeros(n), dt=1e-3, newton_tol=1e-9,
        law=law, law_linearisation=linearisation,
    )  # fmt: skip
    assert run.stats.max_iterations == 2 and run.stats.forced_refreshes == 0
    assert np.all(np.isfinite(run.q))

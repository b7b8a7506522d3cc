"""Lattice physics: energies of the thesis, forces as energy gradients, conservation,
closed-form vs general UK control, actuator placement (lattice spec §2, §5.1)."""

import numpy as np
from oracles import lattice_potentials as potentials
import pytest

from ucm_dynamics import scenarios
from ucm_dynamics.integrators import integrate
from ucm_dynamics.lattice import (
    EnergyLaw,
    Lattice,
    draw_mixed_lattice,
    energy_constraint_matrices,
    energy_control_force,
    energy_control_force_uk,
    springs,
)
from ucm_dynamics.simulate import simulate_scenario


@pytest.mark.parametrize(
    ('name', 'h0'),
    [('ex1_homogeneous', 36.27065), ('ex3_homogeneous', 149.44115), ('ex5_fpu', 12.0)],
)
def test_initial_energies_of_the_thesis(name, h0):
    sc = scenarios.load(name)
    assert sc.model.energy(sc.q0, sc.v0) == pytest.approx(h0, abs=1e-4)


@pytest.mark.parametrize('kind', potentials.KINDS)
def test_tension_is_derivative_of_potential(kind):
    x = np.linspace(-1.3, 1.3, 41)
    a, b = 1.3, 0.7
    h = 1e-6
    numeric = potentials.potential(kind, x + h, a, b) - potentials.potential(kind, x - h, a, b)
    numeric /= 2 * h
    assert np.allclose(potentials.tension(kind, x, a, b), numeric, rtol=1e-7, atol=1e-8)
    assert potentials.potential(kind, np.array([0.0]), a, b)[0] == 0.0
    assert np.all(potentials.potential(kind, x[x != 0], a, b) > 0)  # strictly convex, min 0
    stiff_numeric = potentials.tension(kind, x + h, a, b) - potentials.tension(kind, x - h, a, b)
    assert np.allclose(
        potentials.stiffness(kind, x, a, b), stiff_numeric / (2 * h), rtol=1e-6, atol=1e-7
    )


def random_mixed_lattice(seed, n=13, boundary='fixed-fixed'):
    rng = np.random.default_rng(seed)
    return Lattice(boundary=boundary, **draw_mixed_lattice(rng, n, boundary)), rng


@pytest.mark.parametrize('boundary', ['fixed-fixed', 'fixed-free'])
def test_force_is_minus_energy_gradient(boundary):
    lat, rng = random_mixed_lattice(3, boundary=boundary)
    q = rng.uniform(-0.8, 0.8, lat.n)
    h = 1e-6
    grad = np.array(
        [
            (lat.potential_energy(q + h * e) - lat.potential_energy(q - h * e)) / (2 * h)
            for e in np.eye(lat.n)
        ]
    )
    assert np.allclose(lat.force(q), -grad, rtol=1e-7, atol=1e-8)


def test_uncontrolled_lattice_conserves_energy_to_integrator_tolerance():
    sc = scenarios.load('ex6_mixed', {'control.law': 'none'})
    lat = sc.model
    drift = {}
    for rtol in (1e-8, 1e-11):
        traj = integrate(
            lambda t, q, v: lat.accel(t, q, v),
            (0, 30),
            sc.q0,
            sc.v0,
            rtol=rtol,
            atol=rtol * 1e-3,
            record_period=1.0,
        )
        energy = np.array([lat.energy(q, v) for q, v in zip(traj.q, traj.v, strict=True)])
        drift[rtol] = np.max(np.abs(energy / energy[0] - 1))
    assert drift[1e-11] < 1e-9
    assert drift[1e-11] < drift[1e-8] / 30  # the drift is the integrator's, not the model's


def test_verlet_and_rk4_agree_with_adaptive():
    sc = scenarios.load('ex1_homogeneous', {'control.law': 'none'})
    lat = sc.model

    def acc(t, q, v):
        return lat.accel(t, q, v)

    ref = integrate(acc, (0, 5), sc.q0, sc.v0)
    verlet = integrate(acc, (0, 5), sc.q0, sc.v0, method='verlet', dt=1e-3)
    rk4 = integrate(acc, (0, 5), sc.q0, sc.v0, method='rk4', dt=1e-3)
    scale = np.max(np.abs(ref.q[-1]))
    assert np.max(np.abs(rk4.q[-1] - ref.q[-1])) / scale < 1e-9
    assert np.max(np.abs(verlet.q[-1] - ref.q[-1])) / scale < 1e-4
    # Verlet is second order: halving dt quarters the error
    verlet2 = integrate(acc, (0, 5), sc.q0, sc.v0, method='verlet', dt=5e-4)
    ratio = np.max(np.abs(verlet.q[-1] - ref.q[-1])) / np.max(np.abs(verlet2.q[-1] - ref.q[-1]))
    assert 3.5 < ratio < 4.5


def test_closed_form_equals_general_uk_solver_on_random_states():
    for seed in range(20):
        lat, rng = random_mixed_lattice(seed, boundary=('fixed-fixed', 'fixed-free')[seed % 2])
        q = rng.uniform(-1, 1, lat.n)
        v = rng.uniform(-1, 1, lat.n)
        act = np.sort(rng.choice(lat.n, size=1 + seed % 4, replace=False))
        h_star, alpha0 = rng.uniform(0.5, 20), rng.uniform(0.01, 1)
        closed = energy_control_force(lat, q, v, h_star, alpha0, act)
        general = energy_control_force_uk(lat, q, v, h_star, alpha0, act)
        assert np.linalg.norm(general - closed) <= 1e-10 * np.linalg.norm(closed)
        # invariants of spec §2.5
        gamma = alpha0 * np.dot(lat.masses[act], v[act] ** 2)
        h = lat.energy(q, v)
        assert np.dot(v, closed) == pytest.approx(-gamma * (h - h_star), rel=1e-12)
        unact = np.setdiff1d(np.arange(lat.n), act)
        assert np.all(closed[unact] == 0)
        # and the constrained acceleration satisfies A q'' = b
        A, b = energy_constraint_matrices(lat, q, v, h_star, alpha0, act)
        assert np.allclose(A @ lat.accel(0, q, v, closed), b, rtol=1e-10, atol=1e-10)


def run_energy(name, duration, overrides=None):
    sc = scenarios.load(
        name, {'run.duration': duration, 'run.record_period': 0.05, **(overrides or {})}
    )
    times, energy = [], []

    def rec(t, q, v, u):
        times.append(t)
        energy.append(sc.model.energy(q, v))

    simulate_scenario(sc, duration, recorder=rec)
    return sc, np.array(times), np.array(energy)


def test_appendix_f_counterexample_never_moves_energy():
    sc, _, energy = run_energy('appf_counterexample', 50.0)
    # the invariant set is unstable, so round-off grows slowly; the valid set moves H by 1.1
    assert np.max(np.abs(energy - energy[0])) < 1e-7
    assert sc.data['control']['h_star'] == pytest.approx(2 * energy[0], rel=1e-5)


def test_appendix_f_valid_set_reaches_target():
    sc, _, energy = run_energy('appf_valid', 50.0)
    assert energy[-1] / sc.data['control']['h_star'] == pytest.approx(1.0, abs=1e-9)


@pytest.mark.parametrize(('q0', 'v0'), [(1.0, 0.0), (0.0, 6.0), (-2.0, 3.0)])
def test_sdof_toda_limit_cycle(q0, v0):
    _, _, energy = run_energy('sdof_toda', 40.0, {'initial.q': [q0], 'initial.v': [v0]})
    assert energy[-1] == pytest.approx(8.0, abs=1e-7)


def test_insufficient_placement_is_refused_with_a_clear_message():
    with pytest.raises(scenarios.ScenarioError, match='sufficient condition'):
        scenarios.load('appf_counterexample', {'control.insist': False})


def test_law_solvers_agree_inside_a_run():
    # A 21-mass FPU chain (the general solver costs ~1 ms a call) started with every mass
    # moving: while the actuated velocities are ~0 the pinv of eq. 3.15 divides round-off
    # by them, and the adaptive integrator would crawl through that noise.
    small = {'lattice.n': 21, 'initial.random_range': 0.5, 'control.actuators': [15, 16]}
    _, _, closed = run_energy('ex5_fpu', 8.0, small)
    _, _, general = run_energy('ex5_fpu', 8.0, {**small, 'control.solver': 'uk'})
    assert abs(closed[-1] - closed[0]) > 10.0  # the control did act
    assert np.max(np.abs(general - closed)) < 1e-6


@pytest.mark.parametrize(
    ('overrides', 'field'),
    [
        ({'lattice.masses': -1.0}, '`lattice.masses`'),
        ({'lattice.masses': [1.0] * 100 + [0.0]}, '`lattice.masses`'),
        ({'lattice.a': 0.0}, '`lattice.a`'),
        ({'lattice.b': -2.0}, '`lattice.b`'),
        ({'lattice.kinds': 9}, '`lattice.kinds`'),
        ({'control.actuators': [75, 102]}, '`control.actuators`'),
        ({'control.actuators': [0]}, '`control.actuators`'),
        ({'control.h_star': 0.0}, '`control.h_star`'),
        ({'control.h_star': -5.0}, '`control.h_star`'),
        ({'control.alpha0': 0.0}, '`control.alpha0`'),
        ({'initial.q': {}}, '`initial.q`'),
        ({'integrator.method': 'euler'}, '`integrator.method`'),
        ({'integrator.method': 'rk4'}, '`integrator.dt`'),
        ({'run.duration': 0.0}, '`run.duration`'),
        ({'lattice.boundary': 'periodic'}, '`lattice.boundary`'),
        ({'nonsense.key': 1}, '`nonsense.key`'),
    ],
)
def test_bad_input_names_the_parameter(overrides, field):
    with pytest.raises(scenarios.ScenarioError, match=field) as info:
        scenarios.load('ex1_homogeneous', overrides)
    assert '\n' not in str(info.value)


def test_energy_law_is_pure_and_validates():
    lat = scenarios.load('ex1_homogeneous').model
    with pytest.raises(ValueError, match=r'`control\.h_star`'):
        EnergyLaw(lat, -1.0, 0.1, np.array([74, 75]))
    with pytest.raises(ValueError, match='`actuators`'):
        EnergyLaw(lat, 150.0, 0.1, np.array([101]))


@pytest.mark.parametrize('boundary', ['fixed-fixed', 'fixed-free'])
def test_forces_and_energies_equal_the_numpy_oracle(boundary):
    """The compiled springs (`springs`, what every path of the plant runs) equal the numpy
    transcription of spec §2.2–2.4 to round-off, all seven families, both walls."""
    lat, rng = random_mixed_lattice(7, n=40, boundary=boundary)
    assert set(lat.kinds.tolist()) == set(springs.KINDS)
    for _ in range(5):
        q = rng.normal(0.0, 0.5, lat.n)
        v = rng.normal(0.0, 1.0, lat.n)
        force, energy = potentials.lattice_force_and_energy(lat, q, v)
        np.testing.assert_allclose(lat.force(q), force, rtol=1e-13, atol=1e-13 * abs(force).max())
        assert lat.energy(q, v) == pytest.approx(energy, rel=1e-13)


@pytest.mark.parametrize('boundary', ['fixed-fixed', 'fixed-free'])
def test_a_batch_of_states_is_row_by_row_the_single_states_bit_for_bit(boundary):
    """The embedded run's block writer relies on the rows' bits: the energies of a batch
    (k, n) are those of each state alone, -0.0, NaN and inf included."""
    lat, rng = random_mixed_lattice(7, boundary=boundary)
    q = rng.normal(0.0, 0.5, (4, lat.n))
    q[0, 0], q[0, -1], q[1, 2], q[2, -1] = -0.0, 0.0, np.nan, np.inf
    v = rng.normal(0.0, 1.0, (4, lat.n))
    with np.errstate(invalid='ignore'):
        batch = lat.energies(q, v)
        for i, (qi, vi) in enumerate(zip(q, v, strict=True)):
            one = lat.energies(qi, vi)
            for name, value in one.items():
                assert np.float64(value).tobytes() == batch[name][i].tobytes(), name

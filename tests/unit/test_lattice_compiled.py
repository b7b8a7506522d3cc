"""Compiled lattice: rhs equals the model + law, the compiled DOP853 takes scipy's steps
and reproduces Ex. 1 (lattice spec §2.3–2.6, §5.1)."""

import numpy as np
import pytest

from ucm_dynamics import scenarios
from ucm_dynamics.integrators import IntegratorConfig
from ucm_dynamics.lattice import EnergyLaw, Lattice, draw_mixed_lattice
from ucm_dynamics.lattice.compiled import (
    closed_loop_rhs,
    simulate_energy_control_dop853,
    supports,
)
from ucm_dynamics.simulate import simulate_continuous

EX1_HORIZON = 30.0


def mixed_lattice(seed, n, boundary):
    rng = np.random.default_rng(seed)
    return Lattice(boundary=boundary, **draw_mixed_lattice(rng, n, boundary)), rng


@pytest.mark.parametrize('boundary', ['fixed-fixed', 'fixed-free'])
@pytest.mark.parametrize('seed', range(4))
def test_rhs_equals_model_accel_with_law(boundary, seed):
    lat, rng = mixed_lattice(seed, 17, boundary)
    actuators = rng.choice(lat.n, size=3, replace=False)
    law = EnergyLaw(
        lat, h_star=rng.uniform(1, 5), alpha0=rng.uniform(0.05, 2), actuators=actuators
    )
    for _ in range(5):
        q = rng.uniform(-0.9, 0.9, lat.n)
        v = rng.uniform(-1.5, 1.5, lat.n)
        expected = np.concatenate((v, lat.accel(0.0, q, v, law(0.0, q, v))))
        got = closed_loop_rhs(lat, law, np.concatenate((q, v)))
        np.testing.assert_allclose(got, expected, rtol=1e-14, atol=1e-14 * np.abs(expected).max())
        # uncontrolled: the model's spring force alone
        free = closed_loop_rhs(lat, None, np.concatenate((q, v)))
        model = lat.accel(0.0, q, v)
        np.testing.assert_allclose(
            free[lat.n :], model, rtol=1e-14, atol=1e-15 * np.abs(model).max()
        )
        assert np.array_equal(free[: lat.n], v)


def test_every_spring_kind_is_covered():
    lat, _ = mixed_lattice(0, 17, 'fixed-fixed')
    assert set(lat.kinds.tolist()) == set(range(7))


def test_refuses_the_general_uk_solver_and_foreign_laws():
    lat, _ = mixed_lattice(1, 5, 'fixed-free')
    uk = EnergyLaw(lat, 2.0, 0.1, [0], solver='uk')
    assert not supports(uk)
    assert supports(None) and supports(EnergyLaw(lat, 2.0, 0.1, [0]))
    with pytest.raises(ValueError, match='`law`'):
        simulate_energy_control_dop853(lat, uk, np.ones(5), np.zeros(5), 1.0)
    with pytest.raises(ValueError, match='`duration`'):
        simulate_energy_control_dop853(lat, None, np.ones(5), np.zeros(5), -1.0)
    with pytest.raises(ValueError, match='`rtol`'):
        simulate_energy_control_dop853(lat, None, np.ones(5), np.zeros(5), 1.0, rtol=2.0)


def scipy_run(sc, q0, duration):
    rows = []

    def recorder(t, q, v, u):
        rows.append(np.concatenate(([t], q, v)))

    stats = simulate_continuous(
        sc.model,
        sc.law,
        q0,
        sc.v0,
        duration,
        IntegratorConfig('DOP853'),
        0.01,
        recorder,
    )
    rows = np.array(rows)
    n = sc.model.n
    return rows[:, 0], rows[:, 1 : n + 1], rows[:, n + 1 :], stats.nfev


@pytest.fixture(scope='module')
def ex1_runs():
    sc = scenarios.load('ex1_homogeneous')
    compiled = simulate_energy_control_dop853(
        sc.model, sc.law, sc.q0, sc.v0, EX1_HORIZON, 1e-10, 1e-13, 0.01
    )
    reference = scipy_run(sc, sc.q0, EX1_HORIZON)
    # the scipy path from q0 moved by one ulp in one entry: how far round-off alone
    # carries two runs of this (nearly chaotic) lattice apart
    nudged_q0 = sc.q0.copy()
    nudged_q0[50] = np.nextafter(nudged_q0[50], np.inf)
    nudged = scipy_run(sc, nudged_q0, EX1_HORIZON)
    return sc, compiled, reference, nudged


def test_ex1_agrees_with_the_scipy_path(ex1_runs):
    sc, (t, q, v, nfev), (t_ref, q_ref, v_ref, nfev_ref), (_, q_nud, v_nud, _) = ex1_runs
    assert np.array_equal(t, t_ref)
    # the same method and tolerances: the step-size control differs only by round-off (libm,
    # SIMD width and FMA contraction differ by CPU), so the step counts agree to within a
    # few percent, not exactly (36 of 12 041 evaluations apart on one AMD host)
    assert abs(nfev - nfev_ref) <= 0.02 * nfev_ref
    assert np.abs(q - q_ref).max() < 1e-8
    h, h_ref, h_nud = (
        sc.model.energies(a, b)['total'] for a, b in ((q, v), (q_ref, v_ref), (q_nud, v_nud))
    )
    early = t <= 10.0
    assert np.abs(h - h_ref)[early].max() < 1e-7
    # beyond, both differences are the lattice's own round-off amplification
    roundoff = np.abs(h_nud - h_ref).max()
    assert np.abs(h - h_ref).max() < 3 * roundoff + 1e-9
    assert np.abs(q - q_ref).max() < 3 * np.abs(q_nud - q_ref).max() + 1e-12


def test_ex1_onset_and_energy_of_the_thesis(ex1_runs):
    sc, (t, q, v, _), _, _ = ex1_runs
    h = sc.model.energies(q, v)['total']
    assert h[0] == pytest.approx(36.27065, abs=1e-4)
    force = -sc.law.alpha0 * (h - sc.law.h_star)[:, None] * v[:, sc.law.actuators]
    law_rows = np.array([sc.law(0.0, a, b) for a, b in zip(q[::97], v[::97], strict=True)])
    np.testing.assert_allclose(
        sc.law.batch(t[::97], q[::97], v[::97]), law_rows, rtol=1e-9, atol=1e-12
    )
    onset = t[np.argmax(np.abs(force).max(axis=1) > 1.0)]
    assert onset == pytest.approx(8.56, abs=1e-9)
    assert h[np.searchsorted(t, 25.0)] == pytest.approx(149.999984, abs=1e-5)


@pytest.mark.parametrize('boundary', ['fixed-fixed', 'fixed-free'])
def test_uncontrolled_mixed_lattice_conserves_energy(boundary):
    lat, rng = mixed_lattice(7, 20, boundary)
    q0 = rng.uniform(-0.8, 0.8, lat.n)
    v0 = rng.uniform(-0.8, 0.8, lat.n)
    t, q, v, _ = simulate_energy_control_dop853(lat, None, q0, v0, 20.0, 1e-10, 1e-13, 0.05)
    h = lat.energies(q, v)['total']
    assert t[-1] == 20.0
    drift = np.abs(h - h[0]).max() / h[0]
    assert drift < 1e-8
    # and it moved: the energy is shared out, not frozen
    assert np.abs(q[-1] - q0).max() > 0.1

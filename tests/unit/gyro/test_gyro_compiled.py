"""Compiled gyro closed loop: the rhs equals the model + law, the compiled DOP853 takes
scipy's steps, a trajectory that reaches a singularity is reported (spec §3.1-3.5)."""

from gyro_helpers import parts, random_system
import numpy as np
import pytest

from ucm_dynamics.gyro import (
    Coupling,
    Gyros,
    GyroSingularity,
    GyroSystem,
    NoControl,
    SyncLaw,
    compiled,
)
from ucm_dynamics.integrators import integrate

EPS = np.finfo(float).eps


@pytest.mark.parametrize('form', ['sleeping', 'non_sleeping'])
@pytest.mark.parametrize('seed', range(3))
def test_rhs_equals_model_accel_with_law(form, seed):
    system, q, v, rng = random_system(seed, form)
    law = SyncLaw(system, c=rng.uniform(0.5, 2), k=rng.uniform(1, 3))
    for _ in range(4):
        t = rng.uniform(0, 50)
        y = np.concatenate((q, v))
        free = system.accel(t, q, v)
        expected = np.concatenate((v, system.accel(t, q, v, law(t, q, v))))
        got = compiled.closed_loop_rhs(system, law, t, y)
        scale = np.abs(free).max()
        np.testing.assert_allclose(got, expected, rtol=0, atol=64 * EPS * scale)
        uncontrolled = compiled.closed_loop_rhs(system, None, t, y)
        np.testing.assert_allclose(uncontrolled[system.n :], free, rtol=0, atol=64 * EPS * scale)
        assert np.array_equal(uncontrolled[: system.n], v)
        q = q + rng.normal(0, 0.05, q.size)


def test_supports_only_the_closed_form():
    system, q, v, _ = random_system(0, 'sleeping')
    assert compiled.supports(system, SyncLaw(system))
    assert compiled.supports(system, None) and compiled.supports(system, NoControl(system.n))
    uk = SyncLaw(system, solver='uk')
    assert not compiled.supports(system, uk)
    assert compiled.simulate_fast(system, uk, q, v, 1.0) is None
    other, _, _, _ = random_system(1, 'sleeping')
    assert compiled.simulate_fast(system, SyncLaw(other), q, v, 1.0) is None
    assert compiled.simulate_fast(object(), None, q, v, 1.0) is None
    with pytest.raises(ValueError, match='`duration`'):
        compiled.simulate_fast(system, None, q, v, -1.0)
    with pytest.raises(ValueError, match='`rtol`'):
        compiled.simulate_fast(system, None, q, v, 1.0, rtol=2.0)


def test_ex1_agrees_with_the_scipy_path():
    system, q0, v0, law, _, _ = parts('gyro_ex1_sine_chain')
    horizon = 20.0
    t, q, v, nfev = compiled.simulate_fast(system, law, q0, v0, horizon, 1e-9, 1e-12, 0.01)
    reference = integrate(
        lambda t, q, v: system.accel(t, q, v, law(t, q, v)),
        (0.0, horizon),
        q0,
        v0,
        rtol=1e-9,
        atol=1e-12,
        record_period=0.01,
    )
    assert np.array_equal(t, reference.t)
    # the same method and tolerances: the step-size control differs only by round-off (libm,
    # SIMD width and FMA contraction differ by CPU), so the counts agree to a few percent
    assert abs(nfev - reference.nfev) <= 0.02 * reference.nfev
    # the closed loop is not chaotic (master periodic, errors decaying): the two stay close
    assert np.abs(q - reference.q).max() < 1e-8
    assert np.abs(v - reference.v).max() < 1e-7


def test_trajectory_through_a_singularity_is_reported():
    # non-sleeping form with p_phi = p_psi has no barrier at 0: the gyro swings through
    # θ = 0, where the non-sleeping equations are singular
    row = [1.0, 1.0, 0.1, 0.0, 0.0, 2.0, 2.0, 2.0]
    gyros = Gyros.from_sets('non_sleeping', [row])
    system = GyroSystem(gyros, gyros, Coupling.none(1))
    q0, v0 = np.array([0.5, 0.6]), np.array([-3.0, 0.2])
    with pytest.raises(
        GyroSingularity, match=r'^gyro `master` reached θ = -0.\d+ rad at t = 0.1'
    ) as info:
        compiled.simulate_fast(system, None, q0, v0, 5.0)
    assert info.value.gyro == 'master' and info.value.theta < 0 and 0.1 < info.value.t < 0.3
    # the scipy path: the guard as the driver's check at every record instant
    guard = system.guard(q0)
    with pytest.raises(GyroSingularity, match=r'gyro `master` reached θ = -0.\d+ rad'):
        integrate(
            lambda t, q, v: system.accel(t, q, v),
            (0.0, 5.0),
            q0,
            v0,
            rtol=1e-9,
            atol=1e-12,
            record_period=0.01,
            observer=lambda t, q, v: guard(t, q),
        )


def test_fast_run_refuses_a_singular_start():
    system, q, v, _ = random_system(0, 'non_sleeping')
    q = q.copy()
    q[1] = 0.0
    with pytest.raises(ValueError, match=r'gyro `slave1`: θ0 = 0.0 is at a singularity'):
        compiled.simulate_fast(system, None, q, v, 1.0)

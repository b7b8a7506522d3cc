"""Integrators against analytic solutions: harmonic oscillator, orders of convergence."""

import numpy as np
import pytest

from ucm_dynamics.integrators import IntegratorConfig, integrate, step_interval


def harmonic(t, q, v):
    return -q


def damped(t, q, v):
    """q'' = -q - 0.2 q' (velocity-dependent, exercises the Verlet velocity predictor)."""
    return -q - 0.2 * v


def damped_exact(t):
    wd = np.sqrt(1 - 0.01)
    return np.exp(-0.1 * t) * (np.cos(wd * t) + 0.1 / wd * np.sin(wd * t))


@pytest.mark.parametrize(
    ('method', 'accel', 'exact', 'order'),
    [
        ('verlet', harmonic, np.cos, 2),
        ('modified_verlet', damped, damped_exact, 2),
        ('rk4', damped, damped_exact, 4),
    ],
)
def test_fixed_step_order_of_convergence(method, accel, exact, order):
    errors = []
    for dt in (0.02, 0.01):
        tr = integrate(accel, (0, 5), [1.0], [0.0], method=method, dt=dt)
        errors.append(abs(tr.q[-1, 0] - exact(5.0)))
    observed = np.log2(errors[0] / errors[1])
    assert abs(observed - order) < 0.3


def test_verlet_energy_bounded_long_run():
    tr = integrate(harmonic, (0, 1000), [1.0], [0.0], method='verlet', dt=0.05, record_period=1.0)
    energy = 0.5 * (tr.q[:, 0] ** 2 + tr.v[:, 0] ** 2)
    # symplectic: no secular drift, oscillation of order dt^2
    assert np.max(np.abs(energy - 0.5)) < 1e-3


def test_adaptive_matches_analytic_at_record_times():
    tr = integrate(harmonic, (0, 20), [1.0], [0.0], record_period=0.25)
    assert tr.t[-1] == 20.0
    assert np.max(np.abs(tr.q[:, 0] - np.cos(tr.t))) < 1e-9


def test_observer_sees_every_record_instant_in_order():
    seen = []
    integrate(
        harmonic, (0, 1), [1.0], [0.0], record_period=0.1, observer=lambda t, q, v: seen.append(t)
    )
    assert np.allclose(seen, np.linspace(0, 1, 11))


def test_step_interval_is_deterministic_and_consistent():
    cfg = IntegratorConfig('DOP853', rtol=1e-10, atol=1e-13)
    a = step_interval(damped, 0.0, 0.7, np.array([1.0]), np.array([0.0]), cfg)
    b = step_interval(damped, 0.0, 0.7, np.array([1.0]), np.array([0.0]), cfg)
    assert a[0].tobytes() == b[0].tobytes()
    assert abs(a[0][0] - damped_exact(0.7)) < 1e-9
    cfg_rk4 = IntegratorConfig('rk4', dt=1e-3)
    q1, _, nfev = step_interval(damped, 0.0, 0.7, np.array([1.0]), np.array([0.0]), cfg_rk4)
    assert abs(q1[0] - damped_exact(0.7)) < 1e-11
    assert nfev == 1 + 4 * 700


@pytest.mark.parametrize(
    ('kwargs', 'name'),
    [
        ({'method': 'euler'}, '`method`'),
        ({'method': 'verlet'}, '`dt`'),
        ({'method': 'rk4', 'dt': -1.0}, '`dt`'),
        ({'rtol': 0.0}, '`rtol`'),
        ({'record_period': 0.0}, '`record_period`'),
    ],
)
def test_bad_settings_name_the_parameter(kwargs, name):
    with pytest.raises(ValueError, match=name):
        integrate(harmonic, (0, 1), [1.0], [0.0], **kwargs)

"""A held force that drives the plant unstable ends the run with a one-line error.

Ex. 1 with ``control.alpha0 = 0.5`` held over ``P = 0.1 s``: the energy law, evaluated once
per interval, overshoots and pumps energy into the Toda lattice (H = 36 J at 6.4 s, 4.8e5 J
at 6.7 s, 3.7e10 J at 6.8 s). The exponential springs then stiffen without bound and the
DOP853 step of the interval [6.9, 7] s shrinks towards 1e-9 s: without a bound the compiled
interval ran for hours and, inside compiled code, no signal stopped it. It stops at
`integrators.MAX_INTERVAL_STEPS` steps instead, with an `ArithmeticError` that ``ucm run``
reports in one line (keeping the recording up to the last tick). scipy's interval (the
other adaptive methods, and DOP853 for a plant without a compiled one) has the same bound.
"""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ucm_dynamics import compiled_dop853, integrators, scenarios
from ucm_dynamics.integrators import IntegratorConfig, StepLimitError
from ucm_dynamics.simulate import simulate_scenario


def test_an_unstable_held_interval_stops_at_the_step_limit():
    limit = integrators.MAX_INTERVAL_STEPS
    sc = scenarios.load('ex1_homogeneous', ['control.alpha0=0.5'])
    ticks = []

    def record(t, q, v, u):
        ticks.append(t)

    with pytest.raises(ArithmeticError) as info:
        simulate_scenario(sc, duration=8.0, control_period=0.1, recorder=record)
    assert isinstance(info.value, StepLimitError)
    assert compiled_dop853.StepLimitError is StepLimitError
    message = str(info.value)
    assert '\n' not in message
    assert f'{limit} steps' in message
    assert 'control period' in message
    assert message.startswith('integration failed on [6.9, 7] s')
    assert ticks[-1] == pytest.approx(6.9)  # every tick before the failed interval


def _stiff(t, q, v):
    """q'' = -ω² q with ω = 1e6 rad/s: an explicit method's steps are ~1/ω [s]."""
    return -1e12 * q


@pytest.mark.parametrize('method', ['DOP853', 'RK45'])
def test_a_scipy_held_interval_stops_at_the_same_step_limit(method, monkeypatch):
    # [0, 1] s would take ~1e6 steps; a limit of 500 stops it in a fraction of a second
    monkeypatch.setattr(integrators, 'MAX_INTERVAL_STEPS', 500)
    config = IntegratorConfig(method=method)
    with pytest.raises(ArithmeticError) as info:
        integrators.step_interval(_stiff, 0.0, 1.0, np.ones(1), np.zeros(1), config)
    assert isinstance(info.value, StepLimitError)
    message = str(info.value)
    assert '\n' not in message
    assert message.startswith('integration failed on [0, 1] s: 500 steps reached t = ')
    assert 'control period' in message
    reached = float(message.split('reached t = ')[1].split(' s')[0])
    assert 0.0 < reached < 1e-2  # 500 steps of ~1e-6 s


def test_the_bounded_scipy_interval_is_solve_ivps_bit_for_bit():
    def accel(t, q, v):  # a driven pendulum
        return -9.81 * np.sin(q) + 0.3 * np.cos(2.0 * t)

    q0, v0 = np.array([1.0, -0.4]), np.array([0.2, 0.0])
    config = IntegratorConfig(method='DOP853')
    q1, v1, nfev = integrators.step_interval(accel, 0.5, 2.0, q0, v0, config)
    sol = solve_ivp(lambda t, x: np.concatenate((x[2:], accel(t, x[:2], x[2:]))), (0.5, 2.0),
                    np.concatenate((q0, v0)), method='DOP853', rtol=config.rtol,
                    atol=config.atol)  # fmt: skip
    assert np.concatenate((q1, v1)).tobytes() == sol.y[:, -1].tobytes()
    assert nfev == sol.nfev

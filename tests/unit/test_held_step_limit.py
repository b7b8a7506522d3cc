"""A held force that drives the plant unstable ends the run with a one-line error.

Ex. 1 with ``control.alpha0 = 0.5`` held over ``P = 0.1 s``: the energy law, evaluated once
per interval, overshoots and pumps energy into the Toda lattice (H = 36 J at 6.4 s, 4.8e5 J
at 6.7 s, 3.7e10 J at 6.8 s). The exponential springs then stiffen without bound and the
DOP853 step of the interval [6.9, 7] s shrinks towards 1e-9 s: without a bound the compiled
interval ran for hours and, inside compiled code, no signal stopped it. It stops at
`compiled_dop853.MAX_INTERVAL_STEPS` steps instead, with an `ArithmeticError` that
``ucm run`` reports in one line (keeping the recording up to the last tick).
"""

import pytest

from ucm_dynamics import compiled_dop853, scenarios
from ucm_dynamics.simulate import simulate_scenario


def test_an_unstable_held_interval_stops_at_the_step_limit():
    limit = compiled_dop853.MAX_INTERVAL_STEPS
    sc = scenarios.load('ex1_homogeneous', ['control.alpha0=0.5'])
    ticks = []

    def record(t, q, v, u):
        ticks.append(t)

    with pytest.raises(ArithmeticError) as info:
        simulate_scenario(sc, duration=8.0, control_period=0.1, recorder=record)
    assert isinstance(info.value, compiled_dop853.StepLimitError)
    message = str(info.value)
    assert '\n' not in message
    assert f'{limit} steps' in message
    assert 'control period' in message
    assert message.startswith('integration failed on [6.9, 7] s')
    assert ticks[-1] == pytest.approx(6.9)  # every tick before the failed interval

"""The ideal error dynamics of the beam law and sample-and-hold instability (spec beam.md §12).

Oracles: the matrix exponential of the companion matrix [[0, 1], [-k, -c]] (an independent
formulation of phi'' + c phi' + k phi = 0); Ex. 3's closed form (phi0 + (phi0' + 80 phi0) t)
e^(-80 t) of spec §12; a held force that cannot be stable (k phi0 P^2 >> the beam's size).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from ucm_dynamics.beam.control import (
    BeamInstabilityError,
    InstabilityGuard,
    run_sampled,
    stabilised_error,
)
from ucm_dynamics.beam.control_scenario import EXAMPLES, load_example

R, OMEGA = 0.05, 200.0


@pytest.mark.parametrize(
    ('c', 'k'),
    [
        (160.0, 6400.0),  # critical, Ex. 3
        (2000.0, 1.0e6),  # critical
        (10.0, 6400.0),  # under-damped
        (500.0, 6400.0),  # over-damped
        (30.0, 0.0),  # k = 0: a root at 0
        (0.0, 0.0),  # the thesis's unstabilised rows: phi0 + phi0' t
        (160.0, 6400.0 * (1 + 1e-13)),  # within round-off of critical
        (160.0, 6400.0 * (1 + 1e-6)),  # just under-damped
    ],
)
def test_stabilised_error_is_the_matrix_exponential(c, k):
    phi0, phi0_dot = np.array([0.03, -0.02]), np.array([-10.0, 4.0])
    t = np.linspace(0.0, 0.05, 11)
    got = stabilised_error(t, phi0, phi0_dot, c, k)
    companion = np.array([[0.0, 1.0], [-k, -c]])
    for j in range(2):
        exact = np.array([(expm(companion * s) @ [phi0[j], phi0_dot[j]])[0] for s in t])
        scale = abs(phi0[j]) + abs(phi0_dot[j]) * 0.05
        assert np.max(np.abs(got[:, j] - exact)) <= 1e3 * np.finfo(float).eps * scale
    assert np.allclose(got[0], phi0, rtol=8 * np.finfo(float).eps, atol=0)


def test_stabilised_error_refuses_negative_gains():
    with pytest.raises(ValueError, match='`c` and `k`'):
        stabilised_error([0.0], [1.0], [0.0], -1.0, 0.0)


def test_ideal_error_of_ex3_is_the_spec_solution():
    example = load_example(EXAMPLES[2])
    law = example.law
    _, phi0, phi0_dot = law.constraint_error(0.0, example.q0, example.v0)
    t = np.linspace(0.0, 0.5, 51)
    ideal = law.ideal_error(t, phi0, phi0_dot)
    exact_y = -R * OMEGA * t * np.exp(-80 * t)  # phi0 = 0, phi0' = -R w
    exact_z = (-R - 80 * R * t) * np.exp(-80 * t)  # phi0 = -R, phi0' = 0
    assert np.max(np.abs(ideal[:, 0])) == 0.0
    assert np.allclose(ideal[:, 1], exact_y, rtol=0, atol=1e-15)
    assert np.allclose(ideal[:, 2], exact_z, rtol=0, atol=1e-15)
    # and Ex. 1 (c = k = 0, on the manifold): zero
    ex1 = load_example(EXAMPLES[0])
    _, p0, p1 = ex1.law.constraint_error(0.0, ex1.q0, ex1.v0)
    assert not np.any(ex1.law.ideal_error(t, p0, p1))


def test_held_force_divergence_names_the_control_period():
    # 6 elements, tip on the Ex. 3 circle with (s + 1e4)^2: the force held over 2e-4 s
    # (k R P^2 = 200 m of tip travel) diverges in the first period, while the RK4 step
    # 2.5e-6 s is below the beam's limit (4.8e-6 s for 6 elements).
    gain = 1.0e4
    example = load_example(
        EXAMPLES[2], n_elements=6, control={'track': {'nodes': [7], 'c': 2 * gain, 'k': gain**2}}
    )
    with pytest.raises(BeamInstabilityError) as error:
        run_sampled(example.law, example.q0, example.v0, 0.01, 2e-4, 'rk4', 2.5e-6)
    message = str(error.value)
    assert message.startswith('beam run unstable at t = 0.0002 s (step 80 of 2.5e-06 s')
    assert 'sample-and-hold, control period 0.0002 s' in message
    assert 'the control period 0.0002 s is the cause (the force held over 80 steps)' in message
    assert '\n' not in message


def test_guard_with_a_control_period_counts_its_fine_steps():
    example = load_example(EXAMPLES[0])
    guard = InstabilityGuard(example.model, 2.6e-6, 'verlet', control_period=3e-5)
    guard(0.0, example.q0, example.v0)
    with pytest.raises(BeamInstabilityError) as error:  # 12 steps of 2.5e-6 s per period
        guard(9e-5, example.q0, example.v0 + 100.0)
    message = str(error.value)
    assert '(step 36 of 2.5e-06 s, dt = 2.6e-06 s, verlet; sample-and-hold' in message
    # the energy jump is not the integrator's: 2.5e-6 s is below the limit 2.736e-6 s
    assert 'estimated stable step at the last good state (t = 0 s) 2.736e-06 s' in message
    assert 'control period 3e-05 s is the cause' in message

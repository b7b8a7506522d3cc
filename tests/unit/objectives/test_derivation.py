"""A and b derived from text equal the hand-written constraints and finite differences.

Oracles: `ucm_dynamics.constraints` objects written by hand for the same phi or psi (their
rows at random states, to round-off), central finite differences at random states
(`check_initial`), a corrupted row that the check must catch, and the stabilised error law
``phi'' + c phi' + k phi = 0`` along an integrated closed loop.
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ucm_dynamics import objectives
from ucm_dynamics.constraints import (
    HolonomicConstraint,
    LinearConstraint,
    NonholonomicConstraint,
    selection_matrix,
    stack,
)
from ucm_dynamics.fundamental import MassMatrix
from ucm_dynamics.objectives import ObjectiveError
from ucm_dynamics.objectives.control import ObjectiveLaw
from ucm_dynamics.objectives.derivation import Objective, check_initial

NAMES = ('x', 'y', 'theta', 'node31.r.z')
EPS = np.finfo(float).eps


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(2718)


def states(rng, count=20):
    for _ in range(count):
        yield rng.uniform(0, 3), rng.normal(size=4), rng.normal(size=4)


def assert_rows_equal(written, hand, rng, rtol=1e-13):
    for t, q, v in states(rng):
        A, b = written.rows(t, q, v)
        A_hand, b_hand = hand.rows(t, q, v)
        np.testing.assert_allclose(A, A_hand, rtol=rtol, atol=rtol)
        np.testing.assert_allclose(b, b_hand, rtol=rtol, atol=rtol * (1 + np.abs(b_hand).max()))
        np.testing.assert_allclose(written.error(t, q, v), hand.error(t, q, v), rtol=rtol)


def test_a_sine_target_equals_the_linear_constraint(rng):
    A_, w = 0.5, 2.0
    written = objectives.holonomic('q[theta] - A*sin(w*t)', NAMES, {'A': A_, 'w': w}, c=4.0, k=4.0)
    assert isinstance(written, HolonomicConstraint)
    hand = LinearConstraint(
        selection_matrix([2], 4),
        lambda t: np.array([A_ * np.sin(w * t)]),
        lambda t: np.array([A_ * w * np.cos(w * t)]),
        lambda t: np.array([-A_ * w * w * np.sin(w * t)]),
        c=4.0,
        k=4.0,
    )
    assert_rows_equal(written, hand, rng)


def test_a_circle_equals_the_hand_written_holonomic_constraint(rng):
    # phi = x^2 + y^2 - L^2: Phi_q = [2x, 2y], gamma_terms = 2 (x'^2 + y'^2)
    written = objectives.holonomic('q[x]**2 + q[y]**2 - L**2', NAMES, {'L': 1.5}, c=2.0, k=3.0)

    def jacobian(t, q):
        return np.array([[2 * q[0], 2 * q[1], 0.0, 0.0]])

    hand = HolonomicConstraint(
        phi=lambda t, q: np.array([q[0] ** 2 + q[1] ** 2 - 1.5**2]),
        jacobian=jacobian,
        gamma_terms=lambda t, q, v: np.array([2 * (v[0] ** 2 + v[1] ** 2)]),
        c=2.0,
        k=3.0,
    )
    assert_rows_equal(written, hand, rng)


def test_a_rolling_constraint_equals_the_hand_written_nonholonomic_one(rng):
    # psi = x' - r cos(theta) theta': A = [1, 0, -r cos(theta), 0], drift = r sin(theta) theta'^2
    r = 0.3
    written = objectives.nonholonomic(
        'v[x] - r*cos(q[theta])*v[theta]', NAMES, {'r': r}, gamma=1.5
    )
    assert isinstance(written, NonholonomicConstraint)
    hand = NonholonomicConstraint(
        psi=lambda t, q, v: np.array([v[0] - r * np.cos(q[2]) * v[2]]),
        velocity_jacobian=lambda t, q, v: np.array([[1.0, 0.0, -r * np.cos(q[2]), 0.0]]),
        drift=lambda t, q, v: np.array([r * np.sin(q[2]) * v[2] ** 2]),
        gamma=1.5,
    )
    assert_rows_equal(written, hand, rng)


WRITTEN = [
    {'holonomic': 'q[x] - A*sin(w*t)', 'c': 4.0, 'k': 4.0},
    {'holonomic': 'atan2(q[y], q[x]) * exp(-t/3) + sqrt(1 + q[theta]**2)', 'c': 1.0, 'k': 2.0},
    {'holonomic': 'sinh(q[node31.r.z]) * cos(w*t)**2 - tanh(q[x]*q[y]) / 3', 'k': 7.0},
    {'holonomic': 'log(2 + sin(q[theta] * t)) + q[x]**3 * t**2', 'c': 0.5},
    {'nonholonomic': 'v[x]*cos(q[theta]) + v[y]*sin(q[theta]) - A*t', 'gamma': 2.0},
    {'nonholonomic': 'v[theta]**2 * q[x] + cosh(v[y]) - tan(q[y]/5)', 'gamma': 0.1},
]


def test_derived_rows_agree_with_finite_differences_at_random_states(rng):
    built = objectives.objective(WRITTEN, NAMES, {'A': 0.5, 'w': 2.0})
    for t, q, v in states(rng):
        check_initial(built, t, q, v)  # raises on a mismatch


def test_the_objective_stacks_like_its_constraint_objects(rng):
    built = objectives.objective(WRITTEN, NAMES, {'A': 0.5, 'w': 2.0})
    pieces = built.constraints()
    for t, q, v in states(rng):
        A, b = built.rows(t, q, v)
        A_s, b_s = stack(pieces, t, q, v)
        np.testing.assert_allclose(A, A_s, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(b, b_s, rtol=1e-12, atol=1e-12 * np.abs(b).max())


def corrupted(built: Objective, index: int, A_factor=1.0, b_shift=0.0) -> Objective:
    """The objective with row `index`'s compiled A scaled or b shifted (a derivation bug)."""
    row = built.derived[index]
    function = row.function

    def wrong(t, q, v, k):
        out = list(function(t, q, v, k))
        out[-3] += b_shift
        for j in range(len(out) - 3):
            out[j] *= A_factor
        return out

    A_constant = None if row.A_constant is None else row.A_constant * A_factor
    rows = list(built.derived)
    rows[index] = dataclasses.replace(row, function=wrong, A_constant=A_constant)
    return Objective(tuple(rows), built.n)


@pytest.mark.parametrize(('index', 'what'), [(0, 'A[0]'), (1, 'A[0]'), (4, 'A[0]')])
def test_a_wrong_jacobian_is_caught(rng, index, what):
    built = corrupted(objectives.objective(WRITTEN, NAMES, {'A': 0.5, 'w': 2.0}), index, 1.001)
    t, q, v = next(states(rng))
    with pytest.raises(
        ObjectiveError, match=rf'constraints\[{index}\].*derived {re.escape(what)}.*a bug'
    ):
        check_initial(built, t, q, v)


@pytest.mark.parametrize(('index', 'what'), [(0, 'gamma_terms'), (3, 'gamma_terms'), (5, 'drift')])
def test_a_wrong_b_is_caught(rng, index, what):
    built = corrupted(
        objectives.objective(WRITTEN, NAMES, {'A': 0.5, 'w': 2.0}), index, b_shift=1e-3
    )
    t, q, v = next(states(rng))
    with pytest.raises(ObjectiveError, match=rf'constraints\[{index}\].*derived {what}'):
        check_initial(built, t, q, v)


def test_constant_jacobians_are_filled_once():
    built = objectives.objective(WRITTEN[:1] + WRITTEN[2:3], NAMES, {'A': 0.5, 'w': 2.0})
    assert built.derived[0].A_constant is not None and built.derived[1].A_constant is None
    sine_only = objectives.objective(WRITTEN[:1], NAMES, {'A': 0.5, 'w': 2.0})
    assert sine_only.A_is_constant
    np.testing.assert_array_equal(sine_only.constant_A, [[1.0, 0.0, 0.0, 0.0]])


def test_a_closed_loop_obeys_the_stabilised_error_law():
    """Two unit masses in a plane, ``(x, y)``: phi = x^2 + y^2 - 1 under gravity, from off
    the circle. phi'' + c phi' + k phi = 0 has the closed form of a damped oscillator."""
    names = ('x', 'y')
    c, k = 3.0, 2.0  # roots -1 and -2: phi = 2 phi0 e^-t - phi0 e^-2t for phi0' = 0
    built = objectives.objective([{'holonomic': 'q[x]**2 + q[y]**2 - 1', 'c': c, 'k': k}], names)
    mass = MassMatrix.from_diagonal(np.ones(2))
    law = ObjectiveLaw(built, lambda q: mass, lambda t, q, v: np.array([0.0, -9.81]), np.arange(2))

    def rhs(t, x):
        q, v = x[:2], x[2:]
        return np.concatenate((v, law.solve(t, q, v).acceleration))

    q0 = np.array([1.2, 0.0])
    v0 = np.array([0.0, 0.0])  # phi0' = 2 q . v = 0
    times = np.linspace(0.0, 3.0, 31)
    run = solve_ivp(rhs, (0, 3), np.concatenate((q0, v0)), t_eval=times, rtol=1e-11, atol=1e-12)
    phi = run.y[0] ** 2 + run.y[1] ** 2 - 1
    phi0 = 1.2**2 - 1
    expected = phi0 * (2 * np.exp(-times) - np.exp(-2 * times))
    np.testing.assert_allclose(phi, expected, atol=1e-8)
    assert law.max_residual < 1e-12


def test_the_python_api_takes_a_system_and_checks_a_state():
    from ucm_dynamics import scenarios

    scenario = scenarios.load('gyro_ex1_sine_chain')
    system = scenario.model  # anything with `names`
    at = (0.0, scenario.q0, scenario.v0)
    row = objectives.holonomic('q[master] - q[slave2]', system, c=1.0, k=2.0, at=at)
    A, _ = row.rows(*at)
    np.testing.assert_array_equal(A, [[1.0, 0.0, -1.0, 0.0, 0.0]])
    with pytest.raises(ObjectiveError, match=r"`holonomic`: unknown coordinate 'slave9'"):
        objectives.holonomic('q[slave9]', system)
    with pytest.raises(ObjectiveError, match='`nonholonomic`: not finite at the initial state'):
        objectives.nonholonomic('v[master] / q[slave1]', system, at=(0.0, 0 * at[1], at[2]))

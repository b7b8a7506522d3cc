"""The UK force of written objectives: the built-in laws, the thesis's stacked rows, and
contradictory rows.

Oracles: the gyros' `SyncLaw` (closed form, spec eq. 4.15) for Ex. 1's synchronisation
written as constraints; the thesis's stacked rows ``[A; N M] q'' = [b; N F]`` solved by
`fundamental.uk_force` for a diagonal and a dense, configuration-dependent mass; and a pair
of rows that contradict each other (least squares, residual kept, warned once).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from ucm_dynamics import constraints, fundamental, objectives, scenarios
from ucm_dynamics.fundamental import MassMatrix
from ucm_dynamics.objectives import ObjectiveError
from ucm_dynamics.objectives.control import ObjectiveLaw, actuated_indices


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1618)


def sync_rows(n_slaves: int, c: float = 1.0, k: float = 2.0) -> list[dict]:
    """Ex. 1's synchronisation e_i = theta_m - theta_i as written constraints."""
    return [
        {'holonomic': f'q[master] - q[slave{i}]', 'c': c, 'k': k, 'label': f'e{i}'}
        for i in range(1, n_slaves + 1)
    ]


def test_written_sync_equals_the_builtin_sync_law(rng):
    scenario = scenarios.load('gyro_ex1_sine_chain')
    system, builtin = scenario.model, scenario.law
    names = system.names
    built = objectives.objective(
        sync_rows(system.n_slaves), names, initial=(0.0, scenario.q0, scenario.v0)
    )
    mass = MassMatrix.identity(system.n)
    law = ObjectiveLaw(
        built,
        lambda q: mass,
        system.unconstrained_accel,
        actuated_indices(names[1:], names, 'control.actuated'),
    )
    for _ in range(50):
        t = rng.uniform(0, 10)
        q = scenario.q0 + rng.normal(scale=0.3, size=system.n)
        v = rng.normal(size=system.n)
        expected = builtin(t, q, v)
        np.testing.assert_allclose(law(t, q, v), expected, rtol=1e-12, atol=1e-12)
    assert law.max_residual < 1e-12


def stacked_force(A, b, mass: MassMatrix, force, unactuated):
    """The thesis's form: the objective's rows and the no-control rows in one solve."""
    A_n, b_n = constraints.no_control_rows(mass, force, unactuated)
    return fundamental.uk_force(np.vstack((A, A_n)), np.concatenate((b, b_n)), M=mass, F=force)


def test_actuated_subset_equals_the_stacked_no_control_rows_diagonal_mass(rng):
    names = tuple(f'm{i}' for i in range(1, 9))
    built = objectives.objective(
        [
            {'holonomic': 'q[m3] - A*sin(w*t)', 'c': 4.0, 'k': 4.0},
            {'holonomic': 'q[m6] - q[m4]', 'c': 1.0, 'k': 1.0},
        ],
        names,
        {'A': 0.5, 'w': 2.0},
    )
    masses = rng.uniform(0.5, 2.0, size=8)
    mass = MassMatrix.from_diagonal(masses)
    actuated = actuated_indices(['m3', 'm4', 'm6'], names, 'control.actuated')
    law = ObjectiveLaw(built, lambda q: mass, lambda t, q, v: -np.sin(q) / masses, actuated)
    for _ in range(20):
        t, q, v = rng.uniform(0, 5), rng.normal(size=8), rng.normal(size=8)
        A, b = built.rows(t, q, v)
        oracle = stacked_force(A, b, mass, -np.sin(q), law.unactuated)
        result = law.solve(t, q, v)
        np.testing.assert_allclose(result.force, oracle.force, rtol=1e-11, atol=1e-12)
        np.testing.assert_allclose(A @ result.acceleration, b, rtol=1e-11, atol=1e-11)
        assert np.all(result.force[law.unactuated] == 0.0)


def pendulum_mass(q: np.ndarray) -> MassMatrix:
    """The double pendulum's M(q) (unit masses and lengths), dense and configuration-dependent."""
    c = np.cos(q[0] - q[1])
    return MassMatrix.from_dense(np.array([[2.0, c], [c, 1.0]]))


def pendulum_force(t, q, v):
    """Gravity and the velocity terms of the double pendulum (unit masses, lengths, g)."""
    s = np.sin(q[0] - q[1])
    return np.array([-s * v[1] ** 2 - 2 * np.sin(q[0]), s * v[0] ** 2 - np.sin(q[1])])


def pendulum_accel(t, q, v):
    return pendulum_mass(q).solve(pendulum_force(t, q, v))


def test_actuated_subset_equals_the_stacked_rows_dense_mass(rng):
    names = ('theta1', 'theta2')
    built = objectives.objective(
        [{'holonomic': 'q[theta2] - 0.3*sin(2*t)', 'c': 6.0, 'k': 9.0}], names
    )
    for actuated in (['theta1'], ['theta2'], ['theta1', 'theta2']):
        law = ObjectiveLaw(
            built, pendulum_mass, pendulum_accel, actuated_indices(actuated, names, 'a')
        )
        for _ in range(10):
            t, q, v = rng.uniform(0, 5), rng.normal(size=2), rng.normal(size=2)
            A, b = built.rows(t, q, v)
            mass, force = pendulum_mass(q), pendulum_force(t, q, v)
            oracle = stacked_force(A, b, mass, force, law.unactuated)
            result = law.solve(t, q, v)
            np.testing.assert_allclose(result.force, oracle.force, rtol=1e-10, atol=1e-12)
            np.testing.assert_allclose(A @ result.acceleration, b, rtol=1e-10, atol=1e-10)


def test_contradictory_rows_give_the_least_squares_force_and_warn_once(capsys):
    names = ('x', 'y')
    built = objectives.objective(
        [
            {'holonomic': 'q[x] - 1', 'k': 1.0, 'label': 'one'},
            {'holonomic': 'q[x] - 2', 'k': 1.0, 'label': 'two'},
        ],
        names,
    )
    mass = MassMatrix.from_diagonal(np.ones(2))
    law = ObjectiveLaw(built, lambda q: mass, lambda t, q, v: np.zeros(2), np.arange(2))
    with warnings.catch_warnings():
        warnings.simplefilter('error')  # a line on stderr, not a Python warning
        for x in (0.0, 0.5, 3.0):
            result = law.solve(0.0, np.array([x, 0.0]), np.zeros(2))
            # x'' = -(x - 1) and x'' = -(x - 2): the least-squares x'' is their mean
            assert result.acceleration[0] == pytest.approx(1.5 - x, abs=1e-12)
            assert result.residual == pytest.approx(np.sqrt(0.5), rel=1e-12)
    lines = capsys.readouterr().err.splitlines()
    assert lines == [
        '[ucm] warning: the objective rows contradict each other at t = 0 s: the control is '
        "the least-squares force, ||A q'' - b|| = 0.707 (the uk_residual row of "
        '/objective/constraint_error)'
    ]
    assert law.max_residual == pytest.approx(np.sqrt(0.5), rel=1e-12)


def test_actuated_names_are_checked():
    names = tuple(f'm{i}' for i in range(1, 102))
    with pytest.raises(ObjectiveError, match=r"`control.actuated`: 'm510' is not a coordinate"):
        actuated_indices(['m510'], names, 'control.actuated')
    with pytest.raises(ObjectiveError, match='closest: m51, m50'):
        actuated_indices(['m510'], names, 'control.actuated')
    with pytest.raises(ObjectiveError, match='at least one'):
        actuated_indices([], names, 'control.actuated')
    with pytest.raises(ObjectiveError, match='twice'):
        actuated_indices(['m1', 'm1'], names, 'control.actuated')
    np.testing.assert_array_equal(actuated_indices(['m3', 'm1'], names, 'a'), [0, 2])

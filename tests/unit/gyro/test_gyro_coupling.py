"""Slave couplings (spec §3.2): Newton's third law, conservative forces, the antisymmetry
convention for the asymmetric Toda law, incidence-matrix validation."""

import numpy as np
from oracles.gyro_equations import coupling_stiffness, coupling_torques, law_force, law_stiffness
import pytest

from ucm_dynamics.gyro import Coupling
from ucm_dynamics.gyro.coupling import TYPES, law_potential
from ucm_dynamics.gyro.model import GyroGroup, Gyros


def torques(coupling, theta):
    """The coupling torques the plant runs [N m]: `GyroGroup.accel` of gyros whose own
    terms vanish (α = β = c = e = f = 0), times I = 1."""
    n = coupling.n
    gyros = Gyros('sleeping', *np.zeros((6, n)), np.ones(n), np.zeros(n), np.zeros(n))
    return GyroGroup(gyros, coupling, tuple(f'g{i}' for i in range(n))).accel(
        0.0, theta, 0 * theta
    )


def stiffness_of(coupling, theta):
    """``∂T/∂θ`` [N m/rad] the plant runs (`GyroGroup.jacobian` of those gyros)."""
    n = coupling.n
    gyros = Gyros('sleeping', *np.zeros((6, n)), np.ones(n), np.zeros(n), np.zeros(n))
    group = GyroGroup(gyros, coupling, tuple(f'g{i}' for i in range(n)))
    return group.jacobian(0.0, theta, 0 * theta)[0]


PARAMS = {'sine': [2.0], 'toda': [1.5, 0.4], 'linear': [0.5], 'linear_cubic': [0.8, 0.3]}


def random_incidence(rng, n):
    """A random symmetric labelled incidence over all four laws (every law used)."""
    while True:
        gamma = np.zeros((n, n), dtype=int)
        for i in range(n):
            for j in range(i + 1, n):
                if rng.random() < 0.6:
                    gamma[i, j] = gamma[j, i] = rng.integers(1, 5)
        labels = set(gamma[np.triu_indices(n, 1)].tolist()) - {0}
        if labels == {1, 2, 3, 4}:
            break
    return Coupling.from_incidence(gamma.tolist(), list(TYPES), [PARAMS[t] for t in TYPES], n)


@pytest.mark.parametrize('seed', range(5))
def test_total_coupling_torque_is_zero(seed):
    rng = np.random.default_rng(seed)
    coupling = random_incidence(rng, 7)
    for _ in range(20):
        theta = rng.uniform(-3, 3, 7)
        got = torques(coupling, theta)
        oracle = coupling_torques(coupling, theta)
        np.testing.assert_allclose(got, oracle, rtol=1e-13, atol=1e-13 * np.abs(oracle).max())
        assert abs(got.sum()) <= 64 * np.finfo(float).eps * np.abs(got).sum()
        assert np.abs(got).max() > 0


@pytest.mark.parametrize('seed', range(3))
def test_torque_is_minus_the_energy_gradient_and_stiffness_its_jacobian(seed):
    rng = np.random.default_rng(seed)
    coupling = random_incidence(rng, 6)
    theta = rng.uniform(-2, 2, 6)
    h = 1e-6
    eye = np.eye(6)
    grad = np.array(
        [(coupling.energy(theta + h * e) - coupling.energy(theta - h * e)) / (2 * h) for e in eye]
    )
    np.testing.assert_allclose(torques(coupling, theta), -grad, rtol=1e-7, atol=1e-8)
    jac = np.column_stack(
        [
            (torques(coupling, theta + h * e) - torques(coupling, theta - h * e)) / (2 * h)
            for e in eye
        ]
    )
    stiffness = stiffness_of(coupling, theta)
    np.testing.assert_allclose(stiffness, jac, rtol=1e-7, atol=1e-8)
    np.testing.assert_allclose(
        stiffness, coupling_stiffness(coupling, theta), rtol=1e-13, atol=1e-14
    )
    np.testing.assert_array_equal(stiffness, stiffness.T)
    np.testing.assert_allclose(stiffness.sum(axis=1), 0.0, atol=1e-13)


@pytest.mark.parametrize('kind', TYPES)
def test_law_tables(kind):
    p = PARAMS[kind] + [0.0] * (2 - len(PARAMS[kind]))
    x = np.linspace(-1.5, 1.5, 31)
    h = 1e-6
    dV = law_potential(TYPES.index(kind), x + h, *p) - law_potential(TYPES.index(kind), x - h, *p)
    np.testing.assert_allclose(law_force(TYPES.index(kind), x, *p), dV / (2 * h), atol=1e-8)
    dF = law_force(TYPES.index(kind), x + h, *p) - law_force(TYPES.index(kind), x - h, *p)
    np.testing.assert_allclose(law_stiffness(TYPES.index(kind), x, *p), dF / (2 * h), atol=1e-7)
    assert law_potential(TYPES.index(kind), np.zeros(1), *p)[0] == 0.0


def test_chain_sign_convention_and_toda_antisymmetry():
    a, b = 1.2, 0.11
    chain = Coupling.chain(3, 'toda', [[a, b], [1.5, 0.13]])
    theta = np.array([0.3, 1.1, -0.4])
    got = torques(chain, theta)
    f12 = a * np.expm1(b * (theta[1] - theta[0]))  # gyro 2 on gyro 1
    f23 = 1.5 * np.expm1(0.13 * (theta[2] - theta[1]))
    np.testing.assert_allclose(got, [f12, -f12 + f23, -f23], rtol=1e-15)
    # F_21 = -F_12, which is not the law evaluated at θ_1 - θ_2 (Toda is asymmetric)
    assert -f12 != pytest.approx(a * np.expm1(b * (theta[0] - theta[1])), rel=1e-3)
    # chain of n gyros has n - 1 bonds; a one-gyro chain has none
    assert len(chain.bonds) == 2 and Coupling.chain(1, 'sine', [[1.0]]).bonds == ()


def test_chain_parameter_forms():
    flat = Coupling.chain(4, 'sine', [2.0, 1.5, 2.5])
    nested = Coupling.chain(4, ['sine'], [[2.0], [1.5], [2.5]])
    assert [b.params for b in flat.bonds] == [b.params for b in nested.bonds]
    shared = Coupling.chain(4, 'toda', [1.5, 0.05])
    assert {b.params for b in shared.bonds} == {(1.5, 0.05)}
    assert Coupling.chain(3, 'harmonic', [[1.0]]).bonds[0].type == 'sine'


def test_example_2_incidence():
    matrix = [
        [0, 1, 0, 2, 3],
        [1, 0, 4, 0, 5],
        [0, 4, 0, 6, 0],
        [2, 0, 6, 0, 0],
        [3, 5, 0, 0, 0],
    ]
    types = ['toda', 'linear', 'sine', 'sine', 'linear', 'linear_cubic']
    params = [[1.5, 0.05], [0.5], [2.0], [1.2], [0.3], [0.8, 0.04]]
    coupling = Coupling.from_incidence(matrix, types, params, 5)
    got = {(b.i + 1, b.j + 1): (b.type, b.params) for b in coupling.bonds}
    assert got == {
        (1, 2): ('toda', (1.5, 0.05)),
        (1, 4): ('linear', (0.5,)),
        (1, 5): ('sine', (2.0,)),
        (2, 3): ('sine', (1.2,)),
        (2, 5): ('linear', (0.3,)),
        (3, 4): ('linear_cubic', (0.8, 0.04)),
    }
    np.testing.assert_array_equal(coupling.incidence(), np.array(matrix) > 0)
    # the same matrix with a zero master row and column in front is accepted
    padded = [[0] * 6] + [[0, *row] for row in matrix]
    assert Coupling.from_incidence(padded, types, params, 5).bonds == coupling.bonds


@pytest.mark.parametrize(
    ('matrix', 'types', 'params', 'match'),
    [
        (
            [[0, 1], [0, 0]],
            ['sine'],
            [[1.0]],
            r'must be symmetric; entry \(1, 2\) = 1 but \(2, 1\) = 0',
        ),
        ([[1, 1], [1, 0]], ['sine'], [[1.0]], r'zero diagonal .* entry \(1, 1\) is 1'),
        ([[0, 1], [1, 0]], ['spring'], [[1.0]], 'type must be one of sine, toda'),
        ([[0, 1], [1, 0]], ['toda'], [[1.0]], r'must be 2 numbers \[a, b\]; got 1'),
        ([[0, 1], [1, 0]], ['toda'], [[1.0, 0.0]], 'Toda parameter b must be nonzero'),
        ([[0, 2], [2, 0]], ['sine'], [[1.0]], 'uses law label 2 but'),
        ([[0, 1], [1, 0]], ['sine', 'linear'], [[1.0], [2.0]], 'law 2 is not used'),
        ([[0, 1], [1, 0]], ['sine'], [[1.0], [2.0]], 'one parameter set per law'),
        ([[0, 0.5], [0.5, 0]], ['sine'], [[1.0]], 'non-negative integers'),
        ([[0, 1, 0], [1, 0, 0]], ['sine'], [[1.0]], 'must be square'),
        (
            [[0, 1, 1, 0], [1, 0, 0, 0], [1, 0, 0, 0], [0, 0, 0, 0]],
            ['sine'],
            [[1.0]],
            r'must be 2x2 \(over the 2 slaves\); got 4x4',
        ),
        ([[0, 1, 0], [1, 0, 1], [0, 1, 0]], ['sine'], [[1.0]], 'couples the master to slave 1'),
    ],
)
def test_bad_incidence_is_a_one_line_error(matrix, types, params, match):
    with pytest.raises(ValueError, match=match) as info:
        Coupling.from_incidence(matrix, types, params, 2, prefix='gyros.coupling')
    assert '\n' not in str(info.value) and '`gyros.coupling.' in str(info.value)


def test_bad_chain_is_a_one_line_error():
    with pytest.raises(ValueError, match=r'`c.types` must name one law or one per bond \(3\)'):
        Coupling.chain(4, ['sine', 'toda'], [[1.0]], prefix='c')
    with pytest.raises(ValueError, match=r'`c.params` must hold one parameter set or one per'):
        Coupling.chain(4, 'sine', [[1.0], [2.0]], prefix='c')
    with pytest.raises(ValueError, match=r'`c.params\[1\]` type must be one of'):
        Coupling.chain(4, ['sine', 'rope', 'sine'], [[1.0]], prefix='c')

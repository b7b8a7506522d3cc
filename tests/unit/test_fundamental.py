"""Tests of the Udwadia-Kalaba fundamental equation (spec §1.3, §1.4).

Oracles: the constraint equations themselves, Gauss's principle checked against random
feasible alternatives (with the exact Pythagoras identity of the M^-1 inner product), the
KKT system of the same quadratic programme solved independently, numpy's least squares for
inconsistent constraints, and invariance under redundant or rescaled rows.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import null_space

from ucm_dynamics.fundamental import MassMatrix, as_mass_matrix, uk_force, uk_force_gram

EPS = np.finfo(float).eps
MASS_KINDS = ['dense', 'diagonal', 'factorised_dense', 'factorised_diagonal']
SHAPES = [(1, 4), (3, 7), (5, 5), (6, 9)]  # (m, n)


def random_spd(rng: np.random.Generator, n: int) -> np.ndarray:
    X = rng.normal(size=(n, n))
    return X @ X.T + 0.5 * n * np.eye(n)


def mass_of_kind(rng: np.random.Generator, n: int, kind: str):
    """(representation passed to uk_force, dense equivalent)."""
    if kind in ('dense', 'factorised_dense'):
        dense = random_spd(rng, n)
        return (dense if kind == 'dense' else MassMatrix.from_dense(dense)), dense
    masses = rng.uniform(0.5, 3.0, n)
    return (masses if kind == 'diagonal' else MassMatrix.from_diagonal(masses)), np.diag(masses)


def rank_deficient(rng: np.random.Generator, m: int, n: int, r: int) -> np.ndarray:
    return rng.normal(size=(m, r)) @ rng.normal(size=(r, n))


def gauss(force: np.ndarray, dense_M: np.ndarray) -> float:
    return float(force @ np.linalg.solve(dense_M, force))


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20150815)


@pytest.mark.parametrize('kind', MASS_KINDS)
@pytest.mark.parametrize(('m', 'n'), SHAPES)
def test_consistent_constraints_hold_exactly(rng, kind, m, n):
    M, dense = mass_of_kind(rng, n, kind)
    A = rng.normal(size=(m, n))
    b, a = rng.normal(size=m), rng.normal(size=n)
    result = uk_force(A, b, a, M)
    assert result.rank == min(m, n)
    np.testing.assert_allclose(A @ result.acceleration, b, rtol=0, atol=1e-12 * np.abs(b).max())
    assert result.residual < 1e-12 * np.linalg.norm(b)
    np.testing.assert_allclose(dense @ (result.acceleration - a), result.force, atol=1e-12)


@pytest.mark.parametrize('kind', MASS_KINDS)
def test_consistent_rank_deficient_constraints_hold(rng, kind):
    m, n, r = 6, 8, 3
    M, _ = mass_of_kind(rng, n, kind)
    A = rank_deficient(rng, m, n, r)
    b = A @ rng.normal(size=n)  # in the range of A: consistent
    result = uk_force(A, b, rng.normal(size=n), M)
    assert result.rank == r
    assert result.residual < 1e-11 * np.linalg.norm(b)


@pytest.mark.parametrize('kind', MASS_KINDS)
@pytest.mark.parametrize('rank', [None, 2])
def test_force_minimises_gauss_among_feasible_forces(rng, kind, rank):
    """Any feasible force is F_C + M z with A z = 0, and J(F_C + M z) = J(F_C) + z^T M z."""
    m, n = 4, 7
    M, dense = mass_of_kind(rng, n, kind)
    A = rng.normal(size=(m, n)) if rank is None else rank_deficient(rng, m, n, rank)
    b = A @ rng.normal(size=n)
    a = rng.normal(size=n)
    force = uk_force(A, b, a, M).force
    best = gauss(force, dense)
    Z = null_space(A)
    for _ in range(50):
        z = Z @ rng.normal(size=Z.shape[1]) * rng.uniform(1e-3, 3.0)
        alternative = force + dense @ z
        np.testing.assert_allclose(A @ (a + np.linalg.solve(dense, alternative)), b, atol=1e-10)
        assert gauss(alternative, dense) > best
        np.testing.assert_allclose(gauss(alternative, dense) - best, z @ dense @ z, rtol=1e-9)


@pytest.mark.parametrize(('m', 'n'), SHAPES)
def test_force_equals_kkt_solution(rng, m, n):
    """Independent solver: min F^T M^-1 F s.t. A M^-1 F = b - A a, by its KKT system."""
    dense = random_spd(rng, n)
    A, b, a = rng.normal(size=(m, n)), rng.normal(size=m), rng.normal(size=n)
    W = np.linalg.inv(dense)
    kkt = np.block([[2 * W, (A @ W).T], [A @ W, np.zeros((m, m))]])
    solution = np.linalg.solve(kkt, np.concatenate([np.zeros(n), b - A @ a]))
    np.testing.assert_allclose(
        uk_force(A, b, a, dense).force, solution[:n], rtol=1e-10, atol=1e-12
    )


@pytest.mark.parametrize('kind', MASS_KINDS)
def test_weighted_force_minimises_its_cost(rng, kind):
    """F_C + z with A M^-1 z = 0 is feasible and costs (F_C + z)^T N (F_C + z) = J + z^T N z."""
    m, n = 3, 6
    M, dense = mass_of_kind(rng, n, kind)
    N_dense = random_spd(rng, n)
    A, b, a = rng.normal(size=(m, n)), rng.normal(size=m), rng.normal(size=n)
    result = uk_force(A, b, a, M, N=N_dense)
    assert result.residual < 1e-12 * np.linalg.norm(b)
    force = result.force
    best = force @ N_dense @ force
    Z = null_space(A @ np.linalg.inv(dense))
    for _ in range(50):
        z = Z @ rng.normal(size=Z.shape[1])
        cost = (force + z) @ N_dense @ (force + z)
        assert cost > best
        np.testing.assert_allclose(cost - best, z @ N_dense @ z, rtol=1e-9)
    # and against the KKT system of min F^T N F s.t. A M^-1 F = b - A a
    AW = A @ np.linalg.inv(dense)
    kkt = np.block([[2 * N_dense, AW.T], [AW, np.zeros((m, m))]])
    solution = np.linalg.solve(kkt, np.concatenate([np.zeros(n), b - A @ a]))
    np.testing.assert_allclose(force, solution[:n], rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize('kind', MASS_KINDS)
def test_three_forms_agree(rng, kind):
    """Form 1 == form 2 == weighted form with N = M^-1 (spec §1.3, §1.4)."""
    m, n = 4, 7
    M, dense = mass_of_kind(rng, n, kind)
    A, b, a = rng.normal(size=(m, n)), rng.normal(size=m), rng.normal(size=n)
    form1 = uk_force(A, b, a, M).force
    form2 = uk_force_gram(A, b, a, M).force
    weighted = uk_force(A, b, a, M, N=np.linalg.inv(dense)).force
    scale = np.abs(form1).max()
    np.testing.assert_allclose(form2, form1, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(weighted, form1, rtol=0, atol=1e-12 * scale)


@pytest.mark.parametrize('kind', MASS_KINDS)
def test_duplicated_row_changes_nothing(rng, kind):
    m, n = 3, 6
    M, _ = mass_of_kind(rng, n, kind)
    A, b, a = rng.normal(size=(m, n)), rng.normal(size=m), rng.normal(size=n)
    reference = uk_force(A, b, a, M)
    for row in range(m):
        doubled = uk_force(np.vstack([A, A[row]]), np.append(b, b[row]), a, M)
        assert doubled.rank == reference.rank
        np.testing.assert_allclose(doubled.force, reference.force, rtol=1e-11, atol=1e-13)
        for result in (uk_force_gram(np.vstack([A, A[row]]), np.append(b, b[row]), a, M),):
            np.testing.assert_allclose(result.force, reference.force, rtol=1e-9, atol=1e-11)


@pytest.mark.parametrize('kind', MASS_KINDS)
@pytest.mark.parametrize('factor', [-1e3, 1e-3, 7.0])
def test_scaled_row_changes_nothing(rng, kind, factor):
    m, n = 3, 6
    M, _ = mass_of_kind(rng, n, kind)
    A, b, a = rng.normal(size=(m, n)), rng.normal(size=m), rng.normal(size=n)
    reference = uk_force(A, b, a, M).force
    for row in range(m):
        A2, b2 = A.copy(), b.copy()
        A2[row] *= factor
        b2[row] *= factor
        np.testing.assert_allclose(uk_force(A2, b2, a, M).force, reference, rtol=1e-10, atol=1e-12)


@pytest.mark.parametrize('kind', MASS_KINDS)
def test_inconsistent_constraints_give_least_squares_acceleration(rng, kind):
    """Two contradictory copies of a row: q'' is the least-squares solution, residual reported."""
    n = 6
    M, dense = mass_of_kind(rng, n, kind)
    A0 = rng.normal(size=(3, n))
    A = np.vstack([A0, A0[0]])  # rank 3, four rows
    b = np.append(rng.normal(size=3), 0.0)
    b[3] = b[0] + 2.0  # row 3 contradicts row 0
    a = rng.normal(size=n)
    result = uk_force(A, b, a, M)
    assert result.rank == 3
    best_residual = np.linalg.norm(A @ np.linalg.lstsq(A, b, rcond=None)[0] - b)
    np.testing.assert_allclose(best_residual, np.sqrt(2.0), rtol=1e-12)  # |2|/sqrt(2) per row
    np.testing.assert_allclose(result.residual, best_residual, rtol=1e-12)
    np.testing.assert_allclose(A.T @ (A @ result.acceleration - b), 0.0, atol=1e-12)  # normal eq.
    # among the least-squares accelerations, it is the one closest to a in the M-norm (Gauss)
    best = gauss(result.force, dense)
    Z = null_space(A)
    for _ in range(20):
        z = Z @ rng.normal(size=Z.shape[1])
        other = result.acceleration + z
        np.testing.assert_allclose(np.linalg.norm(A @ other - b), best_residual, rtol=1e-12)
        assert gauss(dense @ (other - a), dense) > best
    np.testing.assert_allclose(uk_force_gram(A, b, a, M).force, result.force, rtol=1e-9)


def test_force_input_equals_acceleration_input(rng):
    n = 5
    dense = random_spd(rng, n)
    A, b, F = rng.normal(size=(2, n)), rng.normal(size=2), rng.normal(size=n)
    by_force = uk_force(A, b, M=dense, F=F)
    by_acceleration = uk_force(A, b, np.linalg.solve(dense, F), dense)
    np.testing.assert_allclose(by_force.force, by_acceleration.force, rtol=1e-12, atol=1e-14)


def test_identity_mass_when_M_is_none(rng):
    A, b, a = rng.normal(size=(2, 5)), rng.normal(size=2), rng.normal(size=5)
    np.testing.assert_allclose(
        uk_force(A, b, a).force, np.linalg.pinv(A) @ (b - A @ a), atol=1e-14
    )


def test_no_constraints_no_force(rng):
    a = rng.normal(size=4)
    for solver in (uk_force, uk_force_gram):
        result = solver(np.zeros((0, 4)), np.zeros(0), a, np.ones(4))
        assert result.rank == 0 and result.residual == 0.0
        np.testing.assert_array_equal(result.force, np.zeros(4))
        np.testing.assert_array_equal(result.acceleration, a)


def test_zero_constraint_matrix_is_rank_zero(rng):
    result = uk_force(np.zeros((2, 3)), np.array([1.0, -1.0]), np.ones(3), np.ones(3))
    assert result.rank == 0
    np.testing.assert_array_equal(result.force, np.zeros(3))
    np.testing.assert_allclose(result.residual, np.sqrt(2.0))


def test_rcond_decides_the_rank(rng):
    """A row that differs from another by 1e-9 counts as independent at the default rcond
    (1e-9 >> max(m, n) eps) and as redundant at rcond = 1e-6."""
    A = rng.normal(size=(2, 4))
    A = np.vstack([A, A[0] + 1e-9 * rng.normal(size=4)])
    b, a = rng.normal(size=3), np.zeros(4)
    assert uk_force(A, b, a).rank == 3
    assert uk_force(A, b, a, rcond=1e-6).rank == 2


def test_check_false_gives_the_same_result(rng):
    n = 6
    mass = MassMatrix.from_diagonal(rng.uniform(1, 2, n))
    A, b, a = rng.normal(size=(3, n)), rng.normal(size=3), rng.normal(size=n)
    checked = uk_force(A, b, a, mass)
    fast = uk_force(A, b, a, mass, check=False)
    np.testing.assert_array_equal(fast.force, checked.force)
    assert fast.residual == checked.residual and fast.rank == checked.rank


def test_diagonal_path_never_forms_an_n_by_n_matrix(rng):
    """n = 200 000: an n x n float matrix would need 320 GB, so this only passes if the
    diagonal path stays O(m n)."""
    n = 200_000
    masses = rng.uniform(0.5, 1.5, n)
    A, b, a = rng.normal(size=(2, n)), rng.normal(size=2), rng.normal(size=n)
    result = uk_force(A, b, a, masses)
    assert result.residual < 1e-10 * np.linalg.norm(b)
    np.testing.assert_allclose(
        uk_force_gram(A, b, a, masses).force, result.force, rtol=1e-8, atol=1e-14
    )


def test_mass_matrix_factors(rng):
    dense = random_spd(rng, 5)
    mass = MassMatrix.from_dense(dense)
    x = rng.normal(size=5)
    np.testing.assert_allclose(mass.sqrt_matvec(mass.sqrt_matvec(x)), dense @ x, rtol=1e-12)
    np.testing.assert_allclose(mass.inv_sqrt_matvec(mass.sqrt_matvec(x)), x, rtol=1e-12)
    np.testing.assert_allclose(mass.matvec(mass.solve(x)), x, rtol=1e-12)
    np.testing.assert_allclose(mass.to_dense(), dense, rtol=1e-15)
    masses = rng.uniform(1, 2, 5)
    diagonal = MassMatrix.from_diagonal(masses)
    assert diagonal.is_diagonal and not mass.is_diagonal
    np.testing.assert_allclose(diagonal.sqrt_matvec(diagonal.sqrt_matvec(x)), masses * x)
    np.testing.assert_allclose(diagonal.to_dense(), np.diag(masses))


@pytest.mark.parametrize(
    ('kwargs', 'message'),
    [
        ({'A': np.ones(3)}, '`A`'),
        ({'b': np.ones(3)}, '`b`'),
        ({'a': np.ones(4)}, '`a`'),
        ({'A': np.full((2, 3), np.nan)}, '`A`'),
        ({'b': np.array([1.0, np.inf])}, '`b`'),
        ({'M': np.array([1.0, -1.0, 2.0])}, '`M`'),
        ({'M': np.ones(4)}, '`M`'),
        ({'M': np.array([[1.0, 2.0, 0], [0, 1.0, 0], [0, 0, 1.0]])}, '`M`'),  # not symmetric
        ({'M': np.diag([1.0, -1.0, 1.0])}, '`M`'),  # not positive definite
        ({'M': np.ones((3, 3, 1))}, '`M`'),
        ({'N': np.diag([1.0, 0.0, 1.0])}, '`N`'),
        ({'N': np.ones(2)}, '`N`'),
        ({'rcond': -1.0}, '`rcond`'),
        ({'F': np.ones(3)}, 'exactly one of `a`'),
        ({'a': None}, 'exactly one of `a`'),
    ],
)
def test_invalid_input_names_the_argument(kwargs, message):
    arguments = {'A': np.ones((2, 3)), 'b': np.ones(2), 'a': np.ones(3), 'M': np.ones(3)}
    arguments.update(kwargs)
    with pytest.raises(ValueError, match=message):
        uk_force(**arguments)


def test_mass_dimension_must_match():
    with pytest.raises(ValueError, match='`M` has dimension 2'):
        uk_force(np.ones((1, 3)), np.ones(1), np.ones(3), MassMatrix.from_diagonal(np.ones(2)))
    with pytest.raises(ValueError, match='`M`'):
        as_mass_matrix(np.eye(2), 3)


def test_every_plant_mass_operator_serves_both_forms():
    """A plant's `system.MassOperator` (diagonal, identity, dense, the beam's banded
    reduced M): its product, solve and dense form agree with the matrix, its band storage
    holds the matrix, and both forms give the same force with it as with the dense M."""
    from ucm_dynamics.beam import BeamModel
    from ucm_dynamics.system import MassOperator

    rng = np.random.default_rng(3)
    beam = BeamModel.from_params(n_elements=3)
    banded = beam.mass(beam.initial_state()[0])
    dense = beam.mass_solver.dense()
    diagonal = rng.uniform(0.5, 2.0, 7)
    spd = rng.normal(size=(4, 4))
    spd = spd @ spd.T + 4 * np.eye(4)
    cases = [
        (MassOperator.diagonal(diagonal), np.diag(diagonal)),
        (MassOperator.identity(5), np.eye(5)),
        (MassOperator.dense(spd), spd),
        (banded, dense),
    ]
    for operator, matrix in cases:
        n = matrix.shape[0]
        assert operator.n == n
        np.testing.assert_array_equal(operator.matrix(), matrix)
        A, b, a = rng.normal(size=(3, n)), rng.normal(size=3), rng.normal(size=n)
        X = rng.normal(size=(n, 4))
        np.testing.assert_allclose(operator.solve(X), np.linalg.solve(matrix, X), rtol=1e-9)
        np.testing.assert_allclose(operator.apply(X), matrix @ X, rtol=1e-12, atol=1e-15)
        ref = uk_force(A, b, a, MassMatrix.from_dense(matrix)).force
        for form in (uk_force, uk_force_gram):
            got = form(A, b, a, operator).force
            np.testing.assert_allclose(got, ref, rtol=1e-8, atol=1e-10 * np.abs(ref).max())
    kd = banded.bandwidth
    assert banded.kind == 'banded' and 0 < kd < banded.n - 1
    for j in range(banded.n):  # upper band storage: band[kd + i - j, j] = M[i, j]
        for i in range(max(0, j - kd), j + 1):
            assert banded.band[kd + i - j, j] == dense[i, j]
    assert not np.any(np.triu(dense, kd + 1))  # nothing outside the band

"""Property tests of the Udwadia-Kalaba solver (spec §1.3, §1.4); see README.md here."""

from __future__ import annotations

from dataclasses import dataclass

from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
import numpy as np
from scipy.linalg import null_space

from ucm_dynamics.fundamental import MassMatrix, uk_force, uk_force_gram

MAX_DIM = 8
TOL = 1e-10  # relative; the drawn problems have cond(A) <= 100 and cond(M) <= 25


@dataclass(frozen=True)
class Problem:
    A: np.ndarray  # (m, n), rank r
    rank: int
    M: np.ndarray | MassMatrix  # as passed to uk_force
    M_dense: np.ndarray
    a: np.ndarray  # (n,)
    x: np.ndarray  # (n,), b = A x is consistent
    other: np.ndarray  # (m,), an arbitrary (generally inconsistent) b
    rng_seed: int

    @property
    def b(self) -> np.ndarray:
        return self.A @ self.x


def orthogonal(rng: np.random.Generator, n: int) -> np.ndarray:
    Q, R = np.linalg.qr(rng.normal(size=(n, n)))
    return Q * np.sign(np.diag(R))


def vectors(size: int):
    return hnp.arrays(float, size, elements=st.floats(-10, 10, allow_subnormal=False))


@st.composite
def problems(draw, min_rows: int = 0) -> Problem:
    n = draw(st.integers(1, MAX_DIM))
    m = draw(st.integers(min_rows, MAX_DIM))
    r = draw(st.integers(0, min(m, n)))
    singular = draw(hnp.arrays(float, r, elements=st.floats(0.1, 10.0)))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    A = (orthogonal(rng, m)[:, :r] * singular) @ orthogonal(rng, n)[:, :r].T
    kind = draw(st.sampled_from(['dense', 'diagonal', 'factorised_dense', 'factorised_diagonal']))
    eigenvalues = draw(hnp.arrays(float, n, elements=st.floats(0.2, 5.0)))
    if 'diagonal' in kind:
        M_dense = np.diag(eigenvalues)
        M = eigenvalues if kind == 'diagonal' else MassMatrix.from_diagonal(eigenvalues)
    else:
        Q = orthogonal(rng, n)
        M_dense = (Q * eigenvalues) @ Q.T
        M = M_dense if kind == 'dense' else MassMatrix.from_dense(M_dense)
    return Problem(A, r, M, M_dense, draw(vectors(n)), draw(vectors(n)), draw(vectors(m)), seed)


def scale_of(*arrays: np.ndarray) -> float:
    return max([1.0] + [float(np.abs(x).max(initial=0.0)) for x in arrays])


@given(problems())
def test_consistent_constraints_hold_and_rank_is_exact(p):
    result = uk_force(p.A, p.b, p.a, p.M)
    assert result.rank == p.rank
    assert result.residual <= TOL * scale_of(p.b, p.A @ p.a)
    np.testing.assert_allclose(
        p.M_dense @ (result.acceleration - p.a), result.force, atol=TOL * scale_of(result.force)
    )


@given(problems(), st.data())
def test_force_is_the_unique_gauss_minimiser(p, data):
    force = uk_force(p.A, p.b, p.a, p.M).force
    Z = null_space(p.A) if p.A.shape[0] else np.eye(p.A.shape[1])
    if Z.shape[1] == 0:
        return  # the constraints fix q'' completely: F_C is the only feasible force
    z = Z @ data.draw(vectors(Z.shape[1]))
    alternative = force + p.M_dense @ z
    cost = alternative @ np.linalg.solve(p.M_dense, alternative)
    best = force @ np.linalg.solve(p.M_dense, force)
    gap = z @ p.M_dense @ z
    assert abs(cost - best - gap) <= TOL * scale_of(cost, best)


@given(problems())
def test_three_forms_agree(p):
    form1 = uk_force(p.A, p.other, p.a, p.M)
    form2 = uk_force_gram(p.A, p.other, p.a, p.M)
    weighted = uk_force(p.A, p.other, p.a, p.M, N=np.linalg.inv(p.M_dense))
    atol = 1e-9 * scale_of(form1.force)  # Gram form: cond squared
    np.testing.assert_allclose(form2.force, form1.force, atol=atol)
    np.testing.assert_allclose(weighted.force, form1.force, atol=TOL * scale_of(form1.force))
    assert form1.rank == form2.rank == weighted.rank == p.rank


@given(problems(min_rows=1), st.data())
def test_duplicated_or_scaled_row_changes_nothing(p, data):
    # consistent b: for inconsistent rows, copies and factors change the least-squares weights
    b = p.b
    reference = uk_force(p.A, b, p.a, p.M).force
    row = data.draw(st.integers(0, p.A.shape[0] - 1))
    factor = data.draw(st.floats(0.01, 100.0) | st.floats(-100.0, -0.01))
    doubled = uk_force(np.vstack([p.A, p.A[row]]), np.append(b, b[row]), p.a, p.M).force
    scaled_A, scaled_b = p.A.copy(), b.copy()
    scaled_A[row] *= factor
    scaled_b[row] *= factor
    scaled = uk_force(scaled_A, scaled_b, p.a, p.M).force
    atol = TOL * scale_of(reference)
    np.testing.assert_allclose(doubled, reference, atol=atol)
    np.testing.assert_allclose(scaled, reference, atol=atol)


@given(problems(min_rows=1))
def test_inconsistent_constraints_give_least_squares(p):
    result = uk_force(p.A, p.other, p.a, p.M)
    least = np.linalg.lstsq(p.A, p.other, rcond=None)[0]
    best_residual = np.linalg.norm(p.A @ least - p.other)
    assert abs(result.residual - best_residual) <= TOL * scale_of(p.other, p.A @ p.a)
    normal = p.A.T @ (p.A @ result.acceleration - p.other)
    assert np.abs(normal).max() <= TOL * 100 * scale_of(p.other, p.A @ p.a)


@given(problems(), st.floats(-5.0, 5.0), st.floats(0.1, 10.0))
def test_force_is_linear_and_scales_with_the_mass(p, factor, mass_factor):
    reference = uk_force(p.A, p.other, p.a, p.M_dense).force
    linear = uk_force(p.A, factor * p.other, factor * p.a, p.M_dense).force
    heavier = uk_force(p.A, p.other, p.a, mass_factor * p.M_dense).force
    atol = TOL * scale_of(reference) * max(1.0, abs(factor), mass_factor)
    np.testing.assert_allclose(linear, factor * reference, atol=atol)
    np.testing.assert_allclose(heavier, mass_factor * reference, atol=atol)


@given(problems(), st.data())
def test_weighted_force_is_feasible_and_minimal(p, data):
    n = p.A.shape[1]
    weights = data.draw(hnp.arrays(float, n, elements=st.floats(0.2, 5.0)))
    Q = orthogonal(np.random.default_rng(p.rng_seed + 1), n)
    N = (Q * weights) @ Q.T
    result = uk_force(p.A, p.b, p.a, p.M, N=N)
    assert result.residual <= TOL * scale_of(p.b, p.A @ p.a)
    Z = null_space(p.A @ np.linalg.inv(p.M_dense)) if p.A.shape[0] else np.eye(n)
    if Z.shape[1] == 0:
        return
    z = Z @ data.draw(vectors(Z.shape[1]))
    force = result.force
    gap = (force + z) @ N @ (force + z) - force @ N @ force - z @ N @ z
    assert abs(gap) <= TOL * scale_of(force @ N @ force, z @ N @ z)

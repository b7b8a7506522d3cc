"""Clamps as e = B f + C and the once-factorised reduced mass (spec §8)."""

import numpy as np
import pytest

from ucm_dynamics.beam import BeamModel, boundary, elements


def test_full_clamp_fixes_node_one_at_the_reference():
    model = BeamModel.from_params(n_elements=4, clamp='full')
    np.testing.assert_array_equal(model.clamp.fixed, np.arange(12))
    C = model.clamp.offset()
    assert {i for i in np.nonzero(C)[0]} == {3, 7, 11}  # e4, e8, e12 = 1
    assert model.n_free == 12 * 4
    assert model.free_index(4, '1', 0) == 12 * 3  # tip x: 12(n_e − 1) + 1, 1-based


def test_partial_clamp_fixes_e1_e2_e3_e7_e9_e10():
    model = BeamModel.from_params(n_elements=4, clamp='partial')
    np.testing.assert_array_equal(model.clamp.fixed + 1, [1, 2, 3, 7, 9, 10])
    assert np.all(model.clamp.offset() == 0.0)
    assert model.n_free == 12 * 5 - 6


@pytest.mark.parametrize('clamp', boundary.CLAMPS)
@pytest.mark.parametrize('element', elements.ELEMENTS)
def test_selection_matrix_and_reduced_mass(clamp, element):
    model = BeamModel.from_params(element=element, n_elements=3, clamp=clamp)
    B = model.clamp.selection_matrix()
    rng = np.random.default_rng(30)
    f = rng.standard_normal(model.n_free)
    np.testing.assert_array_equal(model.clamp.expand(f), B @ f + model.clamp.offset())
    M = np.kron(model.scalar_mass, np.eye(3))
    M_f = B.T @ M @ B
    np.testing.assert_allclose(model.mass_solver.dense(), M_f, rtol=1e-15)
    assert model.mass_solver.kronecker == (clamp == 'full')
    rhs = rng.standard_normal(model.n_free)
    x = model.mass_solver.solve(rhs)
    np.testing.assert_allclose(M_f @ x, rhs, rtol=1e-9, atol=1e-9 * np.abs(rhs).max())


def test_banded_path_of_a_large_beam_solves_too():
    model = BeamModel.from_params(n_elements=60, clamp='partial')
    assert model.mass_solver.inverse is None  # too big for the dense inverse
    rng = np.random.default_rng(31)
    rhs = rng.standard_normal(model.n_free)
    residual = model.mass_solver.dense() @ model.mass_solver.solve(rhs) - rhs
    assert np.abs(residual).max() < 1e-9


def test_bad_clamp():
    with pytest.raises(ValueError, match='`clamp`'):
        BeamModel.from_params(clamp='pinned')

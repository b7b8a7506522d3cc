"""Exact mass matrix and gravity force (spec §4) against the spec's tables and an
independent Gauss integration of ρ SᵀS."""

import numpy as np
import pytest

from ucm_dynamics.beam import elements, mass, quadrature

L, B, H, RHO, N_EL = 0.35, 7e-3, 5e-3, 2150.0, 5
l = L / N_EL


def test_classical_element_matches_the_spec_table():
    m = mass.element_mass_scalar('classical', l, B, H, RHO)
    hermite = (
        RHO
        * B
        * H
        * l
        / 420
        * np.array(
            [
                [156, 22 * l, 54, -13 * l],
                [22 * l, 4 * l**2, 13 * l, -3 * l**2],
                [54, 13 * l, 156, -22 * l],
                [-13 * l, -3 * l**2, -22 * l, 4 * l**2],
            ]
        )
    )
    np.testing.assert_allclose(m[np.ix_([0, 1, 4, 5], [0, 1, 4, 5])], hermite, rtol=1e-13)
    pair = np.array([[2, 1], [1, 2]]) * l / 6
    np.testing.assert_allclose(m[np.ix_([2, 6], [2, 6])], RHO * B**3 * H / 12 * pair, rtol=1e-13)
    np.testing.assert_allclose(m[np.ix_([3, 7], [3, 7])], RHO * B * H**3 / 12 * pair, rtol=1e-13)
    assert m[0, 2] == m[1, 3] == m[2, 3] == 0.0


def test_lower_order_yz_block_matches_the_spec():
    m = mass.element_mass_scalar('lower', l, B, H, RHO)
    pair = np.array([[2, 1], [1, 2]]) * l / 6
    np.testing.assert_allclose(
        m[np.ix_([3, 7], [3, 7])], RHO * B**3 * H**3 / 144 * pair, rtol=1e-13
    )


@pytest.mark.parametrize('element', elements.ELEMENTS)
def test_exact_mass_equals_gauss_integration(element):
    pts, w = quadrature.box_rule((6, 3, 3), l, B, H)
    s = elements.shape_functions(element, pts[:, 0], pts[:, 1], pts[:, 2], l)
    numeric = RHO * np.einsum('p,pa,pb->ab', w, s, s)
    exact = mass.element_mass_scalar(element, l, B, H, RHO)
    np.testing.assert_allclose(exact, numeric, rtol=1e-12, atol=1e-12 * np.abs(exact).max())


@pytest.mark.parametrize('element', elements.ELEMENTS)
def test_total_mass_and_gravity(element):
    m = mass.mass_scalar(element, N_EL, L, B, H, RHO)
    P = elements.vectors_per_node(element)
    translation = np.zeros(m.shape[0])
    translation[::P] = 1.0  # unit velocity of every position vector: a rigid translation
    assert translation @ m @ translation == pytest.approx(RHO * B * H * L, rel=1e-14)
    Q = mass.gravity_force(element, N_EL, L, B, H, RHO, 9.81)
    assert Q[..., 2].sum() == pytest.approx(-0.2583708750, abs=1e-12)
    assert np.all(Q[..., :2] == 0.0)
    M = mass.mass_matrix(element, N_EL, L, B, H, RHO)
    assert np.allclose(M, M.T) and np.all(np.linalg.eigvalsh(M) > 0)


def test_classical_gravity_element_vector():
    Q = mass.gravity_force('classical', 1, l, B, H, RHO, 9.81)
    expected = -RHO * 9.81 * B * H * l * np.array([0.5, l / 12, 0, 0, 0.5, -l / 12, 0, 0])
    np.testing.assert_allclose(Q[..., 2].ravel(), expected, rtol=1e-14, atol=1e-20)

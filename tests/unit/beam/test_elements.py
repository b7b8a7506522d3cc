"""Shape functions of the three ANCF elements: the interpolation check of spec §2.4."""

import numpy as np
import pytest

from ucm_dynamics.beam import elements

LENGTH = 0.0437
MONOMIALS = {
    # exponents (x, y, z) of the claimed field of each element (spec §2)
    'classical': [
        (0, 0, 0),
        (1, 0, 0),
        (0, 1, 0),
        (0, 0, 1),
        (1, 1, 0),
        (1, 0, 1),
        (2, 0, 0),
        (3, 0, 0),
    ],
    'lower': [
        (0, 0, 0),
        (1, 0, 0),
        (0, 1, 0),
        (0, 0, 1),
        (1, 1, 0),
        (1, 0, 1),
        (0, 1, 1),
        (1, 1, 1),
    ],
    '3253': [
        (0, 0, 0),
        (1, 0, 0),
        (0, 1, 0),
        (0, 0, 1),
        (1, 1, 0),
        (1, 0, 1),
        (2, 0, 0),
        (3, 0, 0),
        (0, 1, 1),
        (1, 1, 1),
    ],
}


def _random_points(rng, n=40):
    return np.column_stack(
        (
            rng.uniform(0, LENGTH, n),
            rng.uniform(-3.5e-3, 3.5e-3, n),
            rng.uniform(-2.5e-3, 2.5e-3, n),
        )
    )


@pytest.mark.parametrize('element', elements.ELEMENTS)
def test_interpolation_matrix_is_identity(element):
    D = elements.interpolation_matrix(element, LENGTH)
    assert D.shape == (2 * elements.vectors_per_node(element),) * 2
    np.testing.assert_allclose(D, np.eye(D.shape[0]), atol=1e-14)


def test_perturbed_shape_functions_fail_the_check(monkeypatch):
    # the check must be able to fail: swap s_2 (r_x,A) for l(ξ − ξ²) and D is no longer I
    table = dict(elements._TABLE)
    ops, factors = table['classical']
    bad = list(factors)
    bad[1] = (((0.0, 1.0, -1.0), 1), '1')
    monkeypatch.setitem(elements._TABLE, 'classical', (ops, bad))
    D = elements.interpolation_matrix('classical', LENGTH)
    assert np.abs(D - np.eye(8)).max() > 0.1


@pytest.mark.parametrize('element', elements.ELEMENTS)
def test_shape_functions_span_exactly_the_claimed_monomials(element):
    rng = np.random.default_rng(1)
    pts = _random_points(rng)
    s = elements.shape_functions(element, pts[:, 0], pts[:, 1], pts[:, 2], LENGTH)
    basis = np.column_stack(
        [pts[:, 0] ** a * pts[:, 1] ** b * pts[:, 2] ** c for a, b, c in MONOMIALS[element]]
    )
    assert len(MONOMIALS[element]) == s.shape[1]
    coefficients, *_ = np.linalg.lstsq(basis, s, rcond=None)
    np.testing.assert_allclose(basis @ coefficients, s, atol=1e-12)
    assert np.linalg.matrix_rank(coefficients) == s.shape[1]  # a basis, not just a subset


@pytest.mark.parametrize('element', elements.ELEMENTS)
def test_partition_of_unity(element):
    rng = np.random.default_rng(2)
    pts = _random_points(rng)
    s = elements.shape_functions(element, pts[:, 0], pts[:, 1], pts[:, 2], LENGTH)
    P = elements.vectors_per_node(element)
    np.testing.assert_allclose(s[:, 0] + s[:, P], 1.0, atol=1e-15)


@pytest.mark.parametrize('element', elements.ELEMENTS)
def test_reference_configuration_reproduces_position_and_unit_gradient(element):
    rng = np.random.default_rng(3)
    n_el, k = 8, 5
    nodes = elements.reference_nodes(element, n_el, n_el * LENGTH)
    e_k = elements.element_coordinates(nodes)[k]
    pts = _random_points(rng)
    r = elements.interpolate(element, e_k, pts, LENGTH)
    np.testing.assert_allclose(r, pts + np.array([k * LENGTH, 0.0, 0.0]), atol=1e-15)
    F = elements.deformation_gradient(e_k, elements.shape_gradients(element, pts, LENGTH))
    np.testing.assert_allclose(F, np.broadcast_to(np.eye(3), F.shape), atol=1e-13)


@pytest.mark.parametrize('element', elements.ELEMENTS)
def test_gradients_match_finite_differences(element):
    rng = np.random.default_rng(4)
    pts = _random_points(rng, 10)
    G = elements.shape_gradients(element, pts, LENGTH)
    h = 1e-6
    for axis in range(3):
        step = np.zeros(3)
        step[axis] = h
        plus, minus = pts + step, pts - step
        fd = (
            elements.shape_functions(element, *plus.T, LENGTH)
            - elements.shape_functions(element, *minus.T, LENGTH)
        ) / (2 * h)
        np.testing.assert_allclose(G[..., axis], fd, rtol=1e-7, atol=1e-9)


def test_unknown_element_is_a_one_line_value_error():
    with pytest.raises(ValueError, match='`element`'):
        elements.vectors_per_node('4-node')

"""Gauss–Legendre box rules and the integration schemes of spec §7."""

import numpy as np
import pytest

from ucm_dynamics.beam import quadrature

L, B, H = 0.07, 7e-3, 5e-3


@pytest.mark.parametrize('scheme', list(quadrature.SCHEMES))
def test_weights_sum_to_element_volume(scheme):
    (_, w_dist), (_, w_vol) = quadrature.scheme_rules(scheme, L, B, H)
    assert w_dist.sum() == pytest.approx(L * B * H, rel=1e-14)
    assert w_vol.sum() == pytest.approx(L * B * H, rel=1e-14)


def test_five_by_three_by_three_is_exact_to_degree_nine_five_five():
    pts, w = quadrature.box_rule((5, 3, 3), L, B, H)
    x, y, z = pts.T
    approx = np.sum(w * x**9 * y**4 * z**4)
    exact = (L**10 / 10) * (2 * (B / 2) ** 5 / 5) * (2 * (H / 2) ** 5 / 5)
    assert approx == pytest.approx(exact, rel=1e-12)


def test_sri_volumetric_points_lie_on_the_centreline():
    (pd, _), (pv, wv) = quadrature.scheme_rules('sri', L, B, H)
    assert pd.shape == (45, 3) and pv.shape == (5, 3)
    np.testing.assert_array_equal(pv[:, 1:], 0.0)
    _, wx = np.polynomial.legendre.leggauss(5)
    np.testing.assert_allclose(wv, wx * (L / 2) * B * H, rtol=1e-14)  # b h ∫ dx, [R-3]


def test_bad_scheme_and_count():
    with pytest.raises(ValueError, match='`integration`'):
        quadrature.scheme_rules('selective', L, B, H)
    with pytest.raises(ValueError, match='`n`'):
        quadrature.gauss_legendre(0)

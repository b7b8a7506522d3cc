"""Hyperelastic laws: stress = gradient of energy, stress-free reference, objectivity,
an analytic uniaxial case and parameter validation (spec §5–§6)."""

import numpy as np
import pytest

from ucm_dynamics.beam import materials

LAWS = {
    'neo_hookean': materials.neo_hookean(),
    'mooney_rivlin': materials.mooney_rivlin(),
    'yeoh': materials.yeoh(),
}


def _rotation(rng):
    Q, R = np.linalg.qr(rng.standard_normal((3, 3)))
    Q = Q * np.sign(np.diag(R))
    return Q if np.linalg.det(Q) > 0 else -Q


def _random_F(rng, n=6, size=0.1):
    return np.eye(3) + size * rng.standard_normal((n, 3, 3))


@pytest.mark.parametrize('name', list(LAWS))
def test_first_piola_is_the_gradient_of_the_energy(name):
    law = LAWS[name]
    rng = np.random.default_rng(10)
    F = _random_F(rng)
    P = materials.first_piola(F, law.code, law.params)
    h = 1e-7
    for i in range(3):
        for j in range(3):
            dF = np.zeros((3, 3))
            dF[i, j] = h
            fd = (
                materials.energy_density(F + dF, law.code, law.params)
                - materials.energy_density(F - dF, law.code, law.params)
            ) / (2 * h)
            np.testing.assert_allclose(P[:, i, j], fd, rtol=2e-6, atol=1e-3 * law.mu10 * 1e-3)


@pytest.mark.parametrize('name', list(LAWS))
def test_reference_state_has_zero_energy_and_stress(name):
    law = LAWS[name]
    eye = np.eye(3)[None]
    assert np.abs(materials.energy_density(eye, law.code, law.params)).max() < 1e-9
    assert np.abs(materials.first_piola(eye, law.code, law.params)).max() < 1e-9


@pytest.mark.parametrize('name', list(LAWS))
def test_objectivity(name):
    law = LAWS[name]
    rng = np.random.default_rng(11)
    F = _random_F(rng)
    R = _rotation(rng)
    U = materials.energy_density(F, law.code, law.params)
    P = materials.first_piola(F, law.code, law.params)
    np.testing.assert_allclose(
        materials.energy_density(R @ F, law.code, law.params), U, rtol=1e-10, atol=1e-6
    )
    np.testing.assert_allclose(
        materials.first_piola(R @ F, law.code, law.params), R @ P, rtol=1e-9, atol=1e-3
    )


def test_neo_hookean_incompressible_uniaxial_stretch_matches_the_closed_form():
    mu = 1.906036e6
    law = materials.neo_hookean(mu)
    lam = 1.3
    F = np.diag([lam, lam**-0.5, lam**-0.5])[None]
    sigma = materials.first_piola(F, law.code, law.params)[0] @ F[0].T  # J = 1
    assert sigma[0, 0] - sigma[1, 1] == pytest.approx(mu * (lam**2 - 1 / lam), rel=1e-12)


def test_distortional_part_ignores_pure_dilatation():
    rng = np.random.default_rng(12)
    F = _random_F(rng)
    for law in LAWS.values():
        U = materials.distortional_energy(F, law.code, law.params)
        np.testing.assert_allclose(
            materials.distortional_energy(1.2 * F, law.code, law.params), U, rtol=1e-10, atol=1e-6
        )


def test_pk2_closed_form_of_neo_hookean_equals_inverse_F_times_P():
    rng = np.random.default_rng(13)
    F = _random_F(rng)
    law = LAWS['neo_hookean']
    S = materials.second_piola_neo_hookean(F, law.mu10, law.kappa)
    np.testing.assert_allclose(
        S, materials.second_piola(F, law.code, law.params), rtol=1e-9, atol=1e-3
    )
    np.testing.assert_allclose(S, np.swapaxes(S, -1, -2), rtol=1e-9, atol=1e-3)


@pytest.mark.parametrize(
    ('build', 'name'),
    [
        (lambda: materials.neo_hookean(mu=-1.0), '`mu`'),
        (lambda: materials.neo_hookean(kappa=0.0), '`kappa`'),
        (lambda: materials.mooney_rivlin(mu01=-2e5), '`mu10` and `mu01`'),
        (lambda: materials.yeoh(mu10=float('nan')), '`mu10`'),
        (lambda: materials.Material('neo_hookean', mu10=1e6, mu20=1.0), '`mu20`'),
        (lambda: materials.from_name('ogden'), '`material`'),
    ],
)
def test_bad_constants_are_one_line_value_errors(build, name):
    with pytest.raises(ValueError, match=name) as info:
        build()
    assert '\n' not in str(info.value)


def test_kernel_encoding():
    law = materials.yeoh()
    assert law.code == 2
    np.testing.assert_array_equal(law.params, [0.545235e6, 0.0, 0.0610498e6, -0.000802537e6, 1e9])
    assert materials.neo_hookean().params[0] == pytest.approx(1.906036e6 / 2)

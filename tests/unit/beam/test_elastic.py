"""Numpy reference kernels: Q = ∂U/∂E for every element and material, stress-free
reference, rigid-motion invariance, objectivity and a homogeneous stretch (spec §6–§7)."""

import numpy as np
from oracles import beam_elastic as elastic
import pytest

from ucm_dynamics.beam import BeamModel, elements, materials

LAWS = {
    'neo_hookean': materials.neo_hookean(),
    'mooney_rivlin': materials.mooney_rivlin(),
    'yeoh': materials.yeoh(),
}


def _rotation(angle_axis):
    theta = np.linalg.norm(angle_axis)
    k = np.asarray(angle_axis) / theta
    Kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(theta) * Kx + (1 - np.cos(theta)) * Kx @ Kx


def _deformed(model, rng, size=1e-3):
    E = model.reference.copy()
    return E + size * rng.standard_normal(E.shape)


@pytest.mark.parametrize('element', elements.ELEMENTS)
@pytest.mark.parametrize('material', list(LAWS))
@pytest.mark.parametrize('integration', ['full', 'sri'])
def test_force_is_the_gradient_of_the_energy(element, material, integration):
    model = BeamModel.from_params(
        element=element, n_elements=2, integration=integration, material=LAWS[material]
    )
    rng = np.random.default_rng(20)
    E = _deformed(model, rng, 2e-3)
    args = model.kernel_args
    Q = elastic.elastic_force(E, *args)
    h = 1e-7
    fd = np.zeros(E.size)
    for i in range(E.size):
        dE = np.zeros(E.size)
        dE[i] = h
        dE = dE.reshape(E.shape)
        fd[i] = (elastic.elastic_energy(E + dE, *args) - elastic.elastic_energy(E - dE, *args)) / (
            2 * h
        )
    scale = np.abs(Q).max()
    assert scale > 1.0  # a genuinely stressed state
    np.testing.assert_allclose(Q.ravel(), fd, rtol=0, atol=1e-6 * scale)


@pytest.mark.parametrize('element', elements.ELEMENTS)
def test_reference_configuration_is_stress_free(element):
    model = BeamModel.from_params(element=element, n_elements=8, integration='full')
    args = model.kernel_args
    force_scale = model.material_params[4] * model.params.width * model.params.height  # κ A
    assert np.abs(elastic.elastic_force(model.reference, *args)).max() < 1e-13 * force_scale
    assert abs(elastic.elastic_energy(model.reference, *args)) < 1e-18 * force_scale


@pytest.mark.parametrize('element', elements.ELEMENTS)
def test_rigid_rotation_and_translation_give_zero_force(element):
    model = BeamModel.from_params(
        element=element, n_elements=4, integration='full', material=LAWS['mooney_rivlin']
    )
    R = _rotation([0.3, -1.1, 0.7])
    E = model.reference @ R.T  # rotates positions and gradients alike
    E[:, 0] += [0.2, -0.1, 0.05]  # translation acts on positions only
    args = model.kernel_args
    force_scale = model.material_params[4] * model.params.width * model.params.height
    assert np.abs(elastic.elastic_force(E, *args)).max() < 1e-12 * force_scale
    assert abs(elastic.elastic_energy(E, *args)) < 1e-17 * force_scale


def test_force_rotates_with_the_body():
    model = BeamModel.from_params(element='3253', n_elements=3, material=LAWS['yeoh'])
    rng = np.random.default_rng(21)
    E = _deformed(model, rng)
    R = _rotation([1.0, 0.4, -0.2])
    args = model.kernel_args
    Q = elastic.elastic_force(E, *args)
    np.testing.assert_allclose(
        elastic.elastic_force(E @ R.T, *args), Q @ R.T, rtol=0, atol=1e-9 * np.abs(Q).max()
    )


@pytest.mark.parametrize('integration', ['full', 'sri', 'reduced'])
def test_homogeneous_stretch_energy_is_exact(integration):
    # r = (λx, y, z): F = diag(λ, 1, 1) everywhere, so U = V [μ10(λ^{-2/3}(λ²+2) − 3)
    # + ½κ(λ−1)²] for every quadrature rule
    model = BeamModel.from_params(n_elements=3, integration=integration)
    lam = 1.01
    E = model.reference.copy()
    E[:, 0, 0] *= lam
    E[:, 1, 0] = lam
    mu10, kappa = model.material_params[0], model.material_params[4]
    p = model.params
    V = p.length * p.width * p.height
    expected = V * (mu10 * (lam ** (-2 / 3) * (lam**2 + 2) - 3) + 0.5 * kappa * (lam - 1) ** 2)
    assert elastic.elastic_energy(E, *model.kernel_args) == pytest.approx(expected, rel=1e-12)

"""Tangent stiffness K_f = ∂Q_el,f/∂f of the reduced beam (issue 13).

The analytic tangent (compiled, ``elastic_numba``) is checked against central differences
of the numpy reference force (``elastic``, an independent formulation of Q) for every
element, material and quadrature; the coloured banded differences against plain
column-by-column differences; and symmetry, which holds only because Q is the gradient of
one energy.
"""

import numpy as np
import pytest

from ucm_dynamics.beam import BeamModel, elastic_compiled, tangent
from ucm_dynamics.beam.implicit import BeamSystem

MATERIALS = {
    'neo_hookean': {},
    'mooney_rivlin': {'mu10': 0.5e6, 'mu01': 0.45e6},
    'yeoh': {'mu10': 0.9e6, 'mu20': 0.2e6, 'mu30': 0.05e6},
}


def _deformed(model: BeamModel, seed: int, scale: float = 2e-3) -> np.ndarray:
    """A generic state: every coordinate (positions [m], gradients [–]) perturbed."""
    rng = np.random.default_rng(seed)
    return model.initial_state()[0] + scale * rng.standard_normal(model.n_free)


def _plain_differences(model: BeamModel, f: np.ndarray, step: float = 1e-6) -> np.ndarray:
    """∂Q_el,f/∂f one column at a time (unsymmetrised), numpy reference force."""
    K = np.empty((model.n_free, model.n_free))
    for j in range(model.n_free):
        d = np.zeros(model.n_free)
        d[j] = step
        K[:, j] = (model.elastic_force(f + d) - model.elastic_force(f - d)) / (2 * step)
    return K


@pytest.mark.parametrize('element', ['classical', 'lower', '3253'])
@pytest.mark.parametrize('material', list(MATERIALS))
@pytest.mark.parametrize('integration', ['full', 'reduced', 'sri'])
def test_analytic_tangent_matches_differences_of_the_reference_force(
    element, material, integration
):
    model = BeamModel.from_params(
        n_elements=3, element=element, material=material, integration=integration,
        **MATERIALS[material],
    )  # fmt: skip
    f = _deformed(model, seed=13)
    K = tangent.banded_to_dense(tangent.tangent_banded(model, f))  # analytic
    K_fd = tangent.banded_to_dense(tangent.tangent_banded(model, f, method='fd'))
    # central differences with step 1e-6: truncation and round-off ~1e-9 relative
    assert np.abs(K - K_fd).max() <= 1e-6 * np.abs(K).max()


def test_raw_differences_are_symmetric_and_equal_the_analytic_tangent():
    """No symmetrisation anywhere on the difference side: a true Hessian."""
    model = BeamModel.from_params(n_elements=3, clamp='partial', material='mooney_rivlin',
                                  mu10=0.5e6, mu01=0.45e6)  # fmt: skip
    f = _deformed(model, seed=5)
    K_raw = _plain_differences(model, f)
    scale = np.abs(K_raw).max()
    assert np.abs(K_raw - K_raw.T).max() <= 1e-6 * scale
    K = tangent.banded_to_dense(tangent.tangent_banded(model, f))
    assert np.abs(K - K_raw).max() <= 1e-6 * scale
    # the analytic element matrices are symmetric within each 3x3 diagonal block too
    Ke = elastic_compiled.elastic_tangent_numba(model.nodes(f), *model.kernel_args)
    assert np.abs(Ke - Ke.transpose(0, 2, 1)).max() <= 1e-12 * np.abs(Ke).max()


def test_coloured_band_equals_plain_differences():
    model = BeamModel.from_params(n_elements=7, element='3253', material='yeoh',
                                  **MATERIALS['yeoh'])  # fmt: skip
    f = _deformed(model, seed=2)
    K_raw = _plain_differences(model, f)
    ab = tangent.tangent_banded(model, f, method='fd')
    assert ab.shape == (2 * 3 * 5, model.n_free)  # kd = 2 · 3P − 1 = 29
    np.testing.assert_allclose(
        tangent.banded_to_dense(ab), 0.5 * (K_raw + K_raw.T), rtol=0,
        atol=1e-7 * np.abs(K_raw).max(),
    )  # fmt: skip
    # nothing lies outside the band: nodes more than one apart do not interact
    i, j = np.indices(K_raw.shape)
    assert np.all(K_raw[np.abs(i - j) > 29] == 0.0)


def test_tangent_of_the_thirty_element_beam_along_random_directions():
    """The production model (compiled force, SRI) at a state of its own free fall."""
    model = BeamModel.from_params(n_elements=30, backend='numba')
    f = _deformed(model, seed=3, scale=1e-3)
    K = tangent.banded_to_dense(tangent.tangent_banded(model, f))
    rng = np.random.default_rng(4)
    for _ in range(3):
        d = rng.standard_normal(model.n_free)
        eps = 1e-7
        dQ = (model.elastic_force(f + eps * d) - model.elastic_force(f - eps * d)) / (2 * eps)
        assert np.abs(K @ d - dQ).max() <= 1e-6 * np.abs(dQ).max()


def test_volumetric_and_distortional_parts_add_up_to_the_tangent():
    for integration in ('sri', 'full'):
        model = BeamModel.from_params(n_elements=4, integration=integration)
        kernels = tangent.reduced_kernels(model)
        f = _deformed(model, seed=8)
        whole = kernels.tangent_band(f)
        parts = kernels.tangent_band(f, elastic_compiled.DISTORTIONAL) + kernels.tangent_band(
            f, elastic_compiled.VOLUMETRIC
        )
        assert np.abs(whole - parts).max() <= 1e-14 * np.abs(whole).max()
        system = BeamSystem.of(model)
        np.testing.assert_array_equal(
            system.tangent_part_banded(0.0, f, f, 'stiff'),
            kernels.tangent_band(f, elastic_compiled.VOLUMETRIC),
        )


def test_the_coarse_soft_tangent_is_the_distortional_hessian_of_a_coarser_rule():
    """K_soft of the split system (`tangent.soft_kernels`, 3×2×2 points for SRI and 'full')
    is the exact Hessian of its own quadrature (central differences of that rule's force)
    and close to the model's distortional tangent (it only steers Newton)."""
    for integration in ('sri', 'full'):
        model = BeamModel.from_params(n_elements=4, integration=integration)
        coarse = tangent.soft_kernels(model)
        assert coarse.args[0].shape[0] == 12
        f = _deformed(model, seed=8)
        soft = BeamSystem.of(model).tangent_part_banded(0.0, f, f, 'soft')
        np.testing.assert_array_equal(soft, coarse.tangent_band(f, elastic_compiled.DISTORTIONAL))
        exact = tangent.reduced_kernels(model).tangent_band(f, elastic_compiled.DISTORTIONAL)
        assert 1e-3 * np.abs(exact).max() < np.abs(soft - exact).max()  # not the same rule
        assert np.abs(soft - exact).max() <= 0.1 * np.abs(exact).max()
        # the Hessian of the coarse rule's distortional energy, by differences of its force
        distortional = np.array(model.material_params, dtype=float)
        distortional[4] = 0.0
        args = (*coarse.args[:4], model.material_code, distortional)
        probe = elastic_compiled.ReducedKernels(
            model.clamp.free, model.clamp.fixed, model.clamp.fixed_values, model.reference, *args
        )
        d = np.random.default_rng(5).standard_normal(model.n_free)
        eps = 1e-7
        dQ = (probe.force(f + eps * d) - probe.force(f - eps * d)) / (2 * eps)
        K = tangent.banded_to_dense(soft)
        assert np.abs(K @ d - dQ).max() <= 1e-6 * np.abs(dQ).max()


def test_compiled_reduced_force_has_the_bits_of_the_model():
    model = BeamModel.from_params(n_elements=30, backend='numba', clamp='partial')
    f = _deformed(model, seed=9)
    kernels = tangent.reduced_kernels(model)
    np.testing.assert_array_equal(kernels.force(f), model.elastic_force(f))
    fn, args = kernels.compiled_force(model.gravity_force_f)
    np.testing.assert_array_equal(fn(f, *args), model.gravity_force_f - model.elastic_force(f))


def test_undeformed_tangent_gives_the_stable_step_of_the_spec():
    """ω_max from the analytic K matches 2/ω_max = 2.74e-6 s for 30 elements (spec §15)."""
    import scipy.linalg

    model = BeamModel.from_params(n_elements=30)
    K = tangent.banded_to_dense(tangent.tangent_banded(model))
    top = scipy.linalg.eigh(K, model.mass_solver.dense(), eigvals_only=True)[-1]
    assert 2.0 / np.sqrt(top) == pytest.approx(2.74e-6, rel=0.01)


def test_validation_names_the_parameter():
    model = BeamModel.from_params(n_elements=2)
    with pytest.raises(ValueError, match='`method` must be one of'):
        tangent.tangent_banded(model, method='complex_step')
    with pytest.raises(ValueError, match='`step` must be a positive'):
        tangent.tangent_banded(model, method='fd', step=0.0)
    with pytest.raises(ValueError, match='`parts` must be 1, 2 or 3'):
        tangent.reduced_kernels(model).tangent_band(model.initial_state()[0], 4)
    with pytest.raises(ValueError, match='`tangent` must be one of'):
        BeamSystem.of(model, 'exact')

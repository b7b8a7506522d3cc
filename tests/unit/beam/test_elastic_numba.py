"""Compiled elastic kernel (``elastic_numba``) against independent formulations (spec §5–§7).

- a straightforward per-point numpy version written here (det, inverse, F⁻ᵀ forms of §6);
- the vectorised numpy oracle ``tests/oracles/beam_elastic.py`` with its own shape
  functions and quadrature, while the kernel gets the gradients of ``classical_gradients``
  (written separately from ``ucm_dynamics.beam.elements``);
- the gradient of its own energy (finite differences), closed-form energies of homogeneous
  deformations, objectivity, translation invariance and bit-reproducibility.
"""

import dataclasses

import numba
import numpy as np
from oracles import beam_elastic as elastic
import pytest

from ucm_dynamics.beam import BeamModel, elastic_compiled, materials
from ucm_dynamics.beam.elastic_compiled import elastic_energy_numba, elastic_force_numba
from ucm_dynamics.beam.elastic_numba import classical_gradients, classical_reference_nodes

L, B, H = 0.35, 7e-3, 5e-3
LAWS = {
    'neo_hookean': materials.neo_hookean(),
    'mooney_rivlin': materials.mooney_rivlin(),
    'yeoh': materials.yeoh(),
}
RULES = {'full': ((5, 3, 3), (5, 3, 3)), 'sri': ((5, 3, 3), (5, 1, 1))}
RTOL = 1e-12


def _rules(scheme, n_elements):
    l = L / n_elements
    (cd, cv) = RULES[scheme]
    return (*classical_gradients(cd, l, B, H), *classical_gradients(cv, l, B, H))


def _deformed(n_elements, rng, size=2e-3):
    """Random state near the straight beam: positions scaled by l, gradients O(size)."""
    E = classical_reference_nodes(n_elements, L)
    scale = np.array([L / n_elements, 1.0, 1.0, 1.0])[None, :, None]
    return E + size * scale * rng.standard_normal(E.shape)


def _relative(a, b):
    return np.abs(np.asarray(a) - np.asarray(b)).max() / np.abs(b).max()


# --- a straightforward numpy formulation (one point at a time, F⁻ᵀ and det) ----------------


def _piola_and_energy(F, code, params, volumetric):
    mu10, mu01, mu20, mu30, kappa = params
    J = np.linalg.det(F)
    if volumetric:
        return kappa * (J - 1.0) * J * np.linalg.inv(F).T, 0.5 * kappa * (J - 1.0) ** 2
    F_inv_T = np.linalg.inv(F).T
    C = F.T @ F
    I1 = np.trace(C)
    I2 = 0.5 * (I1**2 - np.trace(C @ C))
    I1_bar, I2_bar = J ** (-2.0 / 3.0) * I1, J ** (-4.0 / 3.0) * I2
    dI1 = 2.0 * J ** (-2.0 / 3.0) * (F - I1 / 3.0 * F_inv_T)
    dI2 = 2.0 * J ** (-4.0 / 3.0) * (I1 * F - F @ C - 2.0 / 3.0 * I2 * F_inv_T)
    d = I1_bar - 3.0
    if code == 0:
        return mu10 * dI1, mu10 * d
    if code == 1:
        return mu10 * dI1 + mu01 * dI2, mu10 * d + mu01 * (I2_bar - 3.0)
    W1 = mu10 + 2.0 * mu20 * d + 3.0 * mu30 * d**2
    return W1 * dI1, mu10 * d + mu20 * d**2 + mu30 * d**3


def _straightforward(E, gd, wd, gv, wv, code, params):
    P = E.shape[1]
    Q = np.zeros_like(E)
    U = 0.0
    for k in range(E.shape[0] - 1):
        e = np.concatenate((E[k], E[k + 1]))  # (2P, 3): rows are the nodal vectors e_a
        for grads, weights, volumetric in ((gd, wd, False), (gv, wv, True)):
            for G, w in zip(grads, weights, strict=True):
                F = e.T @ G  # F = Σ_a e_a ∇s_aᵀ
                stress, density = _piola_and_energy(F, code, params, volumetric)
                U += w * density
                Qk = w * (stress @ G.T).T  # row a: P ∇s_a
                Q[k] += Qk[:P]
                Q[k + 1] += Qk[P:]
    return Q, U


@pytest.mark.parametrize('material', list(LAWS))
@pytest.mark.parametrize('scheme', list(RULES))
def test_matches_a_straightforward_numpy_formulation(material, scheme):
    law = LAWS[material]
    rng = np.random.default_rng(7)
    rules = _rules(scheme, 3)
    for size in (2e-3, 5e-2):  # small strains and large ones
        E = _deformed(3, rng, size)
        Q_ref, U_ref = _straightforward(E, *rules, law.code, law.params)
        Q = elastic_force_numba(E, *rules, law.code, law.params)
        U = elastic_energy_numba(E, *rules, law.code, law.params)
        assert _relative(Q, Q_ref) < RTOL
        assert abs(U - U_ref) < RTOL * abs(U_ref)


def test_generic_gradients_of_five_vectors_per_node():
    """The kernel is not tied to the classical element: random ∇s, P = 5 (as for 3253)."""
    rng = np.random.default_rng(8)
    n_nodes, P = 4, 5
    E = np.zeros((n_nodes, P, 3))
    E[:, 1:4] = np.eye(3)
    # Gradients G0 with e_refᵀ G0 = I, perturbed: F = I + O(0.1), J > 0 at every point.
    G0 = np.linalg.pinv(np.concatenate((E[0], E[1])).T)
    gd = G0 + 0.05 * rng.standard_normal((7, 2 * P, 3))
    gv = G0 + 0.05 * rng.standard_normal((2, 2 * P, 3))
    E += 0.05 * rng.standard_normal(E.shape)
    wd, wv = rng.uniform(0.5, 1.5, 7), rng.uniform(0.5, 1.5, 2)
    for law in LAWS.values():
        Q_ref, U_ref = _straightforward(E, gd, wd, gv, wv, law.code, law.params)
        assert _relative(elastic_force_numba(E, gd, wd, gv, wv, law.code, law.params), Q_ref) < (
            RTOL
        )
        U = elastic_energy_numba(E, gd, wd, gv, wv, law.code, law.params)
        assert abs(U - U_ref) < RTOL * abs(U_ref)


# --- against the team's numpy reference (independent shape functions and quadrature) -----


@pytest.mark.parametrize('material', list(LAWS))
@pytest.mark.parametrize('scheme', ['full', 'sri', 'reduced'])
def test_matches_the_numpy_reference_kernel(material, scheme):
    """Kernel with ``classical_gradients`` vs ``elastic.elastic_force`` with the model's."""
    n = 5
    model = BeamModel.from_params(n_elements=n, integration=scheme, material=LAWS[material])
    ref_args = model.kernel_args
    counts = {'full': RULES['full'], 'sri': RULES['sri'], 'reduced': ((1, 3, 3), (1, 3, 3))}
    l = L / n
    own = (
        *classical_gradients(counts[scheme][0], l, B, H),
        *classical_gradients(counts[scheme][1], l, B, H),
        model.material_code,
        model.material_params,
    )
    rng = np.random.default_rng(11)
    assert np.allclose(model.reference, classical_reference_nodes(n, L), atol=1e-15)
    for _ in range(3):
        E = _deformed(n, rng, 1e-2)
        assert _relative(elastic_force_numba(E, *own), elastic.elastic_force(E, *ref_args)) < (
            RTOL
        )
        U_ref = elastic.elastic_energy(E, *ref_args)
        assert abs(elastic_energy_numba(E, *own) - U_ref) < RTOL * abs(U_ref)


@pytest.mark.parametrize('element', ['lower', '3253'])
def test_other_elements_match_the_numpy_reference(element):
    """Same gradients (the model's) for the elements that have no second formulation here."""
    rng = np.random.default_rng(12)
    for law in LAWS.values():
        model = BeamModel.from_params(element=element, n_elements=4, material=law)
        args = model.kernel_args
        E = model.reference + 1e-2 * rng.standard_normal(model.reference.shape)
        assert _relative(elastic_force_numba(E, *args), elastic.elastic_force(E, *args)) < RTOL
        U_ref = elastic.elastic_energy(E, *args)
        assert abs(elastic_energy_numba(E, *args) - U_ref) < RTOL * abs(U_ref)


def test_the_model_gives_the_acceleration_of_the_numpy_reference():
    rng = np.random.default_rng(13)
    numba_model = BeamModel.from_params(n_elements=30)
    numpy_model = dataclasses.replace(numba_model, kernel=elastic.elastic_force)
    f0, v0 = numpy_model.initial_state()
    f = f0 + 1e-3 * rng.standard_normal(f0.shape)
    a_ref = numpy_model.accel(0.0, f, v0)
    assert _relative(numba_model.accel(0.0, f, v0), a_ref) < RTOL


# --- physics of the kernel on its own ------------------------------------------------------


@pytest.mark.parametrize('material', list(LAWS))
@pytest.mark.parametrize('scheme', list(RULES))
def test_force_is_the_gradient_of_its_energy(material, scheme):
    law = LAWS[material]
    rng = np.random.default_rng(21)
    rules = _rules(scheme, 2)
    E = _deformed(2, rng, 2e-2)
    Q = elastic_force_numba(E, *rules, law.code, law.params)
    assert np.abs(Q).max() > 1.0  # a genuinely stressed state [N]
    for _ in range(6):
        direction = rng.standard_normal(E.shape)
        direction /= np.linalg.norm(direction)
        # Central differences: truncation O(h²), round-off ~ eps U / h; h = 1e-6 balances.
        h = 1e-6
        U_plus = elastic_energy_numba(E + h * direction, *rules, law.code, law.params)
        U_minus = elastic_energy_numba(E - h * direction, *rules, law.code, law.params)
        slope = (U_plus - U_minus) / (2.0 * h)
        assert slope == pytest.approx(np.sum(Q * direction), rel=1e-6, abs=1e-6 * np.abs(Q).max())


@pytest.mark.parametrize('material', list(LAWS))
def test_reference_configuration_is_stress_free(material):
    law = LAWS[material]
    rules = _rules('sri', 8)
    E = classical_reference_nodes(8, L)
    Q = elastic_force_numba(E, *rules, law.code, law.params)
    # A 1e-9 relative perturbation of the state gives forces ~ 1e-9 kappa b h ≈ 3e-5 N.
    assert np.abs(Q).max() < 1e-8
    # Round-off of μ10 (Ī1 − 3) times the volume: ~1e6 Pa · 1e-16 · 1.2e-5 m³.
    assert abs(elastic_energy_numba(E, *rules, law.code, law.params)) < 1e-13


def _homogeneous(F0, n_elements):
    """Nodal vectors of r = F0 X: positions F0 X_node, gradients the columns of F0."""
    E = classical_reference_nodes(n_elements, L)
    E[:, 0] = E[:, 0] @ F0.T
    E[:, 1:] = F0.T[None]  # slot a = 1, 2, 3 holds column a − 1 of F0 as a row
    return E


@pytest.mark.parametrize('scheme', list(RULES))
@pytest.mark.parametrize('stretch', [1.02, 1.5])  # 1.5: J = 3.375, outside the Newton range
def test_homogeneous_deformation_energy_is_closed_form(scheme, stretch):
    """F = F0 everywhere, so U = L b h U(F0) exactly; compared with the §6 closed forms."""
    F0 = np.array([[stretch, 0.01, 0.0], [0.0, 1.0 / np.sqrt(stretch), 0.02], [0.0, 0.0, 0.97]])
    J = np.linalg.det(F0)
    I1 = np.sum(F0**2)
    C = F0.T @ F0
    I2 = 0.5 * (I1**2 - np.trace(C @ C))
    d1, d2 = J ** (-2 / 3) * I1 - 3.0, J ** (-4 / 3) * I2 - 3.0
    volume = L * B * H
    E = _homogeneous(F0, 4)
    rules = _rules(scheme, 4)
    for law in LAWS.values():
        mu10, mu01, mu20, mu30, kappa = law.params
        U_dist = mu10 * d1 + mu01 * d2 + mu20 * d1**2 + mu30 * d1**3
        expected = volume * (U_dist + 0.5 * kappa * (J - 1.0) ** 2)
        U = elastic_energy_numba(E, *rules, law.code, law.params)
        assert abs(U - expected) <= 1e-13 * abs(expected)
        Q = elastic_force_numba(E, *rules, law.code, law.params)
        Q_ref, _ = _straightforward(E, *rules, law.code, law.params)
        assert _relative(Q, Q_ref) < RTOL


def test_internal_forces_are_self_equilibrated_and_objective():
    """Σ position forces = 0 (translation invariance); Q(R E) = R Q(E), U(R E) = U(E)."""
    law = LAWS['mooney_rivlin']
    rng = np.random.default_rng(31)
    rules = _rules('sri', 6)
    E = _deformed(6, rng, 5e-2)
    Q = elastic_force_numba(E, *rules, law.code, law.params)
    assert np.abs(Q[:, 0].sum(axis=0)).max() < 1e-12 * np.abs(Q).max()
    axis = np.array([0.3, -0.5, 0.8])
    theta = 0.7
    K = np.cross(np.eye(3), axis / np.linalg.norm(axis))
    R = np.eye(3) + np.sin(theta) * K + (1 - np.cos(theta)) * K @ K
    ER = E @ R.T + np.array([0.1, -0.2, 0.3]) * (np.arange(4) == 0)[None, :, None]
    QR = elastic_force_numba(ER, *rules, law.code, law.params)
    assert _relative(QR, Q @ R.T) < 1e-12
    U = elastic_energy_numba(E, *rules, law.code, law.params)
    assert elastic_energy_numba(ER, *rules, law.code, law.params) == pytest.approx(U, rel=1e-12)


# --- determinism, threads and validation -------------------------------------------------


def test_results_are_bit_reproducible_and_thread_independent():
    law = LAWS['yeoh']
    rng = np.random.default_rng(41)
    n = 37  # not a multiple of the element block: exercises the padded last block
    rules = _rules('sri', n)
    E = _deformed(n, rng, 2e-2)
    Q = elastic_force_numba(E, *rules, law.code, law.params)
    assert np.array_equal(Q, elastic_force_numba(E.copy(), *rules, law.code, law.params))
    previous = numba.get_num_threads()
    try:
        for threads in sorted({1, numba.config.NUMBA_NUM_THREADS}):
            numba.set_num_threads(threads)
            Qp = elastic_force_numba(E, *rules, law.code, law.params, parallel=True)
            Up = elastic_energy_numba(E, *rules, law.code, law.params, parallel=True)
            assert np.array_equal(Qp, Q)
            assert Up == elastic_energy_numba(E, *rules, law.code, law.params)
    finally:
        numba.set_num_threads(previous)


def test_block_padding_does_not_leak_between_elements():
    """Element k's force depends only on nodes k, k + 1, whatever block it falls in."""
    law = LAWS['neo_hookean']
    rng = np.random.default_rng(42)
    n = elastic_compiled.BLOCK + 3
    rules = _rules('sri', n)
    E = _deformed(n, rng, 2e-2)
    Q = elastic_force_numba(E, *rules, law.code, law.params)
    for first in (0, elastic_compiled.BLOCK - 1, n - 2):
        pair = E[first : first + 3].copy()  # two elements: first and first + 1
        Q_pair = elastic_force_numba(pair, *rules, law.code, law.params)
        # The middle node of the pair sees exactly the same two elements.
        assert np.allclose(Q_pair[1], Q[first + 1], rtol=0, atol=1e-12 * np.abs(Q).max())


@pytest.mark.parametrize(
    ('change', 'name'),
    [
        ({'E': np.zeros((1, 4, 3))}, '`E`'),
        ({'E': np.zeros((3, 4, 2))}, '`E`'),
        ({'grads_dist': np.zeros((45, 10, 3))}, '`grads_dist`'),
        ({'w_vol': np.zeros(4)}, '`w_vol`'),
        ({'material_code': 3}, '`material_code`'),
        ({'material_params': np.zeros(4)}, '`material_params`'),
    ],
)
def test_invalid_arguments_name_the_parameter(change, name):
    gd, wd, gv, wv = _rules('sri', 2)
    args = {
        'E': classical_reference_nodes(2, L),
        'grads_dist': gd,
        'w_dist': wd,
        'grads_vol': gv,
        'w_vol': wv,
        'material_code': 0,
        'material_params': LAWS['neo_hookean'].params,
    }
    args.update(change)
    with pytest.raises(ValueError, match=name):
        elastic_force_numba(**args)
    with pytest.raises(ValueError, match=name):
        elastic_energy_numba(**args)


def test_each_material_uses_only_its_own_constants():
    """[mu10, mu01, mu20, mu30, kappa]: NH ignores mu01..mu30, MR mu20, mu30, Yeoh mu01."""
    rng = np.random.default_rng(43)
    rules = _rules('sri', 3)
    E = _deformed(3, rng, 5e-2)
    clean = {0: [1e6, 0, 0, 0, 1e9], 1: [1e6, 3e5, 0, 0, 1e9], 2: [1e6, 0, 2e5, -1e4, 1e9]}
    noisy = {0: [1e6, 3e5, 2e5, -1e4, 1e9], 1: [1e6, 3e5, 2e5, -1e4, 1e9]}
    noisy[2] = [1e6, 3e5, 2e5, -1e4, 1e9]
    for code in (0, 1, 2):
        Q = elastic_force_numba(E, *rules, code, np.array(clean[code], dtype=float))
        Q_noisy = elastic_force_numba(E, *rules, code, np.array(noisy[code], dtype=float))
        assert np.array_equal(Q, Q_noisy)
    # ... and the constants a model does use do matter.
    Q_nh = elastic_force_numba(E, *rules, 0, np.array(clean[0], dtype=float))
    Q_mr = elastic_force_numba(E, *rules, 1, np.array(clean[1], dtype=float))
    assert _relative(Q_mr, Q_nh) > 1e-3

"""Numpy oracle of the beam's elastic energy and generalised elastic force (spec §6–§7).

U = Σ_k [ Σ_p w_p U_dist(F_kp) + Σ_q w_q U_vol(F_kq) ] and
Q^k = ∫ P G dV, i.e. Q^k[a, i] = Σ_p w_p Σ_j P_ij(F_kp) G[p, a, j], assembled node-major.
Q is the exact gradient ∂U/∂E of the quadrature energy for any point set.

The signature is the shared one of docs/architecture.md "Beam kernels". The beam runs the
compiled kernels (``ucm_dynamics.beam.elastic_compiled``); the tests compare them with this
vectorised transcription (its material laws: ``ucm_dynamics.beam.materials``), to round-off.
"""

from __future__ import annotations

import numpy as np

from ucm_dynamics.beam import materials


def _element_F(E: np.ndarray, grads: np.ndarray) -> np.ndarray:
    """F at every point of every element, component first: shape (3, 3, n_el, n_points)."""
    P = E.shape[1]
    Ee = np.concatenate((E[:-1], E[1:]), axis=1)  # (n_el, 2P, 3)
    n_el, n_points = Ee.shape[0], grads.shape[0]
    # F[i, j, e, p] = Σ_a Ee[e, a, i] G[p, a, j] as one matmul: (3 n_el, 2P) @ (2P, 3 n_p).
    lhs = Ee.transpose(2, 0, 1).reshape(3 * n_el, 2 * P)
    rhs = grads.transpose(1, 2, 0).reshape(2 * P, 3 * n_points)
    # contiguous, because the material law gathers and slices it many times
    return np.ascontiguousarray((lhs @ rhs).reshape(3, n_el, 3, n_points).transpose(0, 2, 1, 3))


def _assemble(stress: np.ndarray, grads: np.ndarray, weights: np.ndarray, n_nodes: int, P: int):
    """Σ_p w_p P(F_kp) G_p per element, then Σ_k Λᵀ Q^k: (n_nodes, P, 3).

    ``stress`` is component first, shape (3, 3, n_el, n_points).
    """
    n_el, n_points = stress.shape[2], stress.shape[3]
    # Qe[i, e, a] = Σ_(j, p) (w_p P[i, j, e, p]) G[p, a, j]: (3 n_el, 3 n_p) @ (3 n_p, 2P).
    lhs = (stress * weights).transpose(0, 2, 1, 3).reshape(3 * n_el, 3 * n_points)
    rhs = grads.transpose(2, 0, 1).reshape(3 * n_points, 2 * P)
    Qe = (lhs @ rhs).reshape(3, n_el, 2 * P).transpose(1, 2, 0)  # (n_el, 2P, 3)
    Q = np.zeros((n_nodes, P, 3))
    Q[:-1] += Qe[:, :P]
    Q[1:] += Qe[:, P:]
    return Q


def elastic_force(
    E: np.ndarray,
    grads_dist: np.ndarray,
    w_dist: np.ndarray,
    grads_vol: np.ndarray,
    w_vol: np.ndarray,
    material_code: int,
    material_params: np.ndarray,
) -> np.ndarray:
    """Assembled generalised elastic force Q = ∂U/∂E [N or N·m per unit gradient].

    Parameters
    ----------
    E : ndarray, shape (n_nodes, P, 3)
        Nodal vectors, node-major; element k uses nodes k and k+1.
    grads_dist, grads_vol : ndarray, shape (n_points, 2P, 3), [1/m]
        ∇s_k at the distortional / volumetric points of one element.
    w_dist, w_vol : ndarray, shape (n_points,), [m³]
        Weights including the Jacobian l b h / 8.
    material_code : int
        0 Neo-Hookean, 1 Mooney–Rivlin, 2 Yeoh.
    material_params : ndarray, shape (5,), [Pa]
        ``[mu10, mu01, mu20, mu30, kappa]``.

    Returns
    -------
    Q : ndarray, shape (n_nodes, P, 3)
    """
    n_nodes, P = E.shape[0], E.shape[1]
    F_dist = _element_F(E, grads_dist)
    P_dist = materials.distortional_stress_cf(F_dist, material_code, material_params)
    Q = _assemble(P_dist, grads_dist, w_dist, n_nodes, P)
    F_vol = _element_F(E, grads_vol)
    P_vol = materials.volumetric_stress_cf(F_vol, material_params[4])
    return Q + _assemble(P_vol, grads_vol, w_vol, n_nodes, P)


def elastic_energy(
    E: np.ndarray,
    grads_dist: np.ndarray,
    w_dist: np.ndarray,
    grads_vol: np.ndarray,
    w_vol: np.ndarray,
    material_code: int,
    material_params: np.ndarray,
) -> float:
    """Total strain energy U_el [J] with the same quadrature as `elastic_force` (spec §10)."""
    U_dist = materials.distortional_energy_cf(
        _element_F(E, grads_dist), material_code, material_params
    )
    U_vol = materials.volumetric_energy_cf(_element_F(E, grads_vol), material_params[4])
    return float(np.sum(U_dist @ w_dist) + np.sum(U_vol @ w_vol))

"""The beam's compiled elastic force, energy and tangent, as Python calls them (spec §5–§7).

The kernels themselves are ``ucm_dynamics.beam.elastic_numba`` (its docstring says how they
are laid out). This module validates the arguments once at the boundary and calls them
through ``ucm_dynamics.beam.compiled``: the ahead-of-time module when one is built for the
sources as they are (no numba in the process), else numba's JIT. It imports no numba
itself, so that a run of the beam through the CLI need not (``ucm_dynamics.ahead_of_time``).
"""

from __future__ import annotations

import numpy as np

from ucm_dynamics.beam import compiled

NEO_HOOKEAN, MOONEY_RIVLIN, YEOH = 0, 1, 2
DISTORTIONAL, VOLUMETRIC = 1, 2  # energy terms of the tangent (bit flags)
N_MATERIAL_PARAMS = 5  # [mu10, mu01, mu20, mu30, kappa]

BLOCK = 16  # elements per block: 16 beat 8 and 32 on 8/30/90 elements (bench_beam.py)


def _validated(E, grads_dist, w_dist, grads_vol, w_vol, material_code, material_params):
    """Check shapes and codes once at the boundary; return contiguous float64 arrays."""
    E = np.ascontiguousarray(E, dtype=np.float64)
    if E.ndim != 3 or E.shape[2] != 3 or E.shape[0] < 2:
        raise ValueError(f'`E` must have shape (n_nodes >= 2, P, 3), got {E.shape}')
    P = E.shape[1]
    arrays = []
    for name, grads, weights in (('dist', grads_dist, w_dist), ('vol', grads_vol, w_vol)):
        grads = np.ascontiguousarray(grads, dtype=np.float64)
        weights = np.ascontiguousarray(weights, dtype=np.float64)
        if grads.ndim != 3 or grads.shape[1:] != (2 * P, 3) or grads.shape[0] < 1:
            raise ValueError(
                f'`grads_{name}` must have shape (n_points >= 1, {2 * P}, 3) for P = {P}, '
                f'got {grads.shape}'
            )
        if weights.shape != (grads.shape[0],):
            raise ValueError(
                f'`w_{name}` must have shape ({grads.shape[0]},), got {weights.shape}'
            )
        arrays += [grads, weights]
    if material_code not in (NEO_HOOKEAN, MOONEY_RIVLIN, YEOH):
        raise ValueError(
            f'`material_code` must be 0 (Neo-Hookean), 1 (Mooney-Rivlin) or 2 (Yeoh), '
            f'got {material_code!r}'
        )
    params = np.ascontiguousarray(material_params, dtype=np.float64)
    if params.shape != (N_MATERIAL_PARAMS,):
        raise ValueError(
            f'`material_params` must be [mu10, mu01, mu20, mu30, kappa], shape (5,), '
            f'got {params.shape}'
        )
    gd, wd, gv, wv = arrays
    # A full rule (same points and weights for both terms) is evaluated in one pass.
    fused = gd.shape == gv.shape and np.array_equal(gd, gv) and np.array_equal(wd, wv)
    return E, gd, wd, gv, wv, int(material_code), params, fused


def elastic_force_numba(
    E: np.ndarray,
    grads_dist: np.ndarray,
    w_dist: np.ndarray,
    grads_vol: np.ndarray,
    w_vol: np.ndarray,
    material_code: int,
    material_params: np.ndarray,
    *,
    parallel: bool = False,
) -> np.ndarray:
    """Assembled generalised elastic force Q = ∂U/∂E of the beam [N or N·m] (spec §6).

    Parameters
    ----------
    E : ndarray, shape (n_nodes, P, 3)
        Node-major nodal vectors (P = 4 classical/lower-order, 5 for 3253); element k uses
        nodes k and k + 1 (spec §3) [m for positions, 1 for gradients].
    grads_dist, grads_vol : ndarray, shape (n_points, 2P, 3), [1/m or 1]
        Material gradients ∇s_a of the 2P shape functions at the distortional and the
        volumetric quadrature points of one element (all elements have the same length).
    w_dist, w_vol : ndarray, shape (n_points,), [m³]
        Quadrature weights including the Jacobian l b h / 8 (spec §7).
    material_code : int
        0 Neo-Hookean, 1 Mooney–Rivlin, 2 Yeoh.
    material_params : ndarray, shape (5,), [Pa]
        ``[mu10, mu01, mu20, mu30, kappa]``.
    parallel : bool
        Distribute element blocks over numba threads (identical bits; see module notes).

    Returns
    -------
    Q : ndarray, shape (n_nodes, P, 3)
        Q = Σ_k Λᵏᵀ ∫ P(F) G dV, with the quadrature of the arguments.
    """
    args = _validated(E, grads_dist, w_dist, grads_vol, w_vol, material_code, material_params)
    if parallel:
        Qe, _ = compiled.jit('_evaluate_parallel')(*args, True, BLOCK)
        return compiled.jit('_scatter_add')(Qe, args[0].shape[0])
    return compiled.function('_force_serial')(*args, BLOCK)


def elastic_energy_numba(
    E: np.ndarray,
    grads_dist: np.ndarray,
    w_dist: np.ndarray,
    grads_vol: np.ndarray,
    w_vol: np.ndarray,
    material_code: int,
    material_params: np.ndarray,
    *,
    parallel: bool = False,
) -> float:
    """Elastic energy U = Σ_k [Σ_p w_p U_dist(F_p) + Σ_q w_q ½κ(J_q − 1)²] [J] (spec §6, §10).

    Same arguments as `elastic_force_numba`; its force is the exact gradient of this energy.
    """
    args = _validated(E, grads_dist, w_dist, grads_vol, w_vol, material_code, material_params)
    if parallel:
        _, Ue = compiled.jit('_evaluate_parallel')(*args, False, BLOCK)
        return float(compiled.jit('_sum_in_order')(Ue))
    return float(compiled.function('_energy_serial')(*args, BLOCK))


def elastic_tangent_numba(
    E: np.ndarray,
    grads_dist: np.ndarray,
    w_dist: np.ndarray,
    grads_vol: np.ndarray,
    w_vol: np.ndarray,
    material_code: int,
    material_params: np.ndarray,
    parts: int = 3,
) -> np.ndarray:
    """Element stiffness matrices K^k = ∂²U^k/∂e^k∂e^k [N/m …] (analytic, spec §6–§7).

    Same arguments as `elastic_force_numba`, plus ``parts``: `DISTORTIONAL` (1),
    `VOLUMETRIC` (2) or both (3, default). Returns shape (n_el, 6P, 6P), local order
    (nodal vector a, component i) → 3a + i, nodes k then k + 1; symmetric. Assembled,
    Σ_k Λᵏᵀ K^k Λᵏ = ∂Q/∂E of `elastic_force_numba` (exactly, for its quadrature).
    """
    args = _validated(E, grads_dist, w_dist, grads_vol, w_vol, material_code, material_params)
    return compiled.jit('_tangent_elements')(*args, parts)


class ReducedKernels:
    """Elastic force and analytic tangent in reduced coordinates f, validated once.

    Parameters
    ----------
    free, fixed : ndarray of int
        Free and fixed indices of e (``boundary.Clamp``), e = B f + C.
    fixed_values : ndarray
        C at ``fixed``.
    reference : ndarray, shape (n_nodes, P, 3)
        Any nodal vectors of the beam's shape (only the shape is used).
    *kernel_args
        ``grads_dist, w_dist, grads_vol, w_vol, material_code, material_params``.
    """

    def __init__(self, free, fixed, fixed_values, reference, *kernel_args) -> None:
        E, *args = _validated(reference, *kernel_args)
        self.n_nodes, self.P = E.shape[0], E.shape[1]
        self.free = np.ascontiguousarray(free, dtype=np.int64)
        self.fixed = np.ascontiguousarray(fixed, dtype=np.int64)
        self.fixed_values = np.ascontiguousarray(fixed_values, dtype=np.float64)
        e_to_f = -np.ones(self.n_nodes * self.P * 3, dtype=np.int64)
        e_to_f[self.free] = np.arange(self.free.size)
        self.e_to_f = e_to_f
        node = self.free // (3 * self.P)
        self.bandwidth = self._bandwidth(node)
        self.args = tuple(args)

    @staticmethod
    def _bandwidth(node: np.ndarray) -> int:
        rows, cols = np.nonzero(np.abs(node[:, None] - node[None, :]) <= 1)
        return int(np.max(np.abs(rows - cols)))

    def force(self, f: np.ndarray) -> np.ndarray:
        """Q_el,f(f), shape (n_f,) (the bits of ``elastic_force_numba`` reduced)."""
        reduced_force = compiled.function('_reduced_force')
        return reduced_force(np.ascontiguousarray(f, dtype=np.float64), self.free, self.fixed,
                             self.fixed_values, self.n_nodes, self.P, *self.args,
                             BLOCK)  # fmt: skip

    def compiled_force(self, q_ext: np.ndarray) -> tuple:
        """(fn, args) with ``fn(f, *args)`` = Q_ext,f − Q_el,f(f), for compiled callers
        (``generalized_alpha``); the bits of ``q_ext - force(f)``."""
        q_ext = np.ascontiguousarray(q_ext, dtype=np.float64)
        return compiled.jit('_generalised_force'), (
            q_ext, self.free, self.fixed, self.fixed_values, self.n_nodes, self.P, *self.args,
            BLOCK,
        )  # fmt: skip

    def tangent_band(self, f: np.ndarray, parts: int = 3) -> np.ndarray:
        """K_f = ∂Q_el,f/∂f in upper band storage (kd + 1, n_f), kd = `bandwidth`.

        ``parts``: `DISTORTIONAL` (1), `VOLUMETRIC` (2) or both (3): the stiffness of
        that energy term alone (the two add up to the whole).
        """
        if parts not in (DISTORTIONAL, VOLUMETRIC, DISTORTIONAL | VOLUMETRIC):
            raise ValueError(f'`parts` must be 1, 2 or 3; got {parts!r}')
        return compiled.jit('_reduced_tangent_band')(
            np.ascontiguousarray(f, dtype=np.float64), self.free, self.fixed,
                                     self.fixed_values, self.e_to_f, self.n_nodes, self.P,
                                     self.bandwidth, parts, *self.args)  # fmt: skip

"""Compiled elastic force and energy of the hyperelastic ANCF beam (spec §5–§7).

Same signature and array layout as the numpy reference ``ucm_dynamics.beam.elastic``
(docs/architecture.md, "Beam kernels"). For each element k (nodes k and k + 1) and each
quadrature point X_p with weight w_p (weights include the Jacobian l b h / 8):

    F = Σ_a e_a ∇s_aᵀ                         (spec §5, a = 1 … 2P)
    U^k = Σ_p w_p U_dist(F_p) + Σ_q w_q ½κ(J_q − 1)²      (dist points p, vol points q)
    Q^k_a = ∂U^k/∂e_a = Σ_p w_p P_dist(F_p) ∇s_a + Σ_q w_q P_vol(F_q) ∇s_a     (spec §6)

with the hand-derived first Piola stress (spec §6)

    P_dist = W1 ∂Ī1/∂F + W2 ∂Ī2/∂F,   P_vol = κ(J − 1) cof F,
    ∂Ī1/∂F = 2 J^{−2/3}(F − (I1/3J) cof F),
    ∂Ī2/∂F = 2 J^{−4/3}(I1 F − F C − (2 I2/3J) cof F).

How the kernel is laid out, and why (measured on the 2-core VM, ``scripts/bench beam``):

- Elements are processed in blocks of ``BLOCK`` = 16, and the element index is the
  innermost loop of every phase (F assembly, cofactor and invariants, J^{−1/3}, stress,
  contraction Q_a,i += w (P ∇s_a)_i). All per-point scratch rows of a block live in one
  array at compile-time-constant offsets with a constant trip count, so the compiler can
  prove the rows independent and vectorises each phase (the F assembly, the contraction
  and J^{−1/3} take the width as a run-time argument instead: with a constant trip count
  LLVM unrolls them fully and then fails to vectorise). No floating-point sum is
  reordered (sums over shape functions and points run in a fixed order per element), so
  ``fastmath=False`` costs nothing. The last block is padded with copies of its last
  element, whose results are discarded.
- Shape-function gradient entries that are exactly zero (half of them for the classical
  element: ∂s1/∂y = 0, ...) are skipped in the F assembly and the contraction; adding an
  exact 0·e would not change a finite result.
- J^{−1/3} (for Ī1 = J^{−2/3} I1) uses a cubic Chebyshev start and three Newton steps,
  y ← y (4 − J y³)/3, accurate to 2 ulp for 0.5 <= J <= 2, which vectorises; ``np.cbrt`` is
  a libm call (~24 ns, a third of the whole kernel at 30 elements) and is kept only as the
  fallback outside that range.
- Element forces go to a per-element buffer and are scatter-added serially in element
  order, so the result is bit-for-bit the same in every run and for any thread count.

Tried and not kept: a block width chosen per beam size (8 for <= 8 elements, 32 above 16;
each width is a separate compiled copy through ``numba.literally``) was 10-14 % faster in
the kernel but tripled the cold compile time (~10 s to ~30 s). One fused element loop per
point with P as a compile-time constant (F, stress and contraction in registers, all
∇s_a,j entries, zero or not) vectorised but was ~30 % slower: it does twice the
multiply-adds. Assembling the three rows of an F column in one loop was 2.4x slower: LLVM
cannot prove rows at run-time distances independent and leaves it scalar.

The optional ``parallel=True`` variant distributes element blocks over threads with the
same per-element arithmetic and the same serial scatter-add, hence identical bits. On the
shared 2-core machine it does not pay: with the other core busy, the OpenMP threads wait
for it and one force evaluation takes milliseconds instead of tens of microseconds (see
``scripts/bench beam --parallel``); the serial kernel is the default.
"""

from __future__ import annotations

import numba
import numpy as np

from ucm_dynamics import jit_cache
from ucm_dynamics.beam import elastic_compiled

# the constants the kernels compile in (defined where the numba-free callers read them)
from ucm_dynamics.beam.elastic_compiled import (
    BLOCK,
    DISTORTIONAL,
    MOONEY_RIVLIN,
    NEO_HOOKEAN,
    VOLUMETRIC,
    YEOH,
)
from ucm_dynamics.jit_notice import CompileNotice

# Rows of the block scratch S, each BLOCK wide: F_ij, (cof F)_ij and w P_ij at row
# base + 3j + i (3x3 matrices by columns: r_x, r_y, r_z for F), then J, I1, J^{-1/3}, U.
_F, _COF, _PS, _J, _I1, _Y, _U = 0, 9, 18, 27, 28, 29, 30
_N_ROWS = 31

_JIT = {'cache': True, 'fastmath': False, 'nogil': True, 'error_model': 'numpy'}

# Cubic Chebyshev interpolant of J^{-1/3} on [0.5, 2] (relative error 5e-3), in powers of J.
_C0, _C1 = 1.7188829664126855, -1.197447683862215
_C2, _C3 = 0.5886707983253701, -0.11086599290587487
_J_LO, _J_HI = 0.5, 2.0


@numba.njit(**_JIT)
def _load_block(E, k0, nb, Eb):
    """Eb[(3a + i) BLOCK + k] = e_a,i of element k0 + k; padding repeats the last element."""
    P = E.shape[1]
    for a in range(2 * P):
        for i in range(3):
            base = (3 * a + i) * BLOCK
            for k in range(BLOCK):
                Eb[base + k] = E[k0 + min(k, nb - 1) + a // P, a % P, i]


@numba.njit(**_JIT)
def _assemble_F(Eb, G, p, S, width):
    """F_ij = Σ_a e_a,i ∇s_a,j(X_p) for the block (spec §5); exact zeros of ∇s_a skipped."""
    for r in range(9 * width):
        S[_F * width + r] = 0.0
    for a in range(G.shape[1]):
        for j in range(3):
            gaj = G[p, a, j]
            if gaj == 0.0:
                continue
            for i in range(3):
                out = (_F + 3 * j + i) * width
                src = (3 * a + i) * width
                for k in range(width):
                    S[out + k] += gaj * Eb[src + k]


@numba.njit(**_JIT)
def _contract(G, p, S, Qb, width):
    """Q_a,i += Σ_j (w P)_ij ∇s_a,j(X_p) for the block (Q = ∫ P G dV, spec §6)."""
    for a in range(G.shape[1]):
        for j in range(3):
            gaj = G[p, a, j]
            if gaj == 0.0:
                continue
            for i in range(3):
                out = (3 * a + i) * width
                src = (_PS + 3 * j + i) * width
                for k in range(width):
                    Qb[out + k] += gaj * S[src + k]


@numba.njit(**_JIT)
def _kinematics(S):
    """cof F = [r_y × r_z, r_z × r_x, r_x × r_y] (columns), J = r_x · (r_y × r_z), I1 = tr FᵀF."""
    for k in range(BLOCK):
        f00 = S[(_F + 0) * BLOCK + k]
        f10 = S[(_F + 1) * BLOCK + k]
        f20 = S[(_F + 2) * BLOCK + k]
        f01 = S[(_F + 3) * BLOCK + k]
        f11 = S[(_F + 4) * BLOCK + k]
        f21 = S[(_F + 5) * BLOCK + k]
        f02 = S[(_F + 6) * BLOCK + k]
        f12 = S[(_F + 7) * BLOCK + k]
        f22 = S[(_F + 8) * BLOCK + k]
        c00 = f11 * f22 - f21 * f12
        c10 = f21 * f02 - f01 * f22
        c20 = f01 * f12 - f11 * f02
        S[(_COF + 0) * BLOCK + k] = c00
        S[(_COF + 1) * BLOCK + k] = c10
        S[(_COF + 2) * BLOCK + k] = c20
        S[(_COF + 3) * BLOCK + k] = f12 * f20 - f22 * f10
        S[(_COF + 4) * BLOCK + k] = f22 * f00 - f02 * f20
        S[(_COF + 5) * BLOCK + k] = f02 * f10 - f12 * f00
        S[(_COF + 6) * BLOCK + k] = f10 * f21 - f20 * f11
        S[(_COF + 7) * BLOCK + k] = f20 * f01 - f00 * f21
        S[(_COF + 8) * BLOCK + k] = f00 * f11 - f10 * f01
        S[_J * BLOCK + k] = f00 * c00 + f10 * c10 + f20 * c20
        S[_I1 * BLOCK + k] = (
            f00 * f00 + f01 * f01 + f02 * f02
            + f10 * f10 + f11 * f11 + f12 * f12
            + f20 * f20 + f21 * f21 + f22 * f22
        )  # fmt: skip


@numba.njit(**_JIT)
def _inverse_cube_root(S, width):
    """y = J^{−1/3}: Newton y ← y (4 − J y³)/3 from a Chebyshev start; libm outside [0.5, 2]."""
    for k in range(width):
        x = S[_J * width + k]
        r = _C0 + x * (_C1 + x * (_C2 + x * _C3))
        r = r * (4.0 - x * r * r * r) / 3.0
        r = r * (4.0 - x * r * r * r) / 3.0
        r = r * (4.0 - x * r * r * r) / 3.0
        S[_Y * width + k] = r
    for k in range(width):
        x = S[_J * width + k]
        if not (_J_LO <= x <= _J_HI):
            S[_Y * width + k] = 1.0 / np.cbrt(x)


@numba.njit(**_JIT)
def _neo_hookean_yeoh_stress(S, wp, mu10, mu20, mu30, kappa_here):
    """U and w P at one point for Neo-Hookean (μ20 = μ30 = 0) and Yeoh (spec §6).

    With j = J^{−2/3} and d = Ī1 − 3 = j I1 − 3: U = μ10 d + μ20 d² + μ30 d³,
    W1 = μ10 + 2μ20 d + 3μ30 d², P = 2 W1 j (F − I1/(3J) cof F). ``kappa_here`` > 0 adds
    ½κ(J − 1)² and κ(J − 1) cof F at this point (the full rule, same points and weights).
    """
    for k in range(BLOCK):
        J = S[_J * BLOCK + k]
        I1 = S[_I1 * BLOCK + k]
        y = S[_Y * BLOCK + k]
        j23 = y * y
        d1 = j23 * I1 - 3.0
        Jm1 = J - 1.0
        U = mu10 * d1 + mu20 * d1 * d1 + mu30 * d1 * d1 * d1
        S[_U * BLOCK + k] += wp * (U + 0.5 * kappa_here * Jm1 * Jm1)
        g1 = 2.0 * (mu10 + 2.0 * mu20 * d1 + 3.0 * mu30 * d1 * d1) * j23
        a_F = wp * g1
        a_cof = wp * (kappa_here * Jm1 - g1 * I1 / (3.0 * J))
        for r in range(9):
            S[(_PS + r) * BLOCK + k] = (
                a_F * S[(_F + r) * BLOCK + k] + a_cof * S[(_COF + r) * BLOCK + k]
            )


@numba.njit(**_JIT)
def _mooney_rivlin_stress(S, wp, mu10, mu01, kappa_here):
    """U and w P at one point for Mooney–Rivlin, U = μ10 (Ī1 − 3) + μ01 (Ī2 − 3) (spec §6).

    P = 2μ10 j (F − I1/(3J) cof F) + 2μ01 j² (I1 F − F C − 2 I2/(3J) cof F), j = J^{−2/3},
    C = FᵀF, I2 = ½(I1² − tr C²); F C is a 3x3 loop over the symmetric C.
    """
    for k in range(BLOCK):
        f00 = S[(_F + 0) * BLOCK + k]
        f10 = S[(_F + 1) * BLOCK + k]
        f20 = S[(_F + 2) * BLOCK + k]
        f01 = S[(_F + 3) * BLOCK + k]
        f11 = S[(_F + 4) * BLOCK + k]
        f21 = S[(_F + 5) * BLOCK + k]
        f02 = S[(_F + 6) * BLOCK + k]
        f12 = S[(_F + 7) * BLOCK + k]
        f22 = S[(_F + 8) * BLOCK + k]
        C00 = f00 * f00 + f10 * f10 + f20 * f20
        C11 = f01 * f01 + f11 * f11 + f21 * f21
        C22 = f02 * f02 + f12 * f12 + f22 * f22
        C01 = f00 * f01 + f10 * f11 + f20 * f21
        C02 = f00 * f02 + f10 * f12 + f20 * f22
        C12 = f01 * f02 + f11 * f12 + f21 * f22
        J = S[_J * BLOCK + k]
        I1 = S[_I1 * BLOCK + k]
        y = S[_Y * BLOCK + k]
        trC2 = C00 * C00 + C11 * C11 + C22 * C22 + 2.0 * (C01 * C01 + C02 * C02 + C12 * C12)
        I2 = 0.5 * (I1 * I1 - trC2)
        j23 = y * y
        Jm1 = J - 1.0
        U = mu10 * (j23 * I1 - 3.0) + mu01 * (j23 * j23 * I2 - 3.0)
        S[_U * BLOCK + k] += wp * (U + 0.5 * kappa_here * Jm1 * Jm1)
        g1 = 2.0 * mu10 * j23
        g2 = 2.0 * mu01 * j23 * j23
        a_F = wp * (g1 + g2 * I1)
        a_cof = wp * (kappa_here * Jm1 - (g1 * I1 + 2.0 * g2 * I2) / (3.0 * J))
        a_FC = -wp * g2
        for i in range(3):  # row i of F, cof F and w P (columns j at rows 3j + i)
            fi0 = S[(_F + i) * BLOCK + k]
            fi1 = S[(_F + 3 + i) * BLOCK + k]
            fi2 = S[(_F + 6 + i) * BLOCK + k]
            S[(_PS + i) * BLOCK + k] = (
                a_F * fi0
                + a_cof * S[(_COF + i) * BLOCK + k]
                + a_FC * (fi0 * C00 + fi1 * C01 + fi2 * C02)
            )
            S[(_PS + 3 + i) * BLOCK + k] = (
                a_F * fi1
                + a_cof * S[(_COF + 3 + i) * BLOCK + k]
                + a_FC * (fi0 * C01 + fi1 * C11 + fi2 * C12)
            )
            S[(_PS + 6 + i) * BLOCK + k] = (
                a_F * fi2
                + a_cof * S[(_COF + 6 + i) * BLOCK + k]
                + a_FC * (fi0 * C02 + fi1 * C12 + fi2 * C22)
            )


@numba.njit(**_JIT)
def _volumetric_stress(S, wp, kappa):
    """U = ½κ(J − 1)² and w P = w κ(J − 1) cof F at one volumetric point (spec §6)."""
    for k in range(BLOCK):
        Jm1 = S[_J * BLOCK + k] - 1.0
        S[_U * BLOCK + k] += wp * 0.5 * kappa * Jm1 * Jm1
        s = wp * kappa * Jm1
        for r in range(9):
            S[(_PS + r) * BLOCK + k] = s * S[(_COF + r) * BLOCK + k]


@numba.njit(**_JIT)
def _element_block(E, k0, nb, G_d, w_d, G_v, w_v, code, params, fused, with_force, S, Eb, Qb,
                   Qe, Ue, width):  # fmt: skip
    """Forces Qe[k0 + k] (2P, 3) and energies Ue[k0 + k] of elements k0 … k0 + nb − 1."""
    mu10, mu01, mu20, mu30, kappa = params[0], params[1], params[2], params[3], params[4]
    if code == NEO_HOOKEAN:  # the constants a model does not use are ignored (spec §6)
        mu20 = mu30 = 0.0
    kappa_dist = kappa if fused else 0.0
    m = 3 * G_d.shape[1]
    _load_block(E, k0, nb, Eb)
    for r in range(m * BLOCK):
        Qb[r] = 0.0
    for k in range(BLOCK):
        S[_U * BLOCK + k] = 0.0
    for p in range(G_d.shape[0]):
        _assemble_F(Eb, G_d, p, S, width)
        _kinematics(S)
        _inverse_cube_root(S, width)
        if code == MOONEY_RIVLIN:
            _mooney_rivlin_stress(S, w_d[p], mu10, mu01, kappa_dist)
        else:
            _neo_hookean_yeoh_stress(S, w_d[p], mu10, mu20, mu30, kappa_dist)
        if with_force:
            _contract(G_d, p, S, Qb, width)
    if not fused:
        for p in range(G_v.shape[0]):
            _assemble_F(Eb, G_v, p, S, width)
            _kinematics(S)
            _volumetric_stress(S, w_v[p], kappa)
            if with_force:
                _contract(G_v, p, S, Qb, width)
    for k in range(nb):
        Ue[k0 + k] = S[_U * BLOCK + k]
    if with_force:
        for k in range(nb):
            for a in range(m // 3):
                for i in range(3):
                    Qe[k0 + k, a, i] = Qb[(3 * a + i) * BLOCK + k]


@numba.njit(**_JIT)
def _scratch(P):
    """Block scratch S, element data Eb and force accumulators Qb (allocated once per call)."""
    return (
        np.empty(_N_ROWS * BLOCK),
        np.empty(6 * P * BLOCK),
        np.empty(6 * P * BLOCK),
    )


@numba.njit(**_JIT)
def _scatter_add(Qe, n_nodes):
    """Q[k] += Qe[k, :P], Q[k + 1] += Qe[k, P:], serially in element order (deterministic)."""
    P = Qe.shape[1] // 2
    Q = np.zeros((n_nodes, P, 3))
    for k in range(Qe.shape[0]):
        for a in range(2 * P):
            for i in range(3):
                Q[k + a // P, a % P, i] += Qe[k, a, i]
    return Q


@numba.njit(**_JIT)
def _evaluate_serial(E, G_d, w_d, G_v, w_v, code, params, fused, with_force, width):
    n_el = E.shape[0] - 1
    Qe = np.empty((n_el if with_force else 0, G_d.shape[1], 3))
    Ue = np.empty(n_el)
    S, Eb, Qb = _scratch(E.shape[1])
    for k0 in range(0, n_el, BLOCK):
        nb = min(BLOCK, n_el - k0)
        _element_block(E, k0, nb, G_d, w_d, G_v, w_v, code, params, fused, with_force, S, Eb,
                       Qb, Qe, Ue, width)  # fmt: skip
    return Qe, Ue


@numba.njit(**_JIT)
def _force_serial(E, G_d, w_d, G_v, w_v, code, params, fused, width):
    """Serial force with the scatter-add in the same compiled call (one dispatch per step)."""
    Qe, _ = _evaluate_serial(E, G_d, w_d, G_v, w_v, code, params, fused, True, width)
    return _scatter_add(Qe, E.shape[0])


# Not cached: numba cannot cache this parallel function; it compiles on first use only.
@numba.njit(parallel=True, fastmath=False, nogil=True, error_model='numpy')
def _evaluate_parallel(E, G_d, w_d, G_v, w_v, code, params, fused, with_force, width):
    n_el = E.shape[0] - 1
    Qe = np.empty((n_el if with_force else 0, G_d.shape[1], 3))
    Ue = np.empty(n_el)
    n_blocks = (n_el + BLOCK - 1) // BLOCK
    n_chunks = min(numba.get_num_threads(), n_blocks)
    for c in numba.prange(n_chunks):
        # Contiguous runs of whole blocks, one scratch set each; per-element results only,
        # so the arithmetic of every element is the serial one.
        S, Eb, Qb = _scratch(E.shape[1])
        for b in range(c * n_blocks // n_chunks, (c + 1) * n_blocks // n_chunks):
            k0 = b * BLOCK
            nb = min(BLOCK, n_el - k0)
            _element_block(E, k0, nb, G_d, w_d, G_v, w_v, code, params, fused, with_force,
                           S, Eb, Qb, Qe, Ue, width)  # fmt: skip
    return Qe, Ue


@numba.njit(**_JIT)
def _sum_in_order(values):
    """Σ values, left to right (the same bits whichever driver filled them)."""
    total = 0.0
    for v in values:
        total += v
    return total


@numba.njit(**_JIT)
def _energy_serial(E, G_d, w_d, G_v, w_v, code, params, fused, width):
    """Serial energy Σ_k U^k with the sum in the same compiled call (one dispatch, one cache
    entry to load per process); the bits of ``_sum_in_order`` of the per-element energies."""
    _, Ue = _evaluate_serial(E, G_d, w_d, G_v, w_v, code, params, fused, False, width)
    return _sum_in_order(Ue)


# --- what a caller of the JIT is told ---------------------------------------------------------


#: a first run compiles the force kernels: 18 s of CPU measured with an empty numba cache
#: on the shared 2-core machine (30 s of wall time under load)
_COMPILE_NOTICE = CompileNotice('beam kernels', 20, _force_serial)


# --- a small independent element for tests and the benchmark ---------------------------


def classical_gradients(
    counts: tuple[int, int, int], length: float, width: float, height: float
) -> tuple[np.ndarray, np.ndarray]:
    """∇s_a of the classical element (spec §2.1) at a tensor Gauss rule, with weights (§7).

    Written independently of ``ucm_dynamics.beam.elements``/``quadrature`` so that tests
    comparing this kernel with the numpy reference compare two separate formulations.

    Parameters
    ----------
    counts : (n_x, n_y, n_z)
        Gauss points per direction, e.g. (5, 3, 3) or (5, 1, 1).
    length, width, height : float, [m]
        l, b (y) and h (z).

    Returns
    -------
    grads : ndarray, shape (n_x n_y n_z, 8, 3)
        Rows ordered (r_A, r_x,A, r_y,A, r_z,A, r_B, r_x,B, r_y,B, r_z,B); x varies slowest.
    weights : ndarray, shape (n_x n_y n_z,), [m³]
        w_i w_j w_k l b h / 8.
    """
    if len(counts) != 3 or any(int(n) != n or n < 1 for n in counts):
        raise ValueError(f'`counts` must be three positive integers, got {counts!r}')
    for name, value in (('length', length), ('width', width), ('height', height)):
        if not np.isfinite(value) or value <= 0.0:
            raise ValueError(f'`{name}` must be a finite length > 0 [m], got {value!r}')
    l = float(length)
    rules = [np.polynomial.legendre.leggauss(int(n)) for n in counts]
    grads, weights = [], []
    for qx, wx in zip(*rules[0], strict=True):
        xi = (qx + 1.0) / 2.0  # shape-function ξ = x/l
        for qy, wy in zip(*rules[1], strict=True):
            y = width * qy / 2.0
            for qz, wz in zip(*rules[2], strict=True):
                z = height * qz / 2.0
                grads.append(
                    [
                        [(-6.0 * xi + 6.0 * xi**2) / l, 0.0, 0.0],
                        [1.0 - 4.0 * xi + 3.0 * xi**2, 0.0, 0.0],
                        [-y / l, 1.0 - xi, 0.0],
                        [-z / l, 0.0, 1.0 - xi],
                        [(6.0 * xi - 6.0 * xi**2) / l, 0.0, 0.0],
                        [-2.0 * xi + 3.0 * xi**2, 0.0, 0.0],
                        [y / l, xi, 0.0],
                        [z / l, 0.0, xi],
                    ]
                )
                weights.append(wx * wy * wz * l * width * height / 8.0)
    return np.array(grads), np.array(weights)


def classical_reference_nodes(n_elements: int, length: float) -> np.ndarray:
    """Undeformed straight beam along +x (spec §9): r = ((i)l, 0, 0), [r_x r_y r_z] = I."""
    if int(n_elements) != n_elements or n_elements < 1:
        raise ValueError(f'`n_elements` must be a positive integer, got {n_elements!r}')
    n_nodes = int(n_elements) + 1
    E = np.zeros((n_nodes, 4, 3))
    E[:, 0, 0] = np.arange(n_nodes) * length / n_elements
    E[:, 1:, :] = np.eye(3)
    return E


# --- reduced coordinates and the analytic tangent stiffness (issue 13) --------------------
#
# The tangent K = ∂²U/∂e∂e is written with U(F) = U(J, I1, I2) at every point, so one kernel
# serves the three materials. With ∂J/∂F = cof F, ∂I1/∂F = 2F, ∂I2/∂F = 2(I1 F − F C):
#
#   P = U_J cof F + 2 U_1 F + 2 U_2 (I1 F − F C)
#   ∂P/∂F = Σ_xy U_xy ∂x ⊗ ∂y + U_J ∂²J + U_1 ∂²I1 + U_2 ∂²I2       (x, y ∈ {J, I1, I2})
#
# Contracted with the shape-function gradients g_a, g_b of two nodal vectors at a point
# (F depends linearly on e, ∂F/∂e_a,i = e_i ⊗ g_a), the 3×3 block of the element stiffness
# is, with p = F g, d^J = cof g, d^1 = 2 F g, d^2 = 2 (I1 F g − F C g), w = F (g_a × g_b),
# B = F Fᵀ,
#
#   K_ab = w_p [ Σ_xy U_xy d^x_a (d^y_b)ᵀ + U_J E(w) + 2 U_1 (g_a·g_b) I
#                + 2 U_2 (2 p_a p_bᵀ − p_b p_aᵀ + (I1 g_a·g_b − g_bᵀ C g_a) I − (g_a·g_b) B) ]
#
# where E(w)_ik = ε_ikn w_n (from ∂cof_ij/∂F_kl = ε_ikn ε_jlq F_nq). The invariant
# derivatives of the distortional energy W(Ī1, Ī2), Ī1 = J^{-2/3} I1, Ī2 = J^{-4/3} I2, and
# of ½κ(J − 1)² are in `_invariant_derivatives`.


@numba.njit(**_JIT)
def _invariant_derivatives(J, I1, I2, code, mu10, mu01, mu20, mu30, kappa_here, dist, H):
    """(U_J, U_1, U_2); H ← the symmetric Hessian of U over (J, I1, I2) at one point."""
    H[:, :] = 0.0
    UJ = kappa_here * (J - 1.0)
    H[0, 0] = kappa_here
    U1 = 0.0
    U2 = 0.0
    if dist:
        j = 1.0 / (np.cbrt(J) * np.cbrt(J))
        b1 = j * I1
        b1_J = -2.0 / 3.0 * b1 / J
        b1_JJ = 10.0 / 9.0 * b1 / (J * J)
        b1_J1 = -2.0 / 3.0 * j / J
        d = b1 - 3.0
        if code == MOONEY_RIVLIN:
            W1, W11, W2 = mu10, 0.0, mu01
        elif code == YEOH:
            W1 = mu10 + 2.0 * mu20 * d + 3.0 * mu30 * d * d
            W11 = 2.0 * mu20 + 6.0 * mu30 * d
            W2 = 0.0
        else:
            W1, W11, W2 = mu10, 0.0, 0.0
        UJ += W1 * b1_J
        U1 = W1 * j
        H[0, 0] += W11 * b1_J * b1_J + W1 * b1_JJ
        H[0, 1] = W11 * b1_J * j + W1 * b1_J1
        H[1, 1] = W11 * j * j
        if W2 != 0.0:
            j2 = j * j
            b2 = j2 * I2
            UJ += W2 * (-4.0 / 3.0 * b2 / J)
            U2 = W2 * j2
            H[0, 0] += W2 * 28.0 / 9.0 * b2 / (J * J)
            H[0, 2] = W2 * (-4.0 / 3.0 * j2 / J)
        H[1, 0] = H[0, 1]
        H[2, 0] = H[0, 2]
    return UJ, U1, U2


@numba.njit(**_JIT)
def _add_pressure_block(Ke, r, c, sJ, F, ga0, ga1, ga2, gb0, gb1, gb2):
    """Ke[r:r+3, c:c+3] += sJ E(w), E_ik = ε_ikn w_n, w = F (g_a × g_b): the block of
    ∂cof(F)/∂e that a volumetric stress U_J = sJ / w_p contributes."""
    x0 = ga1 * gb2 - ga2 * gb1
    x1 = ga2 * gb0 - ga0 * gb2
    x2 = ga0 * gb1 - ga1 * gb0
    w0 = sJ * (F[0, 0] * x0 + F[0, 1] * x1 + F[0, 2] * x2)
    w1 = sJ * (F[1, 0] * x0 + F[1, 1] * x1 + F[1, 2] * x2)
    w2 = sJ * (F[2, 0] * x0 + F[2, 1] * x1 + F[2, 2] * x2)
    Ke[r + 0, c + 1] += w2
    Ke[r + 0, c + 2] -= w1
    Ke[r + 1, c + 2] += w0
    Ke[r + 1, c + 0] -= w2
    Ke[r + 2, c + 0] += w1
    Ke[r + 2, c + 1] -= w0


@numba.njit(**_JIT)
def _gradient_and_cofactor(Ee, G, p, n, F, cof):
    """F = Σ_a e_a ⊗ g_a at point p (Ee: (n, 3) nodal vectors) into ``F``, its cofactor
    cof(F) = J F⁻ᵀ into ``cof``; returns J = det F."""
    F[:, :] = 0.0
    for a in range(n):
        for jj in range(3):
            g = G[p, a, jj]
            if g != 0.0:
                for i in range(3):
                    F[i, jj] += Ee[a, i] * g
    cof[0, 0] = F[1, 1] * F[2, 2] - F[2, 1] * F[1, 2]
    cof[1, 0] = F[2, 1] * F[0, 2] - F[0, 1] * F[2, 2]
    cof[2, 0] = F[0, 1] * F[1, 2] - F[1, 1] * F[0, 2]
    cof[0, 1] = F[1, 2] * F[2, 0] - F[2, 2] * F[1, 0]
    cof[1, 1] = F[2, 2] * F[0, 0] - F[0, 2] * F[2, 0]
    cof[2, 1] = F[0, 2] * F[1, 0] - F[1, 2] * F[0, 0]
    cof[0, 2] = F[1, 0] * F[2, 1] - F[2, 0] * F[1, 1]
    cof[1, 2] = F[2, 0] * F[0, 1] - F[0, 0] * F[2, 1]
    cof[2, 2] = F[0, 0] * F[1, 1] - F[1, 0] * F[0, 1]
    return F[0, 0] * cof[0, 0] + F[1, 0] * cof[1, 0] + F[2, 0] * cof[2, 0]


@numba.njit(**_JIT)
def _point_stiffness(Ee, G, p, wp, code, params, kappa_here, dist, Ke, W):
    """Ke += w_p ∂²U(F(X_p))/∂e∂e for one element (Ee: (2P, 3) nodal vectors).

    ``W`` is the scratch of `_stiffness_scratch`.
    """
    n = G.shape[1]
    mu10, mu01, mu20, mu30 = params[0], params[1], params[2], params[3]
    if code == NEO_HOOKEAN:
        mu20 = mu30 = 0.0
    F, cof, C, B, FC, H, D, HD, Pg, Cg = W
    J = _gradient_and_cofactor(Ee, G, p, n, F, cof)
    for i in range(3):
        for k in range(3):
            C[i, k] = F[0, i] * F[0, k] + F[1, i] * F[1, k] + F[2, i] * F[2, k]
            B[i, k] = F[i, 0] * F[k, 0] + F[i, 1] * F[k, 1] + F[i, 2] * F[k, 2]
    for i in range(3):
        for k in range(3):
            FC[i, k] = F[i, 0] * C[0, k] + F[i, 1] * C[1, k] + F[i, 2] * C[2, k]
    I1 = C[0, 0] + C[1, 1] + C[2, 2]
    trC2 = 0.0
    for i in range(3):
        for k in range(3):
            trC2 += C[i, k] * C[i, k]
    I2 = 0.5 * (I1 * I1 - trC2)
    UJ, U1, U2 = _invariant_derivatives(
        J, I1, I2, code, mu10, mu01, mu20, mu30, kappa_here, dist, H
    )
    # per shape function: d^J, d^1, d^2 (rows of D[a]), p = F g, C g
    for a in range(n):
        for i in range(3):
            sJ = 0.0
            sF = 0.0
            sFC = 0.0
            sC = 0.0
            for jj in range(3):
                g = G[p, a, jj]
                sJ += cof[i, jj] * g
                sF += F[i, jj] * g
                sFC += FC[i, jj] * g
                sC += C[i, jj] * g
            D[a, 0, i] = sJ
            D[a, 1, i] = 2.0 * sF
            D[a, 2, i] = 2.0 * (I1 * sF - sFC)
            Pg[a, i] = sF
            Cg[a, i] = sC
    # invariants the energy depends on here: J only (volumetric point), J and I1
    # (Neo-Hookean, Yeoh), J, I1 and I2 (Mooney–Rivlin)
    nb = 3 if U2 != 0.0 else (2 if dist else 1)
    for b in range(n):  # HD_b = w_p H D_b
        for x in range(nb):
            for i in range(3):
                v = 0.0
                for y in range(nb):
                    v += H[x, y] * D[b, y, i]
                HD[b, x, i] = wp * v
    sJ = wp * UJ
    s1 = 2.0 * wp * U1
    s2 = 2.0 * wp * U2
    for a in range(n):
        ga0, ga1, ga2 = G[p, a, 0], G[p, a, 1], G[p, a, 2]
        for b in range(a, n):
            gb0, gb1, gb2 = G[p, b, 0], G[p, b, 1], G[p, b, 2]
            r, c = 3 * a, 3 * b
            for i in range(3):
                for k in range(3):
                    v = 0.0
                    for x in range(nb):
                        v += D[a, x, i] * HD[b, x, k]
                    Ke[r + i, c + k] += v
            gg = ga0 * gb0 + ga1 * gb1 + ga2 * gb2
            diag = s1 * gg
            if nb == 3:
                gCg = Cg[a, 0] * gb0 + Cg[a, 1] * gb1 + Cg[a, 2] * gb2
                diag += s2 * (I1 * gg - gCg)
                for i in range(3):
                    for k in range(3):
                        Ke[r + i, c + k] += s2 * (
                            2.0 * Pg[a, i] * Pg[b, k] - Pg[b, i] * Pg[a, k] - gg * B[i, k]
                        )
            Ke[r + 0, c + 0] += diag
            Ke[r + 1, c + 1] += diag
            Ke[r + 2, c + 2] += diag
            # U_J E(w), E_ik = ε_ikn w_n, w = F (g_a × g_b)
            _add_pressure_block(Ke, r, c, sJ, F, ga0, ga1, ga2, gb0, gb1, gb2)


@numba.njit(**_JIT)
def _volumetric_point_stiffness(Ee, G, p, wp, kappa, Ke, W):
    """Ke += w_p ∂²(½κ(J − 1)²)/∂e∂e at one point: `_point_stiffness` for U = U(J) alone.

    With d_a = cof F g_a (= ∂J/∂e_a) and w = F (g_a × g_b) the 3×3 blocks are
    K_ab = w_p [κ d_a d_bᵀ + κ(J − 1) E(w)], E(w)_ik = ε_ikn w_n (the module's formula with
    U_J = κ(J − 1), U_JJ = κ). The same terms as the general kernel without its loops over
    the invariants: the volumetric tangent of the 30-element beam 410-450 µs against
    480-570 µs (the element loop, the mirror and the band assembly are the rest).
    """
    n = G.shape[1]
    F, cof = W[0], W[1]
    D = W[8]
    J = _gradient_and_cofactor(Ee, G, p, n, F, cof)
    s = wp * kappa
    sJ = wp * kappa * (J - 1.0)
    for a in range(n):
        for i in range(3):
            D[a, i] = cof[i, 0] * G[p, a, 0] + cof[i, 1] * G[p, a, 1] + cof[i, 2] * G[p, a, 2]
    for a in range(n):
        ga0, ga1, ga2 = G[p, a, 0], G[p, a, 1], G[p, a, 2]
        r = 3 * a
        for b in range(a, n):
            gb0, gb1, gb2 = G[p, b, 0], G[p, b, 1], G[p, b, 2]
            c = 3 * b
            for i in range(3):
                sd = s * D[a, i]
                for k in range(3):
                    Ke[r + i, c + k] += sd * D[b, k]
            _add_pressure_block(Ke, r, c, sJ, F, ga0, ga1, ga2, gb0, gb1, gb2)


@numba.njit(**_JIT)
def _stiffness_scratch(n):
    """Per-point work arrays of `_point_stiffness` for n = 2P shape functions."""
    return (
        np.empty((3, 3)),
        np.empty((3, 3)),
        np.empty((3, 3)),
        np.empty((3, 3)),
        np.empty((3, 3)),
        np.empty((3, 3)),
        np.empty((n, 3, 3)),
        np.empty((n, 3, 3)),
        np.empty((n, 3)),
        np.empty((n, 3)),
    )


@numba.njit(**_JIT)
def _element_stiffness(E, k, G_d, w_d, G_v, w_v, code, params, fused, parts, Ke, Ee, W):
    """Ke (6P, 6P) = ∂²U^k/∂e^k∂e^k of element k (the upper block triangle, then mirrored).

    ``parts``: `DISTORTIONAL` (the W(Ī1, Ī2) term), `VOLUMETRIC` (½κ(J − 1)²) or both.
    """
    P = E.shape[1]
    for a in range(2 * P):
        for i in range(3):
            Ee[a, i] = E[k + a // P, a % P, i]
    Ke[:, :] = 0.0
    kappa = params[4]
    dist = (parts & DISTORTIONAL) != 0
    vol = (parts & VOLUMETRIC) != 0
    if dist or (fused and vol):
        kappa_here = kappa if (fused and vol) else 0.0
        for p in range(G_d.shape[0]):
            _point_stiffness(Ee, G_d, p, w_d[p], code, params, kappa_here, dist, Ke, W)
    if vol and not fused:
        for p in range(G_v.shape[0]):
            _volumetric_point_stiffness(Ee, G_v, p, w_v[p], kappa, Ke, W)
    m = Ke.shape[0]
    for a in range(2 * P):  # blocks b < a from the symmetry K_ba = K_abᵀ
        for b in range(a):
            for i in range(3):
                for kk in range(3):
                    Ke[3 * a + i, 3 * b + kk] = Ke[3 * b + kk, 3 * a + i]
    return m


@numba.njit(**_JIT)
def _tangent_elements(E, G_d, w_d, G_v, w_v, code, params, fused, parts):
    n_el = E.shape[0] - 1
    m = 3 * G_d.shape[1]
    K = np.empty((n_el, m, m))
    Ee = np.empty((m // 3, 3))
    W = _stiffness_scratch(m // 3)
    for k in range(n_el):
        _element_stiffness(E, k, G_d, w_d, G_v, w_v, code, params, fused, parts, K[k], Ee, W)
    return K


@numba.njit(**_JIT)
def _expand(f, free, fixed, fixed_values, size):
    e = np.empty(size)
    for i in range(fixed.size):
        e[fixed[i]] = fixed_values[i]
    for i in range(free.size):
        e[free[i]] = f[i]
    return e


@numba.njit(**_JIT)
def _reduced_force(f, free, fixed, fixed_values, n_nodes, P, G_d, w_d, G_v, w_v, code,
                   params, fused, width):  # fmt: skip
    """Q_el,f = Bᵀ Q_el(B f + C) (spec §8) with the serial kernel, in one compiled call."""
    e = _expand(f, free, fixed, fixed_values, n_nodes * P * 3)
    Q = _force_serial(e.reshape((n_nodes, P, 3)), G_d, w_d, G_v, w_v, code, params, fused,
                      width).reshape(-1)  # fmt: skip
    out = np.empty(free.size)
    for i in range(free.size):
        out[i] = Q[free[i]]
    return out


@numba.njit(**_JIT)
def _generalised_force(f, q_ext, free, fixed, fixed_values, n_nodes, P, G_d, w_d, G_v, w_v,
                       code, params, fused, width):  # fmt: skip
    """Q = Q_ext,f − Q_el,f(f): the reduced force of M_f f̈ = Q (spec §8), new array."""
    Q = _reduced_force(f, free, fixed, fixed_values, n_nodes, P, G_d, w_d, G_v, w_v, code,
                       params, fused, width)  # fmt: skip
    for i in range(Q.size):
        Q[i] = q_ext[i] - Q[i]
    return Q


@numba.njit(**_JIT)
def _reduced_tangent_band(f, free, fixed, fixed_values, e_to_f, n_nodes, P, kd, parts, G_d,
                          w_d, G_v, w_v, code, params, fused):  # fmt: skip
    """K_f = Bᵀ (∂²U/∂e²) B in upper band storage ab[kd + r − c, c], r <= c."""
    e = _expand(f, free, fixed, fixed_values, n_nodes * P * 3)
    E = e.reshape((n_nodes, P, 3))
    n_f = free.size
    ab = np.zeros((kd + 1, n_f))
    m = 6 * P
    Ke = np.empty((m, m))
    Ee = np.empty((2 * P, 3))
    W = _stiffness_scratch(2 * P)
    for k in range(n_nodes - 1):
        _element_stiffness(E, k, G_d, w_d, G_v, w_v, code, params, fused, parts, Ke, Ee, W)
        base = 3 * P * k
        for lc in range(m):
            c = e_to_f[base + lc]
            if c < 0:
                continue
            for lr in range(m):
                r = e_to_f[base + lr]
                if r < 0 or r > c:
                    continue
                ab[kd + r - c, c] += Ke[lr, lc]
    return ab


# The kernels compile in the constants of elastic_compiled.py, whose edits numba's cache does
# not see: the entries are keyed on both files (`jit_cache`).
jit_cache.drop_stale(
    [f for f in dict(globals()).values() if isinstance(f, numba.core.dispatcher.Dispatcher)
     and f.py_func.__module__ == __name__],
    [__file__, elastic_compiled.__file__],
)  # fmt: skip

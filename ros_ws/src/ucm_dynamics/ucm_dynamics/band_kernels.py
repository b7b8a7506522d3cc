"""Compiled banded linear algebra of the implicit integrator (`ucm_dynamics.generalized_alpha`).

M and the tangent K are symmetric and banded, in LAPACK's upper band storage
``ab[kd + i − j, j] = A[i, j]`` (i <= j, column-major): `factorise_band` (S = β' M + K =
UᵀU), `band_cholesky_solve`, `band_symv` and `band_times` (A x), M x in compressed rows
(`mass_sparse`, `sparse_times`), and the pieces of one Newton correction that a system's
compiled loop of whole steps (``ImplicitSystem.compiled_steps``) shares with the Python
step (`newton_update`, `too_slow`, `predict`).

A module of its own so that importing the integrators does not import numba (0.6-1 s of
every process's start-up): `generalized_alpha` loads it when an implicit integrator is built.
"""

from __future__ import annotations

import math

import numba
import numpy as np

# the numpy-only band helpers, re-exported (numba-free callers import band_storage)
from ucm_dynamics.band_storage import banded_to_dense, mass_sparse  # noqa: F401

JIT = {'cache': True, 'fastmath': False, 'nogil': True, 'error_model': 'numpy'}
# The band products below are dot products along band columns; letting LLVM reassociate
# them (and only them) vectorises them: 3-4x faster, and still the same bits on every run.
JIT_BAND = dict(JIT, fastmath={'reassoc', 'contract'})


@numba.njit(**JIT_BAND)
def factorise_band(mass_band, stiffness, beta_prime, factor):
    """factor ← the upper band Cholesky factor U of S = β' M + K = UᵀU, in place.

    All three bands are (kd + 1, n) in upper storage ab[kd + i − j, j] = A[i, j] (i <= j);
    ``factor`` Fortran-ordered, as LAPACK's dpbtrf leaves it. Returns 0, or j + 1 when the
    pivot of column j is not positive (S not positive definite; LAPACK's ``info``).
    Column by column as LAPACK's unblocked dpbtf2: the pivot's square root, row j of U
    scaled by it, and the rank-one update of the trailing kd × kd block, as axpys along
    its columns (contiguous in the band storage). For n = 360, kd = 23 it took 185-195 µs
    against 290-300 µs for LAPACK's dpbtrf through scipy (two BLAS calls per column),
    measured in one process.
    """
    kd1, n = factor.shape
    kd = kd1 - 1
    for j in range(n):
        for i in range(kd1):
            factor[i, j] = beta_prime * mass_band[i, j] + stiffness[i, j]
    row = np.empty(kd1)
    for j in range(n):
        pivot = factor[kd, j]
        if not pivot > 0.0:
            return j + 1
        pivot = math.sqrt(pivot)
        factor[kd, j] = pivot
        kn = min(kd, n - 1 - j)
        for b in range(1, kn + 1):  # U[j, j + b] = S[j, j + b] / U[j, j]
            value = factor[kd - b, j + b] / pivot
            factor[kd - b, j + b] = value
            row[b] = value
        for b in range(1, kn + 1):  # S[j + a, j + b] −= U[j, j + a] U[j, j + b], a <= b
            ub = row[b]
            column = factor[kd + 1 - b : kd1, j + b]
            for a in range(b):
                column[a] -= row[a + 1] * ub
    return 0


@numba.njit(**JIT_BAND)
def band_symv(ab, x, out):
    """out = A x for the symmetric A in upper band storage ab[kd + i − j, j] (i <= j).

    Column j gives out[j] its diagonal term plus the dot of the column with x[j − kd : j],
    and adds x[j] times the column to out[j − kd : j]. ``ab`` is column-major, and the
    loops run over contiguous slices, so that both vectorise.
    """
    kd, n = ab.shape[0] - 1, ab.shape[1]
    for j in range(n):
        xj = x[j]
        i0 = max(0, j - kd)
        column = ab[kd - (j - i0) : kd, j]
        xs = x[i0:j]
        outs = out[i0:j]
        s = ab[kd, j] * xj
        for t in range(j - i0):
            outs[t] += column[t] * xj
            s += column[t] * xs[t]
        out[j] = s


@numba.njit(**JIT_BAND)
def band_cholesky_solve(u, b):
    """b ← A⁻¹ b with A = UᵀU, U the upper band factor of `factorise_band` (in place).

    Forward Uᵀ y = b as dots along the columns of U, backward U z = y as axpys along them.
    """
    kd, n = u.shape[0] - 1, u.shape[1]
    for j in range(n):
        i0 = max(0, j - kd)
        column = u[kd - (j - i0) : kd, j]
        bs = b[i0:j]
        s = 0.0
        for t in range(j - i0):
            s += column[t] * bs[t]
        b[j] = (b[j] - s) / u[kd, j]
    for j in range(n - 1, -1, -1):
        b[j] /= u[kd, j]
        bj = b[j]
        i0 = max(0, j - kd)
        column = u[kd - (j - i0) : kd, j]
        bs = b[i0:j]
        for t in range(j - i0):
            bs[t] -= column[t] * bj


@numba.njit(**JIT)
def sparse_times(ptr, idx, val, x, out):
    """out = A x for A in the compressed rows of `mass_sparse`: row i holds A[i, idx[k]] =
    val[k] for ptr[i] <= k < ptr[i + 1], columns ascending; with ptr of n/3 + 1 entries
    (A = A_s ⊗ I₃) the rows are those of A_s, each applied to the three components.

    Without `JIT_BAND`'s reassociation (it makes LLVM try vectorised gathers: 12 against
    7 µs for a Kronecker M_f of n = 360); the Kronecker form reads each value once for
    three rows (4.3 µs), the same products summed in the same order.
    """
    if 3 * (ptr.size - 1) == out.size:
        for g in range(ptr.size - 1):
            s0 = s1 = s2 = 0.0
            for k in range(ptr[g], ptr[g + 1]):
                m = val[k]
                c = 3 * idx[k]
                s0 += m * x[c]
                s1 += m * x[c + 1]
                s2 += m * x[c + 2]
            out[3 * g] = s0
            out[3 * g + 1] = s1
            out[3 * g + 2] = s2
        return
    for i in range(ptr.size - 1):
        s = 0.0
        for k in range(ptr[i], ptr[i + 1]):
            s += val[k] * x[idx[k]]
        out[i] = s


@numba.njit(**JIT)
def newton_update(m_ptr, m_idx, m_val, factor, Z, CWt, Q, u, q, v, x, beta_prime,
                   gamma_prime, work):  # fmt: skip
    """One correction in place: r = M x − Q − u, Δq = −S⁻¹ r, q += Δq, v += γ'Δq, x += β'Δq.

    M in the compressed rows of `mass_sparse`.

    S⁻¹ is the banded Cholesky ``factor``, corrected by Woodbury, S⁻¹ + Z (C Wᵀ) S⁻¹, when
    ``Z`` (n, m) and ``CWt`` (m, n) have m > 0 columns. ``u`` of length 0 means no control;
    ``work`` (n,) is scratch. Returns (‖Δq‖∞, ‖r‖∞), ‖Δq‖∞ = inf if Δq is not finite.
    """
    n = q.size
    sparse_times(m_ptr, m_idx, m_val, x, work)
    rmax = 0.0
    for i in range(n):
        r = work[i] - Q[i]
        if u.size:
            r -= u[i]
        rmax = max(rmax, abs(r))
        work[i] = -r
    band_cholesky_solve(factor, work)
    m = CWt.shape[0]
    if m:  # all of s = C Wᵀ S⁻¹(−r) first, then S⁻¹(−r) + Z s
        s = np.zeros(m)
        for c in range(m):
            for i in range(n):
                s[c] += CWt[c, i] * work[i]
        for c in range(m):
            for i in range(n):
                work[i] += Z[i, c] * s[c]
    dmax = 0.0
    finite = True
    for i in range(n):
        d = work[i]
        finite = finite and np.isfinite(d)
        dmax = max(dmax, abs(d))
        q[i] += d
        v[i] += gamma_prime * d
        x[i] += beta_prime * d
    return (dmax if finite else np.inf), rmax


@numba.njit(**JIT)
def too_slow(size, previous, tol, budget):
    """True when the contraction ρ = size/previous of the last two corrections predicts more
    than ``budget`` further corrections to reach ``tol``: log(tol/size)/log(ρ) > budget."""
    ratio = size / previous
    if not (0.0 < ratio < 1.0) or budget == np.inf:
        return False
    return math.log(tol / size) / math.log(ratio) > budget


@numba.njit(**JIT)
def predict(q, v, a, qdd, h, alpha_m, alpha_f, gamma, beta):
    """Predictor q̈_{n+1} = q̈_n: (x, q_{n+1}, v_{n+1}, a_known) with a_{n+1} = a_known + c1 x."""
    n = q.size
    c1 = (1.0 - alpha_f) / (1.0 - alpha_m)
    x = qdd.copy()
    q1 = np.empty(n)
    v1 = np.empty(n)
    a_known = np.empty(n)
    for i in range(n):
        a_known[i] = (alpha_f * qdd[i] - alpha_m * a[i]) / (1.0 - alpha_m)
        a_new = a_known[i] + c1 * x[i]
        q1[i] = q[i] + h * v[i] + (h * h * (0.5 - beta)) * a[i] + (h * h * beta) * a_new
        v1[i] = v[i] + (h * (1.0 - gamma)) * a[i] + (h * gamma) * a_new
    return x, q1, v1, a_known


def band_times(ab: np.ndarray, X: np.ndarray) -> np.ndarray:
    """A X for the symmetric A in upper band storage ``ab`` and X of shape (n,) or (n, m).

    E.g. the K W of a constraint-based law u = Aᵀ G⁺ (b − Wᵀ Q) whose Jacobian is
    ∂u/∂q = Aᵀ G⁺ (∂b/∂q + Wᵀ K) (Vq = K W + (∂b/∂q)ᵀ, U = Aᵀ G⁺).
    """
    ab = np.asfortranarray(ab, dtype=float)
    X = np.asarray(X, dtype=float)
    columns = X.reshape(X.shape[0], -1)
    out = np.empty_like(columns)
    for j in range(columns.shape[1]):
        result = np.zeros(columns.shape[0])
        band_symv(ab, np.ascontiguousarray(columns[:, j]), result)
        out[:, j] = result
    return out.reshape(X.shape)

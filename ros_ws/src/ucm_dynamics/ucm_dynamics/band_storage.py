"""Symmetric band storage without numba: the dense matrix of a band, M's non-zeros.

LAPACK's upper band storage ``ab[kd + i − j, j] = A[i, j]`` (i <= j, column-major), as in
`ucm_dynamics.band_kernels`, which re-exports these two. A module of its own so that a
process running compiled steps ahead of time (`ucm_dynamics.ahead_of_time`) needs no numba
to set them up.
"""

from __future__ import annotations

import numpy as np


def banded_to_dense(ab: np.ndarray) -> np.ndarray:
    """The symmetric dense matrix of an upper band ``ab`` (kd + 1, n)."""
    kd, n = ab.shape[0] - 1, ab.shape[1]
    A = np.zeros((n, n))
    for d in range(kd + 1):
        diagonal = ab[kd - d, d:]
        A[np.arange(n - d), np.arange(d, n)] = diagonal
        A[np.arange(d, n), np.arange(n - d)] = diagonal
    return A


def mass_sparse(mass_band: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The non-zeros of the symmetric M of the upper band ``mass_band`` in compressed rows
    (ptr, idx, val) for `sparse_times`. A mass M_f = M_s ⊗ I₃ of nodes in three
    directions that do not couple fills 11 % of its band (n = 360, kd = 23): when M is
    exactly such a Kronecker product (n = 3 n_s, M[3i + d, 3j + e] = M_s[i, j] δ_de), the
    rows of M_s (ptr of n_s + 1 entries, idx the columns of M_s); else those of M."""
    n = mass_band.shape[1]
    dense = banded_to_dense(mass_band)
    if n % 3 == 0 and n:
        scalar = dense[::3, ::3]
        if np.array_equal(dense, np.kron(scalar, np.eye(3))):
            dense = scalar
            n //= 3
    rows, cols = np.nonzero(dense)  # row-major order: columns ascending within a row
    ptr = np.searchsorted(rows, np.arange(n + 1)).astype(np.int64)
    return ptr, cols.astype(np.int64), np.ascontiguousarray(dense[rows, cols])

"""Clamped boundary conditions through reduced coordinates e = B f + C (spec §8, 5.37–5.42).

- ``'full'``: every coordinate of node 1 is fixed at its reference value (r = 0, r_x = e_x,
  r_y = e_y, r_z = e_z, r_yz = 0), so C has 1 at e4, e8, e12 (classical).
- ``'partial'``: only r (e1, e2, e3), r_y,1 (e7), r_y,3 (e9) and r_z,1 (e10) are fixed, all at
  0; the root section may stretch and shear. For the lower-order and 3253 elements the same
  nodal-vector components are fixed (the reference code's analogue, spec §8).

B is the Boolean selection of the free entries; M_f = BᵀMB, Q_f = BᵀQ. The reduced mass is
constant, so it is factorised once with a banded Cholesky (`MassSolver`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ucm_dynamics.beam import elements

CLAMPS = ('full', 'partial')


def validate_clamp(clamp: str) -> str:
    """Return ``clamp`` if it is ``'full'`` or ``'partial'``, else raise ValueError."""
    if clamp not in CLAMPS:
        raise ValueError(f'`clamp` must be one of {CLAMPS}, got {clamp!r}')
    return clamp


def fixed_indices(element: str, clamp: str) -> np.ndarray:
    """0-based indices of the fixed entries of e (all in node 1's block, spec §8)."""
    ops = elements.nodal_operators(element)
    if validate_clamp(clamp) == 'full':
        return np.arange(3 * len(ops))
    y, z = ops.index('y'), ops.index('z')
    return np.array(sorted([0, 1, 2, 3 * y + 0, 3 * y + 2, 3 * z + 0]))


@dataclass(frozen=True, eq=False)
class Clamp:
    """The map e = B f + C between full and reduced coordinates.

    Attributes
    ----------
    free : ndarray of int, shape (n_f,)
        Indices of e kept as f (sorted, so f keeps the node-major order).
    fixed : ndarray of int
        Indices of e held at ``fixed_values``.
    fixed_values : ndarray
        The fixed entries of C (zero elsewhere).
    n_coordinates : int
        Length of e, 3 P n_nodes.
    """

    free: np.ndarray
    fixed: np.ndarray
    fixed_values: np.ndarray
    n_coordinates: int

    @classmethod
    def build(cls, element: str, clamp: str, reference: np.ndarray) -> Clamp:
        """Clamp for ``reference`` nodal vectors (n_nodes, P, 3) holding node 1's values."""
        e_ref = np.asarray(reference, dtype=float).ravel()
        fixed = fixed_indices(element, clamp)
        free = np.setdiff1d(np.arange(e_ref.size), fixed)
        return cls(free, fixed, e_ref[fixed].copy(), e_ref.size)

    def expand(self, f: np.ndarray) -> np.ndarray:
        """e = B f + C, shape (n_coordinates,)."""
        e = np.empty(self.n_coordinates)
        e[self.fixed] = self.fixed_values
        e[self.free] = f
        return e

    def reduce(self, e: np.ndarray) -> np.ndarray:
        """f = Bᵀ e (also Q_f = Bᵀ Q for forces)."""
        return np.asarray(e).reshape(-1)[self.free]

    def selection_matrix(self) -> np.ndarray:
        """B, shape (n_coordinates, n_f) (for tests and small problems)."""
        B = np.zeros((self.n_coordinates, self.free.size))
        B[self.free, np.arange(self.free.size)] = 1.0
        return B

    def offset(self) -> np.ndarray:
        """C, shape (n_coordinates,)."""
        C = np.zeros(self.n_coordinates)
        C[self.fixed] = self.fixed_values
        return C


def _upper_banded(matrix: np.ndarray) -> np.ndarray:
    """Upper banded storage ab[u + i − j, j] = a[i, j] (scipy.linalg.cholesky_banded)."""
    rows, cols = np.nonzero(matrix)
    u = int(np.max(np.abs(cols - rows))) if rows.size else 0
    n = matrix.shape[0]
    ab = np.zeros((u + 1, n))
    for d in range(u + 1):
        ab[u - d, d:] = np.diagonal(matrix, offset=d)
    return ab


class MassSolver:
    """Solve M_f x = rhs with the banded Cholesky factor of the constant reduced mass.

    When the free set holds whole nodal vectors (full clamp), M_f = m_f ⊗ I₃ and the factor
    is that of the scalar m_f (bandwidth 2P − 1), applied to the three components at once;
    otherwise (partial clamp) M_f itself is factorised (bandwidth about 6P). For small
    factored matrices (≤ `DENSE_LIMIT` rows) the solve multiplies by the inverse formed once
    from the factor, because a 100×100 matvec costs less than the banded solver's call
    overhead (~20 µs) and this runs once per step.

    Parameters
    ----------
    scalar_mass : ndarray, shape (n, n)
        Assembled scalar mass m (M = m ⊗ I₃).
    free : ndarray of int
        Free entries of e.
    """

    def __init__(self, scalar_mass: np.ndarray, free: np.ndarray) -> None:
        free = np.asarray(free)
        triples = free.reshape(-1, 3) if free.size % 3 == 0 else None
        self.kronecker = triples is not None and bool(
            np.all(triples == triples[:, :1] + np.arange(3)) and np.all(triples[:, 0] % 3 == 0)
        )
        if self.kronecker:
            scalar_free = triples[:, 0] // 3
            matrix = scalar_mass[np.ix_(scalar_free, scalar_free)]
        else:
            full = np.kron(scalar_mass, np.eye(3))
            matrix = full[np.ix_(free, free)]
        self.matrix = matrix
        # numpy's Cholesky and inverse, not scipy's banded ones: importing scipy.linalg
        # costs a run's start-up 0.3 s (`ucm_dynamics.ahead_of_time`); U = Lᵀ keeps the band
        self.factor = _upper_banded(np.linalg.cholesky(matrix).T)
        self.size = free.size
        self.inverse = None
        if matrix.shape[0] <= self.DENSE_LIMIT:
            self.inverse = np.linalg.inv(matrix)

    DENSE_LIMIT = 160

    @property
    def n(self) -> int:
        """Dimension n_f."""
        return self.size

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """x = M_f⁻¹ rhs for rhs of shape (n_f,) or (n_f, k)."""
        columns = rhs.shape[1:]
        if self.kronecker:  # m_f acts on the node index, the same on x, y, z and columns
            rhs = rhs.reshape(self.matrix.shape[0], -1)
        if self.inverse is not None:
            x = self.inverse @ rhs
        else:
            import scipy.linalg  # the large systems only (module docstring of ahead_of_time)

            x = scipy.linalg.cho_solve_banded((self.factor, False), rhs, check_finite=False)
        return x.reshape(self.size, *columns)

    def dense(self) -> np.ndarray:
        """M_f as a dense (n_f, n_f) matrix."""
        if self.kronecker:
            return np.kron(self.matrix, np.eye(3))
        return self.matrix.copy()

"""Gauss–Legendre volume quadrature over one beam element (spec §7, eq. 5.43).

∫_V f dV ≈ Σ_ijk w_i w_j w_k f(l(ξ_i+1)/2, b η_j/2, h ζ_k/2) · l b h / 8, where ξ, η, ζ are
Gauss points on [−1, 1]. The weights returned here already include the Jacobian l b h / 8.

Schemes (distortional points, volumetric points):

- ``'full'``: 5×3×3 and 5×3×3;
- ``'reduced'``: 1×3×3 and 1×3×3 (the thesis's under-integration in x);
- ``'sri'``: 5×3×3 and 5×1×1, the volumetric penalty on the centreline with weight
  2·2 in (y, z), i.e. b h ∫ ½κ(J − 1)² dx [R-3].
"""

from __future__ import annotations

import numpy as np

SCHEMES = {
    'full': ((5, 3, 3), (5, 3, 3)),
    'reduced': ((1, 3, 3), (1, 3, 3)),
    'sri': ((5, 3, 3), (5, 1, 1)),
}


def validate_scheme(scheme: str) -> str:
    """Return ``scheme`` if it is a known integration scheme, else raise ValueError."""
    if scheme not in SCHEMES:
        raise ValueError(f'`integration` must be one of {tuple(SCHEMES)}, got {scheme!r}')
    return scheme


def gauss_legendre(n: int) -> tuple[np.ndarray, np.ndarray]:
    """n-point Gauss–Legendre points and weights on [−1, 1] (exact to degree 2n − 1)."""
    if int(n) != n or n < 1:
        raise ValueError(f'`n` must be a positive integer, got {n!r}')
    return np.polynomial.legendre.leggauss(int(n))


def box_rule(
    counts: tuple[int, int, int], length: float, width: float, height: float
) -> tuple[np.ndarray, np.ndarray]:
    """Tensor Gauss rule on [0, l] × [−b/2, b/2] × [−h/2, h/2] (spec §7).

    Parameters
    ----------
    counts : (n_x, n_y, n_z)
        Points per direction.
    length, width, height : float, [m]
        Element length l, width b (y) and height h (z).

    Returns
    -------
    points : ndarray, shape (n_x n_y n_z, 3), [m]
        Element-local (x, y, z), x varying slowest.
    weights : ndarray, shape (n_x n_y n_z,), [m³]
        w_i w_j w_k l b h / 8; they sum to the element volume l b h.
    """
    (xi, wx), (eta, wy), (zeta, wz) = (gauss_legendre(n) for n in counts)
    x = length * (xi + 1.0) / 2.0
    y = width * eta / 2.0
    z = height * zeta / 2.0
    X, Y, Z = np.meshgrid(x, y, z, indexing='ij')
    W = wx[:, None, None] * wy[None, :, None] * wz[None, None, :]
    points = np.stack((X.ravel(), Y.ravel(), Z.ravel()), axis=-1)
    weights = W.ravel() * length * width * height / 8.0
    return points, weights


def scheme_rules(
    scheme: str, length: float, width: float, height: float
) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """Distortional and volumetric (points, weights) of a named scheme (spec §7 table).

    Returns
    -------
    (dist_points, dist_weights), (vol_points, vol_weights)
    """
    dist_counts, vol_counts = SCHEMES[validate_scheme(scheme)]
    return (
        box_rule(dist_counts, length, width, height),
        box_rule(vol_counts, length, width, height),
    )

"""Exact constant mass matrix and gravity force of the ANCF beam (spec §4, eq. 5.15).

M^k = ∫ ρ SᵀS dV = m^k ⊗ I₃ with m^k[i, j] = ρ ∫ s_i s_j dV. Each s_i factors into an axial
polynomial X_i(x) and a section monomial Y_i ∈ {1, y, z, yz} (`elements.factors`), so
m^k[i, j] = ρ ∫_0^l X_i X_j dx · ∫_A Y_i Y_j dA, where the section integral is non-zero only
for equal monomials: b h, b³h/12, b h³/12, b³h³/144. Both integrals are done exactly
(polynomial antiderivatives), which reproduces the tables of §4 (e.g. ρbhl/420 [[156, 22l,
…]] for the classical Hermite slots).

Node-major layout: scalar index ``node·P + vector``, coordinate index ``3(node·P + vector)
+ component``, so the assembled M = m ⊗ I₃ (`numpy.kron(m, eye(3))`).
"""

from __future__ import annotations

import numpy as np
from numpy.polynomial import polynomial as poly

from ucm_dynamics.beam import elements


def _section_moments(width: float, height: float) -> dict[str, float]:
    """∫_A Y² dA for the section monomials 1, y, z, yz over [−b/2, b/2] × [−h/2, h/2]."""
    b, h = width, height
    return {'1': b * h, 'y': b**3 * h / 12.0, 'z': b * h**3 / 12.0, 'yz': b**3 * h**3 / 144.0}


def _axial_integral(coefficients: np.ndarray, length: float) -> float:
    """∫_0^l p(x/l) dx = l ∫_0^1 p(ξ) dξ for a polynomial in ξ."""
    antiderivative = poly.polyint(coefficients)
    return length * float(poly.polyval(1.0, antiderivative) - poly.polyval(0.0, antiderivative))


def element_mass_scalar(
    element: str, length: float, width: float, height: float, density: float
) -> np.ndarray:
    """Scalar element mass m^k, shape (2P, 2P), [kg·m^(p_i+p_j)] (spec §4).

    Parameters
    ----------
    element : str
    length : float, [m]
        Element length l.
    width, height : float, [m]
        Cross-section b (y) × h (z).
    density : float, [kg/m³]
    """
    table = elements.factors(element)
    moments = _section_moments(width, height)
    n = len(table)
    m = np.zeros((n, n))
    for i, ((ci, pi), kind_i) in enumerate(table):
        for j, ((cj, pj), kind_j) in enumerate(table):
            if kind_i != kind_j:
                continue
            axial = _axial_integral(poly.polymul(ci, cj), length) * length ** (pi + pj)
            m[i, j] = density * axial * moments[kind_i]
    return m


def assemble_scalar(element_matrix: np.ndarray, n_elements: int) -> np.ndarray:
    """Σ_k Λᵀ m^k Λ for equal elements sharing one node each: (n_nodes·P)² matrix."""
    P = element_matrix.shape[0] // 2
    n = (n_elements + 1) * P
    m = np.zeros((n, n))
    for k in range(n_elements):
        m[k * P : k * P + 2 * P, k * P : k * P + 2 * P] += element_matrix
    return m


def mass_scalar(
    element: str, n_elements: int, length: float, width: float, height: float, density: float
) -> np.ndarray:
    """Assembled scalar mass m of the whole beam of length ``length`` = L; M = m ⊗ I₃."""
    l = length / n_elements
    return assemble_scalar(element_mass_scalar(element, l, width, height, density), n_elements)


def mass_matrix(
    element: str, n_elements: int, length: float, width: float, height: float, density: float
) -> np.ndarray:
    """Assembled mass matrix M = m ⊗ I₃, shape (3 P n_nodes,)², node-major (spec §3–§4)."""
    return np.kron(mass_scalar(element, n_elements, length, width, height, density), np.eye(3))


def gravity_force(
    element: str,
    n_elements: int,
    length: float,
    width: float,
    height: float,
    density: float,
    gravity: float = 9.81,
) -> np.ndarray:
    """Assembled generalised gravity force Q_ext = Σ Λᵀ ∫ ρ Sᵀ g dV, g = (0, 0, −g) [R-1].

    Parameters
    ----------
    gravity : float, [m/s²]
        Magnitude g of the gravitational acceleration along −z.

    Returns
    -------
    ndarray, shape (n_nodes, P, 3), [N or N·m]
        Only z components are non-zero; for the classical element each element gives
        −ρ g b h l [1/2, l/12, 0, 0, 1/2, −l/12, 0, 0] (spec §4).
    """
    l = length / n_elements
    table = elements.factors(element)
    P = len(table) // 2
    per_element = np.array(
        [_axial(c, p, l) * width * height if kind == '1' else 0.0 for (c, p), kind in table]
    )
    Q = np.zeros((n_elements + 1, P, 3))
    Q[:-1, :, 2] += -density * gravity * per_element[:P]
    Q[1:, :, 2] += -density * gravity * per_element[P:]
    return Q


def _axial(coefficients, l_power: int, length: float) -> float:
    """∫_0^l l^p X(ξ) dx."""
    return _axial_integral(np.asarray(coefficients, dtype=float), length) * length**l_power

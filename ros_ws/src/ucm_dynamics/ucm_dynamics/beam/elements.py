"""The three ANCF beam elements: shape functions and their material gradients (spec §2).

Every shape function of the three elements factors into an axial part and a cross-section
part, ``s_i(x, y, z) = X_i(x) Y_i(y, z)`` with ``Y_i ∈ {1, y, z, yz}``. For example the
classical ``s3 = l(η − ξη) = (1 − ξ) y`` has ``X = 1 − ξ`` and ``Y = y``. This module stores
each element as that list of factors and differentiates them exactly, so values, gradients
and the mixed derivative ``∂y∂z`` used by the interpolation check come from one table.

Element names: ``'classical'`` (Yakoub–Shabana, nodal vectors r, r_x, r_y, r_z),
``'lower'`` (Matikainen "32₁₀₁₁₁3", r, r_y, r_z, r_yz) and ``'3253'`` (r, r_x, r_y, r_z, r_yz).

References
----------
spec/beam.md §2 (shape functions), §2.4 (interpolation check), §9 (reference state).
"""

from __future__ import annotations

import numpy as np
from numpy.polynomial import polynomial as poly

ELEMENTS = ('classical', 'lower', '3253')

# Axial factors as (coefficients in ξ = x/l, power p of the l prefactor): X = l^p Σ c_n ξ^n.
_H1 = ((1.0, 0.0, -3.0, 2.0), 0)  # 1 − 3ξ² + 2ξ³
_H2 = ((0.0, 1.0, -2.0, 1.0), 1)  # l(ξ − 2ξ² + ξ³)
_H3 = ((0.0, 0.0, 3.0, -2.0), 0)  # 3ξ² − 2ξ³
_H4 = ((0.0, 0.0, -1.0, 1.0), 1)  # l(−ξ² + ξ³)
_N1 = ((1.0, -1.0), 0)  # 1 − ξ
_N2 = ((0.0, 1.0), 0)  # ξ

# Per element: the nodal-vector operators (node order of §2) and the (axial, section) factors
# of s_1 … s_N. The section factor is the monomial in (y, z) that multiplies X_i.
_TABLE = {
    'classical': (
        ('1', 'x', 'y', 'z'),
        [
            (_H1, '1'),
            (_H2, '1'),
            (_N1, 'y'),
            (_N1, 'z'),
            (_H3, '1'),
            (_H4, '1'),
            (_N2, 'y'),
            (_N2, 'z'),
        ],
    ),
    'lower': (
        ('1', 'y', 'z', 'yz'),
        [
            (_N1, '1'),
            (_N1, 'y'),
            (_N1, 'z'),
            (_N1, 'yz'),
            (_N2, '1'),
            (_N2, 'y'),
            (_N2, 'z'),
            (_N2, 'yz'),
        ],
    ),
    '3253': (
        ('1', 'x', 'y', 'z', 'yz'),
        [
            (_H1, '1'),
            (_H2, '1'),
            (_N1, 'y'),
            (_N1, 'z'),
            (_N1, 'yz'),
            (_H3, '1'),
            (_H4, '1'),
            (_N2, 'y'),
            (_N2, 'z'),
            (_N2, 'yz'),
        ],
    ),
}


def validate_element(element: str) -> str:
    """Return ``element`` if it names one of the three elements, else raise ValueError."""
    if element not in _TABLE:
        raise ValueError(f'`element` must be one of {ELEMENTS}, got {element!r}')
    return element


def nodal_operators(element: str) -> tuple[str, ...]:
    """Derivative operators of the nodal vectors of one node, in storage order (spec §2).

    ``'1'`` is the position r, ``'x'`` is r_x = ∂r/∂x, ``'yz'`` is r_yz = ∂²r/∂y∂z.
    """
    return _TABLE[validate_element(element)][0]


def vectors_per_node(element: str) -> int:
    """P, the number of 3-vectors per node: 4 (classical, lower) or 5 (3253)."""
    return len(nodal_operators(element))


def factors(element: str) -> list[tuple[tuple[tuple[float, ...], int], str]]:
    """The (axial, section) factors of s_1 … s_2P: ``((coefficients in ξ, l power), kind)``.

    ``s_i = l^p Σ_n c_n ξ^n · Y`` with Y = 1, y, z or yz for kind ``'1'``, ``'y'``, ``'z'``,
    ``'yz'``. Used by `ucm_dynamics.beam.mass` to integrate SᵀS exactly.
    """
    return list(_TABLE[validate_element(element)][1])


def _axial(factor, x: np.ndarray, length: float, order: int) -> np.ndarray:
    """``d^order X / dx^order`` of an axial factor at x ∈ [0, l] (chain rule dξ/dx = 1/l)."""
    coefficients, l_power = factor
    c = np.asarray(coefficients, dtype=float)
    if order:
        c = poly.polyder(c, order)
    return length ** (l_power - order) * poly.polyval(x / length, c)


def _section(kind: str, y: np.ndarray, z: np.ndarray, dy: int, dz: int) -> np.ndarray:
    """Mixed partial ``∂^dy ∂^dz`` of the section monomial 1, y, z or yz."""
    exponents = {'1': (0, 0), 'y': (1, 0), 'z': (0, 1), 'yz': (1, 1)}[kind]
    if dy > exponents[0] or dz > exponents[1]:
        return np.zeros(np.broadcast(y, z).shape)
    value_y = y if exponents[0] - dy == 1 else np.ones_like(y)
    value_z = z if exponents[1] - dz == 1 else np.ones_like(z)
    return value_y * value_z


def shape_derivative(
    element: str, x, y, z, length: float, dx: int = 0, dy: int = 0, dz: int = 0
) -> np.ndarray:
    """Partial derivative ``∂^dx ∂^dy ∂^dz s_i`` of every shape function at points.

    Parameters
    ----------
    element : str
        ``'classical'``, ``'lower'`` or ``'3253'``.
    x, y, z : array_like, broadcastable, [m]
        Element-local material coordinates, x ∈ [0, l], y ∈ [−b/2, b/2], z ∈ [−h/2, h/2].
    length : float, [m]
        Element length l.
    dx, dy, dz : int
        Derivative orders.

    Returns
    -------
    ndarray, shape (..., 2P)
        One column per shape function s_1 … s_2P.
    """
    x, y, z = np.broadcast_arrays(*(np.asarray(a, dtype=float) for a in (x, y, z)))
    factors = _TABLE[validate_element(element)][1]
    columns = [
        _axial(axial, x, length, dx) * _section(kind, y, z, dy, dz) for axial, kind in factors
    ]
    return np.stack(columns, axis=-1)


def shape_functions(element: str, x, y, z, length: float) -> np.ndarray:
    """Shape functions s_1 … s_2P at points, shape (..., 2P) (spec §2)."""
    return shape_derivative(element, x, y, z, length)


def shape_gradients(element: str, points: np.ndarray, length: float) -> np.ndarray:
    """Material gradients ∇s_k = (∂x, ∂y, ∂z) s_k at points (spec §5).

    Parameters
    ----------
    element : str
    points : ndarray, shape (n_points, 3), [m]
        Element-local (x, y, z).
    length : float, [m]

    Returns
    -------
    ndarray, shape (n_points, 2P, 3)
        ``G[p, k, j] = ∂s_k/∂X_j`` at point p; F = Σ_k e_k ∇s_kᵀ.
    """
    points = np.asarray(points, dtype=float)
    x, y, z = points[..., 0], points[..., 1], points[..., 2]
    return np.stack(
        [
            shape_derivative(element, x, y, z, length, dx=1),
            shape_derivative(element, x, y, z, length, dy=1),
            shape_derivative(element, x, y, z, length, dz=1),
        ],
        axis=-1,
    )


_OPERATOR_ORDERS = {
    '1': (0, 0, 0),
    'x': (1, 0, 0),
    'y': (0, 1, 0),
    'z': (0, 0, 1),
    'yz': (0, 1, 1),
}


def interpolation_matrix(element: str, length: float) -> np.ndarray:
    """The matrix D of the interpolation check, D[j, i] = (op_j s_i)(node_j, 0, 0) (spec §2.4).

    Rows run over node A's nodal operators then node B's; D must be the identity for the
    nodal coordinates to mean what the element claims.
    """
    rows = []
    for x_node in (0.0, length):
        for op in nodal_operators(element):
            dx, dy, dz = _OPERATOR_ORDERS[op]
            rows.append(shape_derivative(element, x_node, 0.0, 0.0, length, dx, dy, dz))
    return np.array(rows)


def reference_nodes(element: str, n_elements: int, length: float) -> np.ndarray:
    """Nodal vectors of the straight, stress-free beam along +x (spec §9, all nodes [R-4]).

    Parameters
    ----------
    element : str
    n_elements : int
    length : float, [m]
        Beam length L.

    Returns
    -------
    ndarray, shape (n_elements + 1, P, 3)
        r = ((i−1) l, 0, 0), r_x = e_x, r_y = e_y, r_z = e_z, r_yz = 0.
    """
    ops = nodal_operators(element)
    nodes = np.zeros((n_elements + 1, len(ops), 3))
    nodes[:, ops.index('1'), 0] = np.linspace(0.0, length, n_elements + 1)
    for axis, op in enumerate(('x', 'y', 'z')):
        if op in ops:
            nodes[:, ops.index(op), axis] = 1.0
    return nodes


def element_coordinates(nodes: np.ndarray) -> np.ndarray:
    """Gather e^k = [node k; node k+1] for every element: (n_nodes, P, 3) -> (n_el, 2P, 3)."""
    return np.concatenate((nodes[:-1], nodes[1:]), axis=1)


def interpolate(element: str, element_nodes: np.ndarray, points: np.ndarray, length: float):
    """Position r = Σ_k s_k e_k at element-local points of one element.

    Parameters
    ----------
    element_nodes : ndarray, shape (2P, 3)
        The element's nodal vectors e^k.
    points : ndarray, shape (..., 3), [m]

    Returns
    -------
    ndarray, shape (..., 3), [m]
    """
    points = np.asarray(points, dtype=float)
    s = shape_functions(element, points[..., 0], points[..., 1], points[..., 2], length)
    return s @ element_nodes


def deformation_gradient(element_nodes: np.ndarray, gradients: np.ndarray) -> np.ndarray:
    """F = Σ_k e_k ∇s_kᵀ (spec §5).

    Parameters
    ----------
    element_nodes : ndarray, shape (..., 2P, 3)
        Nodal vectors of one or more elements (leading axes broadcast with the points').
    gradients : ndarray, shape (n_points, 2P, 3)

    Returns
    -------
    ndarray, shape (..., n_points, 3, 3)
    """
    return np.einsum('...ki,pkj->...pij', element_nodes, gradients)

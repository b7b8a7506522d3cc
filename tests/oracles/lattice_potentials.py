"""Numpy oracle of the lattice's spring families (lattice spec §2.2, thesis eq. 3.38).

The physics the plant runs is `ucm_dynamics.lattice.springs` (numba); this independent
numpy transcription of the same table is what the tests compare it against, to round-off.
Every potential ``u(x)`` is C², strictly convex with ``u(0) = 0`` its global minimum;
``f(x) = u'(x)`` is the spring tension [N] at stretch ``x`` [m]; ``f'(x)`` the stiffness.
The Toda spring is evaluated with ``expm1`` to avoid cancellation near ``x = 0``.
"""

from __future__ import annotations

import numpy as np

KINDS = tuple(range(7))


def tension(kind: int, x: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Spring tension ``f(x) = u'(x)`` [N] for springs of one kind (arrays broadcast)."""
    if kind == 6:
        return a * np.expm1(b * x)
    if kind == 1:
        return x * (a + b * x * x)
    x2 = x * x
    if kind == 0:
        return a * x2 * x
    if kind == 2:
        return a * x2 * x2 * x
    if kind == 3:
        return x2 * x * (a + b * x2)
    if kind == 4:
        return a * x2 * x2 * x2 * x
    if kind == 5:
        return x2 * x2 * x * (a + b * x2)
    raise ValueError(f'`kind` must be one of {KINDS}; got {kind}')


def potential(kind: int, x: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Spring potential ``u(x)`` [J] for springs of one kind (arrays broadcast)."""
    if kind == 6:
        return (a / b) * np.expm1(b * x) - a * x
    x2 = x * x
    if kind == 0:
        return 0.25 * a * x2 * x2
    if kind == 1:
        return x2 * (0.5 * a + 0.25 * b * x2)
    if kind == 2:
        return a * x2 * x2 * x2 / 6.0
    if kind == 3:
        return x2 * x2 * (0.25 * a + b * x2 / 6.0)
    if kind == 4:
        return 0.125 * a * x2 * x2 * x2 * x2
    if kind == 5:
        return x2 * x2 * x2 * (a / 6.0 + 0.125 * b * x2)
    raise ValueError(f'`kind` must be one of {KINDS}; got {kind}')


def stiffness(kind: int, x: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Tangent stiffness ``f'(x) = u''(x)`` [N/m] for springs of one kind."""
    if kind == 6:
        return a * b * np.exp(b * x)
    x2 = x * x
    if kind == 0:
        return 3.0 * a * x2
    if kind == 1:
        return a + 3.0 * b * x2
    if kind == 2:
        return 5.0 * a * x2 * x2
    if kind == 3:
        return x2 * (3.0 * a + 5.0 * b * x2)
    if kind == 4:
        return 7.0 * a * x2 * x2 * x2
    if kind == 5:
        return x2 * x2 * (5.0 * a + 7.0 * b * x2)
    raise ValueError(f'`kind` must be one of {KINDS}; got {kind}')


def lattice_force_and_energy(lattice, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, float]:
    """``F_i = f_{i+1}(x_{i+1}) - f_i(x_i)`` [N] and ``H = Σ ½ m v² + Σ u(x)`` [J] of one state,
    from the stretches ``x = diff`` of the positions padded with the walls (§2.3–2.4)."""
    walls = (1, 1) if lattice.boundary == 'fixed-fixed' else (1, 0)
    x = np.diff(np.pad(q, walls))
    springs = list(zip(lattice.kinds, x, lattice.a, lattice.b, strict=True))
    f = np.array([tension(kind, xi, a, b) for kind, xi, a, b in springs])
    u = np.array([potential(kind, xi, a, b) for kind, xi, a, b in springs])
    if lattice.boundary == 'fixed-free':
        f = np.append(f, 0.0)
    return f[1:] - f[:-1], float(0.5 * np.sum(lattice.masses * v * v) + np.sum(u))

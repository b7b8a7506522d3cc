"""The seven spring families of the lattice spec (§2.2, thesis eq. 3.38).

Every potential ``u(x)`` is C², strictly convex with ``u(0) = 0`` its global minimum.
``f(x) = u'(x)`` is the spring tension [N] at stretch ``x`` [m].

======  ==================================  =========================
kind    u(x)                                f(x) = u'(x)
======  ==================================  =========================
0       a/4 x^4                             a x^3
1       a/2 x^2 + b/4 x^4   (FPU-β)         a x + b x^3
2       a/6 x^6                             a x^5
3       a/4 x^4 + b/6 x^6                   a x^3 + b x^5
4       a/8 x^8                             a x^7
5       a/6 x^6 + b/8 x^8                   a x^5 + b x^7
6       (a/b) e^{bx} - a x - a/b  (Toda)    a (e^{bx} - 1)
======  ==================================  =========================

The Toda spring is evaluated with ``expm1`` to avoid cancellation near ``x = 0``.
"""

from __future__ import annotations

import numpy as np

TODA = 6
FPU_BETA = 1
KINDS = tuple(range(7))
KIND_NAMES = {
    0: 'quartic',
    1: 'fpu_beta',
    2: 'sextic',
    3: 'quartic_sextic',
    4: 'octic',
    5: 'sextic_octic',
    6: 'toda',
}
#: kinds whose ``b`` parameter is unused
SINGLE_PARAMETER_KINDS = (0, 2, 4)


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

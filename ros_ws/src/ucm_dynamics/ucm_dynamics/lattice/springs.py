"""The seven spring families of the lattice (spec §2.2).

The one source of the lattice's spring laws: `Lattice` (the numpy-facing model) evaluates
`spring` over arrays, the compiled right-hand sides of :mod:`.compiled` compile it. This
module imports no numba: a process that only evaluates the model (a controller node) does
not pay numba's import. Every potential ``u(x)`` is C², strictly convex with ``u(0) = 0``
its global minimum; ``f(x) = u'(x)`` is the spring tension [N] at stretch ``x`` [m]
(thesis eq. 3.38):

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


def spring(kind: int, a, b, x, tension: bool = True, potential: bool = True):
    """(tension f(x) [N], potential u(x) [J]) of springs of family `kind` at stretch ``x`` [m].

    Plain arithmetic and numpy ufuncs: numpy evaluates it over arrays of springs of one
    kind (`Lattice`), numba compiles it for one spring (:mod:`.compiled`). ``tension`` or
    ``potential`` False: that part is not evaluated (0.0), so numpy does only the work asked.
    """
    if kind == 6:
        e = np.expm1(b * x)
        return (a * e if tension else 0.0), ((a / b) * e - a * x if potential else 0.0)
    x2 = x * x
    if kind == 1:
        f = x * (a + b * x2) if tension else 0.0
        return f, (x2 * (0.5 * a + 0.25 * b * x2) if potential else 0.0)
    if kind == 0:
        return (a * x2 * x if tension else 0.0), (0.25 * a * x2 * x2 if potential else 0.0)
    if kind == 2:
        f = a * x2 * x2 * x if tension else 0.0
        return f, (a * x2 * x2 * x2 / 6.0 if potential else 0.0)
    if kind == 3:
        f = x2 * x * (a + b * x2) if tension else 0.0
        return f, (x2 * x2 * (0.25 * a + b * x2 / 6.0) if potential else 0.0)
    if kind == 4:
        f = a * x2 * x2 * x2 * x if tension else 0.0
        return f, (0.125 * a * x2 * x2 * x2 * x2 if potential else 0.0)
    f = x2 * x2 * x * (a + b * x2) if tension else 0.0
    return f, (x2 * x2 * x2 * (a / 6.0 + 0.125 * b * x2) if potential else 0.0)

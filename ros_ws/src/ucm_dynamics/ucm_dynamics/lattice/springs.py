"""The seven spring families of the lattice and the spring forces and energies (spec §2.2–2.4).

The one source of the lattice's physics: `Lattice` (the numpy-facing model) and the
compiled right-hand sides of :mod:`.compiled` call these numba functions. Every potential
``u(x)`` is C², strictly convex with ``u(0) = 0`` its global minimum; ``f(x) = u'(x)`` is
the spring tension [N] at stretch ``x`` [m] (thesis eq. 3.38):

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

The kernels read the lattice as the tuple ``springs = (masses, kinds, a, b, fixed_free)``
(`Lattice.spring_arrays`); spring ``j`` joins mass ``j - 1`` and mass ``j``, the walls being
index ``-1`` and ``n``.
"""

from __future__ import annotations

import math

from numba import njit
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


@njit(cache=True, inline='always')
def spring(kind, a, b, x):
    """(tension f(x) [N], potential u(x) [J]) of one spring of family `kind`."""
    if kind == 6:
        e = math.expm1(b * x)
        return a * e, (a / b) * e - a * x
    x2 = x * x
    if kind == 1:
        return x * (a + b * x2), x2 * (0.5 * a + 0.25 * b * x2)
    if kind == 0:
        return a * x2 * x, 0.25 * a * x2 * x2
    if kind == 2:
        return a * x2 * x2 * x, a * x2 * x2 * x2 / 6.0
    if kind == 3:
        return x2 * x * (a + b * x2), x2 * x2 * (0.25 * a + b * x2 / 6.0)
    if kind == 4:
        return a * x2 * x2 * x2 * x, 0.125 * a * x2 * x2 * x2 * x2
    return x2 * x2 * x * (a + b * x2), x2 * x2 * x2 * (a / 6.0 + 0.125 * b * x2)


@njit(cache=True, inline='always')
def spring_forces(springs, q, force):
    """Write the spring force on each mass into ``force`` and return the spring energy [J].

    ``F_i = f_{i+1}(q_{i+1} - q_i) - f_i(q_i - q_{i-1})`` [N] (§2.3),
    ``V = Σ_j u_j(x_j)`` [J] (§2.4); ``q`` [m] and ``force`` have the lattice's n entries.
    """
    _, kinds, a, b, fixed_free = springs
    n = q.size
    potential = 0.0
    previous = 0.0
    for j in range(kinds.size):
        left = q[j - 1] if j > 0 else 0.0
        right = q[j] if j < n else 0.0
        f, u = spring(kinds[j], a[j], b[j], right - left)
        potential += u
        if j > 0:
            force[j - 1] = f - previous  # F_i = f_{i+1} - f_i
        previous = f
    if fixed_free:
        force[n - 1] = -previous
    return potential


@njit(cache=True, inline='always')
def kinetic(masses, v):
    """``T = ½ Σ m_i q_i'²`` [J], summed in coordinate order."""
    total = 0.0
    for i in range(masses.size):
        total += masses[i] * (v[i] * v[i])
    return 0.5 * total


@njit(cache=True)
def forces(springs, q, out):
    """The spring forces of each row of ``q`` (k, n) into ``out`` (k, n) [N]."""
    for k in range(q.shape[0]):
        spring_forces(springs, q[k], out[k])


@njit(cache=True)
def energies(springs, q, v, kinetic_out, potential_out):
    """``T`` and ``V`` [J] of each row of ``q, v`` (k, n) into the (k,) outputs (§2.4)."""
    masses = springs[0]
    scratch = np.empty(masses.size)
    for k in range(q.shape[0]):
        potential_out[k] = spring_forces(springs, q[k], scratch)
        kinetic_out[k] = kinetic(masses, v[k])

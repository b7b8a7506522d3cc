"""Tangent stiffness K_f = ∂Q_el,f/∂f of the reduced beam in symmetric banded storage.

Linearised about f, the reduced equations of motion (spec §8) read
M_f δf̈ + K_f δf = δQ, with K_f = Bᵀ (∂Q_el/∂e) B the Hessian of the quadrature energy
U_el (spec §6, §10), hence symmetric. A coordinate of node i enters only elements i − 1 and
i, so it moves the forces of nodes i − 1 … i + 1: in node-major f the half-bandwidth is
2 · 3P − 1 (23 for the classical and lower-order elements, 29 for 3253), whatever the
number of elements.

K_f is built by central differences of the (compiled) elastic force along coloured
directions: all coordinates with the same slot in their node block and the same node
index modulo 3 are perturbed at once, because coordinates of nodes three apart never share
a force row. That is 3 · 3P colours, so 2 · 3 · 3P force evaluations give the whole band
(72 for 12 coordinates per node), for any number of elements. The storage is LAPACK's
upper symmetric band (``scipy.linalg.cholesky_banded``): ``ab[kd + i − j, j] = K[i, j]``
for i <= j.

Step: each coordinate is moved by ±``step`` (default 1e-6; positions in m, gradients
unitless, both O(0.1–1) in the beam). The truncation error of the central difference is
O(step²) relative and the round-off O(ε/step · |Q|/|K|); together about 1e-9 relative for
the thesis beam (tested against plain differences and for symmetry,
``tests/unit/beam/test_tangent.py``). The band is symmetrised, ½(K + Kᵀ).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
import weakref

import numpy as np

from ucm_dynamics.band_storage import banded_to_dense  # noqa: F401 (re-exported)
from ucm_dynamics.beam import elastic_compiled, elements, quadrature
from ucm_dynamics.beam.physics import BeamPhysics

DEFAULT_STEP = 1e-6
TANGENT_METHODS = ('analytic', 'fd')
_KERNELS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_SOFT_KERNELS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


@dataclass(frozen=True, eq=False)
class BandColouring:
    """Where the coloured differences of one beam land in the band (precomputed once).

    Attributes
    ----------
    bandwidth : int
        Half-bandwidth kd of K_f (upper band storage has kd + 1 rows).
    colours : ndarray of int, shape (n_f,)
        Colour of each coordinate of f.
    directions : ndarray, shape (n_colours, n_f)
        0/1 indicator of the coordinates perturbed together.
    rows, cols : ndarray of int
        All pairs (i, j) of f with |node_i − node_j| <= 1 (the structural non-zeros).
    """

    bandwidth: int
    colours: np.ndarray
    directions: np.ndarray
    rows: np.ndarray
    cols: np.ndarray

    @classmethod
    def build(cls, model: BeamPhysics) -> BandColouring:
        block = 3 * model.vectors_per_node
        free = model.clamp.free
        node = free // block
        slot = free % block
        colours = slot * 3 + node % 3
        used = np.unique(colours)
        colours = np.searchsorted(used, colours)  # dense 0 … n_colours − 1
        directions = (colours[None, :] == np.arange(used.size)[:, None]).astype(float)
        rows, cols = np.nonzero(np.abs(node[:, None] - node[None, :]) <= 1)
        bandwidth = int(np.max(np.abs(rows - cols)))
        return cls(bandwidth, colours, directions, rows, cols)

    @property
    def n_colours(self) -> int:
        return int(self.directions.shape[0])


def coloured_columns(
    force: Callable[[np.ndarray], np.ndarray],
    f: np.ndarray,
    colouring: BandColouring,
    step: float = DEFAULT_STEP,
) -> np.ndarray:
    """D[c] = (Q(f + h d_c) − Q(f − h d_c)) / 2h for every colour c: shape (n_colours, n_f)."""
    f = np.asarray(f, dtype=float)
    D = np.empty(colouring.directions.shape)
    for c, direction in enumerate(colouring.directions):
        D[c] = (force(f + step * direction) - force(f - step * direction)) / (2.0 * step)
    return D


def band_from_columns(D: np.ndarray, colouring: BandColouring) -> np.ndarray:
    """Symmetrised upper band ``ab`` (kd + 1, n_f) from the coloured differences ``D``.

    K[i, j] = D[colour(j), i] for the structural pairs; ab holds ½(K + Kᵀ) for i <= j.
    """
    rows, cols = colouring.rows, colouring.cols
    values = D[colouring.colours[cols], rows]  # K[i, j]
    upper = rows <= cols
    kd = colouring.bandwidth
    n = colouring.colours.size
    ab = np.zeros((kd + 1, n))
    np.add.at(ab, (kd + rows[upper] - cols[upper], cols[upper]), 0.5 * values[upper])
    lower = ~upper  # K[i, j] with i > j contributes to the upper entry (j, i)
    np.add.at(ab, (kd + cols[lower] - rows[lower], rows[lower]), 0.5 * values[lower])
    # the diagonal was added twice with weight ½ only once: restore it
    diagonal = rows == cols
    ab[kd, cols[diagonal]] = values[diagonal]
    return ab


def reduced_kernels(model: BeamPhysics) -> elastic_compiled.ReducedKernels:
    """The compiled reduced force and analytic tangent of ``model`` (built once per model)."""
    kernels = _KERNELS.get(model)
    if kernels is None:
        clamp = model.clamp
        kernels = elastic_compiled.ReducedKernels(
            clamp.free, clamp.fixed, clamp.fixed_values, model.reference, *model.kernel_args
        )
        _KERNELS[model] = kernels
    return kernels


def soft_rule_counts(counts: tuple[int, int, int]) -> tuple[int, int, int]:
    """Gauss points per direction of the coarse rule of `soft_kernels`: ⌈n/2⌉ of each
    (5×3×3 → 3×2×2, 1×3×3 → 1×2×2)."""
    return tuple((int(n) + 1) // 2 for n in counts)


def soft_kernels(model: BeamPhysics) -> elastic_compiled.ReducedKernels:
    """Reduced kernels of ``model`` whose distortional rule is `soft_rule_counts` of the
    model's (built once per model): the K_soft of the split tangent of Newton's iteration
    matrix (``beam.implicit.SplitBeamSystem``), never a force.

    The distortional stiffness of the coarse rule is the Hessian of a coarser quadrature
    of the same energy: 12 instead of 45 points for the SRI beam, 3.5-4x cheaper, and
    within ~5 % of the exact K_soft (``tests/unit/beam/test_tangent.py``). That is what
    the iteration matrix needs: at the steps the beam is run with, β'M dominates K_soft
    (the exact one refreshed only every tenth time is already off by more), and the
    residual keeps the model's quadrature, so the converged answer does not change.
    Measured on the 30-element free fall (``scripts/bench beam-accuracy``): the same
    Newton statistics at 1 ms/17, 2e-4 s and 5e-4 s as with the exact K_soft.
    """
    kernels = _SOFT_KERNELS.get(model)
    if kernels is None:
        p = model.params
        counts = soft_rule_counts(quadrature.SCHEMES[p.integration][0])
        points, weights = quadrature.box_rule(counts, p.element_length, p.width, p.height)
        grads = elements.shape_gradients(p.element, points, p.element_length)
        clamp = model.clamp
        kernels = elastic_compiled.ReducedKernels(
            clamp.free, clamp.fixed, clamp.fixed_values, model.reference,
            np.ascontiguousarray(grads), weights, model.grads_vol, model.w_vol,
            model.material_code, model.material_params,
        )  # fmt: skip
        _SOFT_KERNELS[model] = kernels
    return kernels


def tangent_banded(
    model: BeamPhysics,
    f: np.ndarray | None = None,
    *,
    method: str = 'analytic',
    step: float = DEFAULT_STEP,
    colouring: BandColouring | None = None,
    force: Callable[[np.ndarray], np.ndarray] | None = None,
) -> np.ndarray:
    """K_f = ∂Q_el,f/∂f at ``f`` in symmetric upper band storage, shape (kd + 1, n_f).

    Parameters
    ----------
    model : BeamPhysics
        Any element, clamp, quadrature and material.
    f : ndarray, shape (n_f,), optional
        State [m, –] to linearise about (default: the undeformed rest state, spec §9).
    method : str
        ``'analytic'`` (default): the compiled second derivative of the quadrature energy
        (``elastic_compiled.ReducedKernels.tangent_band``, exact up to round-off, whatever the
        model's backend); ``'fd'``: coloured central differences of the model's elastic
        force (2 · 3 · 3P evaluations).
    step : float
        Central-difference step on each coordinate (``'fd'``).
    colouring : BandColouring, optional
        Precomputed ``BandColouring.build(model)`` (``'fd'``; reuse it across calls).
    force : callable ``force(f) -> Q_el,f``, optional
        Elastic force to difference (``'fd'``; default ``model.elastic_force``).

    Returns
    -------
    ab : ndarray, shape (kd + 1, n_f), [N/m, N, N·m]
        ``ab[kd + i − j, j] = K_f[i, j]`` for i <= j (``scipy.linalg.cholesky_banded``).
    """
    if method not in TANGENT_METHODS:
        raise ValueError(f'`method` must be one of {TANGENT_METHODS}; got {method!r}')
    if not (np.isfinite(step) and step > 0):
        raise ValueError(f'`step` must be a positive difference step; got {step!r}')
    if f is None:
        f = model.initial_state()[0]
    if method == 'analytic':
        return reduced_kernels(model).tangent_band(f)
    colouring = BandColouring.build(model) if colouring is None else colouring
    force = model.elastic_force if force is None else force
    return band_from_columns(coloured_columns(force, f, colouring, step), colouring)


def dense_to_banded(A: np.ndarray, kd: int) -> np.ndarray:
    """Upper band storage (kd + 1, n) of the symmetric matrix ``A`` (entries beyond kd dropped)."""
    n = A.shape[0]
    ab = np.zeros((kd + 1, n))
    for d in range(min(kd, n - 1) + 1):
        ab[kd - d, d:] = np.diagonal(A, offset=d)
    return ab

"""Largest stable explicit step of the beam (spec §15 "Stable Verlet steps", [R-3]).

Linearised about a state f, the free beam obeys M_f δf̈ + K_f δf = 0 with the tangent
stiffness K_f = ∂Q_el,f/∂f. With ω_max² the largest eigenvalue of K_f x = ω² M_f x, the
Störmer–Verlet (and modified Verlet) step is stable for Δt < 2/ω_max and classical RK4 for
Δt < 2√2/ω_max. At the undeformed state this gives 3.39e-6 s (8 elements), 2.74e-6 s (30)
and 1.69e-6 s (60) for the thesis beam (SRI, classical).

K_f is built by central differences of the elastic force, perturbing many coordinates at
once: a coordinate of node i only moves the forces of nodes i−1 … i+1, so coordinates of
nodes three apart never share a row. 2 · 3 · 3P force evaluations give the whole banded
K_f, whatever the number of elements. Up to `DENSE_EIGEN_LIMIT` coordinates the eigenvalues
come from the dense problem, beyond from Lanczos on the sparse matrices.
"""

from __future__ import annotations

import math
import warnings
import weakref

import numpy as np

from ucm_dynamics.beam.physics import BeamPhysics

STABILITY_FACTORS = {'verlet': 2.0, 'modified_verlet': 2.0, 'rk4': 2.0 * math.sqrt(2.0)}
#: above this many coordinates ω_max comes from Lanczos on the sparse K_f and M_f (memory
#: O(n_f), ~1 s for 12 000 coordinates) instead of the dense eigenproblem (8 n_f² bytes per
#: matrix and O(n_f³) time: 300 elements took 780 MB and 14 s)
DENSE_EIGEN_LIMIT = 1500
_UNDEFORMED_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _stiffness_columns(model: BeamPhysics, f: np.ndarray | None, step: float):
    """The nonzero entries of K_f = ∂Q_el,f/∂f by colour: yields ``(rows, j, values)``,
    column j's entries on the rows of nodes next to its own (unsymmetrised)."""
    if f is None:
        f = model.initial_state()[0]
    f = np.asarray(f, dtype=float)
    block = 3 * model.vectors_per_node
    free = model.clamp.free
    node = free // block
    slot = free % block
    for s in range(block):
        for residue in range(3):
            members = np.nonzero((slot == s) & (node % 3 == residue))[0]
            if members.size == 0:
                continue
            direction = np.zeros(free.size)
            direction[members] = step
            dQ = (model.elastic_force(f + direction) - model.elastic_force(f - direction)) / (
                2.0 * step
            )
            for j in members:
                rows = np.flatnonzero(np.abs(node - node[j]) <= 1)
                yield rows, j, dQ[rows]


def tangent_stiffness(model: BeamPhysics, f: np.ndarray | None = None, step: float = 1e-6):
    """K_f = ∂Q_el,f/∂f at ``f`` (default: undeformed), dense (n_f, n_f), symmetrised.

    Parameters
    ----------
    model : BeamPhysics
    f : ndarray, shape (n_f,), optional
        State to linearise about [m, –].
    step : float
        Central-difference step on each coordinate (positions in m, gradients unitless).
    """
    n = model.n_free
    K = np.zeros((n, n))
    for rows, j, values in _stiffness_columns(model, f, step):
        K[rows, j] = values
    return 0.5 * (K + K.T)


def sparse_tangent_stiffness(model: BeamPhysics, f: np.ndarray | None = None, step: float = 1e-6):
    """`tangent_stiffness` as a scipy.sparse CSR matrix: memory O(n_f), not O(n_f²)."""
    import scipy.sparse

    rows, cols, values = [], [], []
    for r, j, v in _stiffness_columns(model, f, step):
        rows.append(r)
        cols.append(np.full(r.size, j))
        values.append(v)
    n = model.n_free
    K = scipy.sparse.csr_matrix(
        (np.concatenate(values), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)
    )
    return 0.5 * (K + K.T)


def _sparse_mass(model: BeamPhysics):
    """M_f as a scipy.sparse CSR matrix (from the solver's factored matrix)."""
    import scipy.sparse

    matrix = scipy.sparse.csr_matrix(model.mass_solver.matrix)
    if model.mass_solver.kronecker:
        return scipy.sparse.kron(matrix, scipy.sparse.identity(3), format='csr')
    return matrix


def _largest_sparse_eigenvalue(model: BeamPhysics, f: np.ndarray | None) -> float:
    """The largest λ of K x = λ M x by Lanczos (ARPACK) on the sparse matrices."""
    import scipy.sparse.linalg

    K = sparse_tangent_stiffness(model, f)
    values = scipy.sparse.linalg.eigsh(K, k=1, M=_sparse_mass(model), which='LA', tol=1e-10)[0]
    return float(values[-1])


def _eigenvalues(K: np.ndarray, M: np.ndarray, subset: list[int] | None) -> np.ndarray:
    """λ of K x = λ M x, ascending (indices `subset`, or all), as the eigenvalues of the
    symmetric L⁻¹ K L⁻ᵀ (M = L Lᵀ) with numpy: scipy's ``eigh`` would cost a run's start-up
    0.3 s for importing scipy.linalg (`ucm_dynamics.ahead_of_time`)."""
    lower = np.linalg.cholesky(M)
    half = np.linalg.solve(lower, K)  # L⁻¹ K
    reduced = np.linalg.solve(lower, half.T)  # L⁻¹ (L⁻¹ K)ᵀ = L⁻¹ K L⁻ᵀ (K symmetric)
    eigenvalues = np.linalg.eigvalsh(0.5 * (reduced + reduced.T))
    return eigenvalues if subset is None else eigenvalues[subset[0] : subset[1] + 1]


def frequencies(model: BeamPhysics, f: np.ndarray | None = None, count: int | None = None):
    """Angular frequencies ω [rad/s] of K_f x = ω² M_f x, ascending (all, or the lowest
    ``count``). Negative eigenvalues (a buckling state) come out as negative ω = −√|λ|."""
    K = tangent_stiffness(model, f)
    M = model.mass_solver.dense()
    subset = None if count is None else [0, min(count, K.shape[0]) - 1]
    eigenvalues = _eigenvalues(K, M, subset)
    return np.sign(eigenvalues) * np.sqrt(np.abs(eigenvalues))


def max_frequency(model: BeamPhysics, f: np.ndarray | None = None) -> float:
    """ω_max [rad/s] of the linearised beam at ``f`` (default: undeformed, cached)."""
    if f is None and model in _UNDEFORMED_CACHE:
        return _UNDEFORMED_CACHE[model]
    n = model.n_free
    if n > DENSE_EIGEN_LIMIT:
        top = _largest_sparse_eigenvalue(model, f)
    else:
        K = tangent_stiffness(model, f)
        top = _eigenvalues(K, model.mass_solver.dense(), [n - 1, n - 1])[0]
    omega = math.sqrt(top)
    if f is None:
        _UNDEFORMED_CACHE[model] = omega
    return omega


def stable_step(model: BeamPhysics, method: str = 'verlet', f: np.ndarray | None = None) -> float:
    """Largest stable fixed step [s] of ``method`` for the beam linearised at ``f``.

    ``'verlet'``/``'modified_verlet'``: 2/ω_max; ``'rk4'``: 2√2/ω_max.
    """
    if method not in STABILITY_FACTORS:
        raise ValueError(f'`method` must be one of {tuple(STABILITY_FACTORS)}, got {method!r}')
    return STABILITY_FACTORS[method] / max_frequency(model, f)


def check_time_step(
    model: BeamPhysics,
    dt: float,
    method: str = 'verlet',
    f: np.ndarray | None = None,
    action: str = 'raise',
) -> float:
    """Refuse (or warn about) a fixed step above the linear stability limit.

    Adaptive methods are not checked. Returns the limit [s] (inf when not applicable).

    Parameters
    ----------
    dt : float, [s]
    method : str
    f : ndarray, optional
        State for the linearisation (default undeformed). Controlled, stretched beams have
        a larger ω_max (spec §15): check at the deformed state there.
    action : str
        ``'raise'`` (ValueError) or ``'warn'`` (RuntimeWarning).
    """
    if action not in ('raise', 'warn'):
        raise ValueError(f"`action` must be 'raise' or 'warn', got {action!r}")
    if method not in STABILITY_FACTORS:
        return math.inf
    if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0):
        raise ValueError(f'`dt` must be a positive step [s], got {dt!r}')
    limit = stable_step(model, method, f)
    if dt > limit:
        message = (
            f'`dt` = {dt:.4g} s is above the {method} stability limit {limit:.4g} s '
            f'({STABILITY_FACTORS[method]:.4g}/omega_max) of this {model.params.n_elements}-'
            f'element beam; use dt <= {limit:.4g} s'
        )
        if action == 'raise':
            raise ValueError(message)
        warnings.warn(message, RuntimeWarning, stacklevel=2)
    return limit

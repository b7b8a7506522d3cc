"""The Udwadia-Kalaba fundamental equation: the control force that makes ``A q'' = b`` hold.

A plant ``M q'' = F + F_C`` with unconstrained acceleration ``a = M^-1 F`` and constraints in
second-order form ``A q'' = b`` (spec §1.2) gets the force (spec §1.3, eq. 2.6-2.7)::

    F_C = M^(1/2) (A M^(-1/2))^+ (b - A a)          (form 1, `uk_force`)
        = A^T (A M^-1 A^T)^+ (b - A a)              (form 2, `uk_force_gram`)

which satisfies the constraints exactly when they are consistent and minimises Gauss's
function ``F_C^T M^-1 F_C``. For a user cost ``F_C^T N F_C`` (spec §1.4)::

    F_C = N^(-1/2) (A M^-1 N^(-1/2))^+ (b - A a)    (`uk_force(..., N=N)`)

The Moore-Penrose inverse is taken by SVD with the numpy tolerance: singular values
``s <= rcond * s_max`` count as zero, ``rcond = max(m, n) * eps`` by default. Redundant rows
(rank r < m) are therefore harmless, and inconsistent rows give the least-squares
acceleration, with the remaining ``||A q'' - b||`` reported as ``UKResult.residual``.

Mass matrices come as a dense SPD array ``(n, n)``, a 1-D array of diagonal masses ``(n,)``,
a `MassMatrix` factorised once (symmetric square roots by ``eigh``) and reused across calls,
or a plant's `ucm_dynamics.system.MassOperator` (``System.mass(q)``). The diagonal path
never forms an ``n x n`` matrix.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ucm_dynamics.system import MassMatrix, MassOperator

__all__ = ['MassMatrix', 'UKResult', 'as_mass_matrix', 'pinv_solve', 'uk_force', 'uk_force_gram']

_EPS = np.finfo(float).eps


@dataclass(frozen=True)
class UKResult:
    """Output of the fundamental equation.

    Attributes
    ----------
    force : ndarray, shape (n,)
        Generalised control force ``F_C`` [N (or N m for angles)].
    acceleration : ndarray, shape (n,)
        Constrained acceleration ``q'' = a + M^-1 F_C`` [m/s^2].
    residual : float
        ``||A q'' - b||_2``: round-off when the constraints are consistent, the least-squares
        residual when they are not.
    rank : int
        Numerical rank of the pseudo-inverted matrix (``A M^(-1/2)``, ``A M^-1 N^(-1/2)`` or
        the Gram matrix), at most ``min(m, n)``.
    """

    force: np.ndarray
    acceleration: np.ndarray
    residual: float
    rank: int


def as_mass_matrix(M: np.ndarray | MassMatrix | None, n: int, *, name: str = 'M') -> MassMatrix:
    """Turn any accepted mass-matrix form into a `MassMatrix` of dimension `n`.

    Parameters
    ----------
    M : ndarray (n, n), ndarray (n,), MassMatrix or None
        Dense SPD matrix, diagonal masses, a factorised matrix, or None for the identity.
    n : int
        Required dimension.
    name : str
        Name of the argument, used in error messages.
    """
    if M is None:
        return MassMatrix.from_diagonal(np.ones(n), name=name)
    if isinstance(M, MassMatrix):
        mass = M
    else:
        M = np.asarray(M, dtype=float)
        if M.ndim == 1:
            mass = MassMatrix.from_diagonal(M, name=name)
        elif M.ndim == 2:
            mass = MassMatrix.from_dense(M, name=name)
        else:
            raise ValueError(
                f'`{name}` must be an (n, n) SPD matrix, (n,) diagonal masses or a MassMatrix, '
                f'got shape {M.shape}'
            )
    if mass.n != n:
        raise ValueError(f'`{name}` has dimension {mass.n}, the constraints have n = {n} columns')
    return mass


def pinv_solve(B: np.ndarray, y: np.ndarray, rcond: float | None = None) -> tuple[np.ndarray, int]:
    """Minimum-norm least-squares solution ``x = B^+ y`` by SVD, with the numerical rank.

    Parameters
    ----------
    B : ndarray, shape (m, n)
    y : ndarray, shape (m,)
    rcond : float or None
        Relative cut-off: singular values ``s <= rcond * s_max`` are treated as zero. None
        means ``max(m, n) * eps``, as ``numpy.linalg.pinv`` and ``matrix_rank``.

    Returns
    -------
    x : ndarray, shape (n,)
    rank : int
    """
    m, n = B.shape
    if m == 0 or n == 0:
        return np.zeros(n), 0
    U, s, Vt = np.linalg.svd(B, full_matrices=False)
    if rcond is None:
        rcond = max(m, n) * _EPS
    rank = int(np.count_nonzero(s > rcond * s[0])) if s[0] > 0.0 else 0
    coefficients = (U[:, :rank].T @ y) / s[:rank]
    return Vt[:rank].T @ coefficients, rank


def _check_inputs(A, b, a, F, rcond):
    """Validate the shapes and finiteness of A, b, a/F and rcond; return float arrays."""
    A = np.asarray(A, dtype=float)
    if A.ndim != 2:
        raise ValueError(f'`A` must be a 2-D array (m, n), got shape {A.shape}')
    m, n = A.shape
    b = np.asarray(b, dtype=float)
    if b.shape != (m,):
        raise ValueError(f'`b` must have shape ({m},) to match `A`, got {b.shape}')
    if (a is None) == (F is None):
        raise ValueError('give exactly one of `a` (unconstrained acceleration) and `F` (force)')
    vector, label = (a, 'a') if a is not None else (F, 'F')
    vector = np.asarray(vector, dtype=float)
    if vector.shape != (n,):
        raise ValueError(f'`{label}` must have shape ({n},) to match `A`, got {vector.shape}')
    for value, label_ in ((A, 'A'), (b, 'b'), (vector, label)):
        if not np.all(np.isfinite(value)):
            raise ValueError(f'`{label_}` must be finite')
    if rcond is not None and not (np.isfinite(rcond) and 0.0 <= rcond < 1.0):
        raise ValueError(f'`rcond` must be None or a float in [0, 1), got {rcond!r}')
    if a is not None:
        return A, b, vector, None
    return A, b, None, vector


def _prepare(A, b, a, M, F, rcond, check):
    """Common front end: validated arrays, the factorised M and the acceleration a."""
    if check:
        A, b, a, F = _check_inputs(A, b, a, F, rcond)
    mass = M if _is_operator(M) else as_mass_matrix(M, A.shape[1])
    if check and mass.n != A.shape[1]:
        raise ValueError(f'`M` has dimension {mass.n}, `A` has n = {A.shape[1]} columns')
    if a is None:
        a = mass.solve(F)
    return A, b, a, mass


def _is_operator(M) -> bool:
    """A factorised mass (`MassMatrix` or a plant's `MassOperator`), not an array."""
    return isinstance(M, MassMatrix | MassOperator)


def _result(A, b, a, mass, force, rank) -> UKResult:
    acceleration = a + mass.solve(force)
    residual = float(np.linalg.norm(A @ acceleration - b)) if A.shape[0] else 0.0
    return UKResult(force=force, acceleration=acceleration, residual=residual, rank=rank)


def uk_force(
    A: np.ndarray,
    b: np.ndarray,
    a: np.ndarray | None = None,
    M: np.ndarray | MassMatrix | None = None,
    *,
    F: np.ndarray | None = None,
    N: np.ndarray | MassMatrix | None = None,
    rcond: float | None = None,
    check: bool = True,
) -> UKResult:
    """Control force of the fundamental equation (spec §1.3 form 1, §1.4 weighted form).

    ::

        F_C = M^(1/2) (A M^(-1/2))^+ (b - A a)              (N not given: Gauss, J = F^T M^-1 F)
        F_C = N^(-1/2) (A M^-1 N^(-1/2))^+ (b - A a)        (N given: J = F^T N F)
        q'' = a + M^-1 F_C

    Among all forces for which ``q''`` minimises ``||A q'' - b||`` (so satisfies ``A q'' = b``
    when that is possible), ``F_C`` minimises ``J``.

    Parameters
    ----------
    A : ndarray, shape (m, n)
        Constraint matrix of ``A q'' = b``; may be rank-deficient; m = 0 gives zero force.
    b : ndarray, shape (m,)
        Right-hand side.
    a : ndarray, shape (n,), optional
        Unconstrained acceleration ``M^-1 F`` [m/s^2]. Give `a` or `F`, not both.
    M : ndarray (n, n) SPD, ndarray (n,) of masses, MassMatrix, MassOperator, or None
        Mass matrix [kg]; None is the identity. Pass a `MassMatrix` or a plant's
        `MassOperator` to factorise once.
    F : ndarray, shape (n,), optional, keyword only
        Applied force [N]; then ``a = M^-1 F``.
    N : ndarray (n, n) SPD, ndarray (n,), MassMatrix, or None, keyword only
        Weight of the control cost ``F_C^T N F_C``; None uses Gauss's ``N = M^-1``.
    rcond : float or None, keyword only
        SVD cut-off relative to the largest singular value; None is ``max(m, n) * eps``.
    check : bool, keyword only
        Validate shapes and finiteness (default). ``False`` is the inner-loop fast path: the
        caller guarantees float arrays of the right shapes (and a `MassMatrix` for speed).

    Returns
    -------
    UKResult
        ``force``, ``acceleration``, ``residual = ||A q'' - b||`` and ``rank``.

    Raises
    ------
    ValueError
        On a bad shape, a non-finite entry, a non-SPD `M` or `N`, or a bad `rcond`.
    """
    A, b, a, mass = _prepare(A, b, a, M, F, rcond, check)
    if isinstance(mass, MassOperator):  # form 1 needs M^(1/2)
        mass = mass.factorised
    y = b - A @ a
    if N is None:
        g, rank = pinv_solve(mass.times_inv_sqrt(A), y, rcond)
        force = mass.sqrt_matvec(g)
    else:
        weight = N if isinstance(N, MassMatrix) else as_mass_matrix(N, A.shape[1], name='N')
        if check and weight.n != A.shape[1]:
            raise ValueError(f'`N` has dimension {weight.n}, `A` has n = {A.shape[1]} columns')
        g, rank = pinv_solve(weight.times_inv_sqrt(mass.times_inv(A)), y, rcond)
        force = weight.inv_sqrt_matvec(g)
    return _result(A, b, a, mass, force, rank)


def uk_force_gram(
    A: np.ndarray,
    b: np.ndarray,
    a: np.ndarray | None = None,
    M: np.ndarray | MassOperator | None = None,
    *,
    F: np.ndarray | None = None,
    rcond: float | None = None,
    check: bool = True,
) -> UKResult:
    """Control force by form 2 of the fundamental equation (spec §1.3).

    ::

        F_C = A^T (A M^-1 A^T)^+ (b - A a)

    Equal to `uk_force` in exact arithmetic for every SPD ``M``. The Gram matrix squares the
    condition number, so directions with ``s / s_max`` below about ``sqrt(m eps)`` ~ 1e-8 are
    lost; use it as an independent cross-check or when ``m << n``.

    Parameters
    ----------
    A, b, a, M, F, check
        As in `uk_force`.
    rcond : float or None
        Cut-off on the eigenvalues of the Gram matrix relative to the largest; None is
        ``m * eps``.

    Returns
    -------
    UKResult
        ``rank`` is the numerical rank of ``A M^-1 A^T``.
    """
    A, b, a, mass = _prepare(A, b, a, M, F, rcond, check)
    m = A.shape[0]
    if m == 0:
        return _result(A, b, a, mass, np.zeros(A.shape[1]), 0)
    gram = A @ mass.solve(A.T)  # A M^-1 A^T through the operator (M symmetric)
    w, V = np.linalg.eigh(0.5 * (gram + gram.T))
    if rcond is None:
        rcond = m * _EPS
    keep = w > rcond * w[-1] if w[-1] > 0.0 else np.zeros(m, dtype=bool)
    multipliers = V[:, keep] @ ((V[:, keep].T @ (b - A @ a)) / w[keep])
    return _result(A, b, a, mass, A.T @ multipliers, int(np.count_nonzero(keep)))

"""The physics of a plant as one object: a `System` ``M(q) q'' = F(t, q, v) + u``.

Every generic layer (the solvers, the built-in laws, Lyapunov, the plant node) reaches a
plant's physics through this interface and nothing else:

- its coordinates: ``names`` (as in ``/<plant>/state``) and their number ``n``;
- its mass operator ``mass(q) -> MassOperator`` (diagonal, dense or banded; it may depend
  on the configuration q);
- the applied force ``applied_force(t, q, v) -> F``: every generalised force but the
  control u (units of the coordinates: N, N m, or acceleration units where M = I);
- its energies ``energies(q, v) -> {label: J}`` with ``'total'``, and ``energy(q, v)``;
- the acceleration ``accel(t, q, v, u=None) = M(q)^-1 (F + u)``.

A plant may have more, for the fast solvers; each capability is an attribute of this
class with a default that says "none" (so generic code asks ``system.x is None`` or calls a
method that returns None, never probes with ``getattr``):

- ``held_stepper(config)``: a compiled sample-and-hold interval (`HeldStepper`);
- ``continuous_run(law, q0, v0, duration, config, record_period)``: a compiled
  continuous closed-loop run as `Segment` s;
- ``implicit_system()``: the banded mass and tangent the implicit solver needs
  (`ucm_dynamics.generalized_alpha.ImplicitSystem`);
- ``run_check(config, record_period, control_period)``: a fresh check of the states of one
  run (a recorded sample, a tick) that raises a one-line error when the run has gone bad;
- ``compiled_accel(q0)``: the uncontrolled right-hand side ``(v, a)`` as a numba function
  (`CompiledAccel`), for closed loops compiled elsewhere (a written objective's,
  `ucm_dynamics.objectives.compiled`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
import functools
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from ucm_dynamics.integrator_config import IntegratorConfig

_EPS = np.finfo(float).eps

__all__ = [
    'KINDS',
    'CompiledAccel',
    'HeldStepper',
    'MassMatrix',
    'MassOperator',
    'Segment',
    'System',
]

KINDS = ('diagonal', 'dense', 'banded')

#: ``held(u, t0, t1, q, v) -> (q1, v1, nfev)``: one compiled sample-and-hold interval with
#: the force u held; its ``prepare()`` loads or compiles the kernel
HeldStepper = Callable[..., tuple[np.ndarray, np.ndarray, int]]


@dataclass(frozen=True)
class CompiledAccel:
    """A plant's uncontrolled motion ``y' = (v, a)``, ``a = M^-1 F(t, q, v)``, as numba code.

    Attributes
    ----------
    name : str
        The plant (an identifier; part of the names of compiled kernels).
    rhs : numba dispatcher ``rhs(params, t, y, dydt)``
        Writes ``(v, a)`` into ``dydt`` (2n,) from the state ``y = (q, v)``.
    guard : numba dispatcher ``guard(params, t, y) -> int``
        ``>= 0`` refuses an accepted state (`compiled_dop853`), ``-1`` accepts it.
    params : tuple
        What `rhs` and `guard` read.
    sources : tuple of str
        The files that define `rhs` and `guard` (their content keys numba's cache).
    refused : callable ``(code, t, y) -> Exception``
        The plant's one-line error for a state `guard` refused.
    """

    name: str
    rhs: Callable
    guard: Callable
    params: tuple
    sources: tuple[str, ...]
    refused: Callable[[int, float, np.ndarray], Exception]


@dataclass(frozen=True)
class Segment:
    """States at instants: a part of a run as a solver hands it out.

    Attributes
    ----------
    t : ndarray, shape (k,)
        The instants [s] (k may be 0: a part of a run that reached none).
    q, v : ndarray, shape (k, n)
        Coordinates and velocities at ``t`` (may be views of a solver's buffer, valid
        until its next segment).
    t_now : float
        Time the solver has reached [s] (>= t[-1]).
    step : float
        Size of its last step [s] (0: none yet, or not an adaptive solver).
    nfev : int
        Evaluations of the right-hand side (or force) so far.
    nsteps : int
        Steps taken so far (0 where the solver does not count them).
    stats : object, optional
        The solver's work so far (e.g. `generalized_alpha.NewtonStats`), with a one-line
        ``summary()``.
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    t_now: float = 0.0
    step: float = 0.0
    nfev: int = 0
    nsteps: int = 0
    stats: Any = None

    @property
    def note(self) -> str:
        """One line on the solver's work so far ('' if it has none to say)."""
        return '' if self.stats is None else self.stats.summary()


@dataclass(frozen=True, eq=False)
class MassOperator:
    """A symmetric positive definite mass matrix M [kg, kg m, kg m²] as an operator.

    Build with `diagonal`, `dense` or `banded`. ``apply(a) = M a``, ``solve(f) = M^-1 f``
    (f of shape (n,) or (n, k)), ``matrix()`` the dense (n, n) array; a banded operator
    also keeps its upper band storage ``band`` (``band[kd + i - j, j] = M[i, j]``).

    Attributes
    ----------
    kind : {'diagonal', 'dense', 'banded'}
    n : int
        Dimension.
    values : ndarray
        The diagonal (n,), the dense matrix (n, n) or the upper band (kd + 1, n).
    """

    kind: str
    n: int
    values: np.ndarray
    _apply: Callable[[np.ndarray], np.ndarray] | None = None
    _solve: Callable[[np.ndarray], np.ndarray] | None = None
    _matrix: Callable[[], np.ndarray] | None = None

    @classmethod
    def diagonal(cls, m: np.ndarray) -> MassOperator:
        """``diag(m)``: every ``m_i`` finite and > 0 (one-line ValueError naming `masses`)."""
        m = np.array(m, dtype=float)
        if m.ndim != 1 or not np.all(np.isfinite(m) & (m > 0.0)):
            raise ValueError('`masses` must be a 1-D array of finite masses > 0')
        m.setflags(write=False)
        return cls('diagonal', m.size, m)

    @classmethod
    def identity(cls, n: int) -> MassOperator:
        """M = I (equations already divided by their inertia)."""
        return cls.diagonal(np.ones(n))

    @classmethod
    def dense(cls, M: np.ndarray) -> MassOperator:
        """A dense SPD matrix (n, n), factorised on the first solve."""
        M = np.array(M, dtype=float)
        if M.ndim != 2 or M.shape[0] != M.shape[1] or not np.all(np.isfinite(M)):
            raise ValueError(f'`M` must be a finite square matrix (n, n); got shape {M.shape}')
        M.setflags(write=False)
        return cls('dense', M.shape[0], M)

    @classmethod
    def banded(
        cls,
        band: np.ndarray,
        *,
        apply: Callable[[np.ndarray], np.ndarray] | None = None,
        solve: Callable[[np.ndarray], np.ndarray] | None = None,
        matrix: Callable[[], np.ndarray] | None = None,
    ) -> MassOperator:
        """An SPD matrix in upper band storage (kd + 1, n). A plant with a faster product,
        solve or dense form of its own (a Kronecker structure, a factor kept) gives them;
        otherwise they come from the band."""
        band = np.asarray(band, dtype=float)
        if band.ndim != 2 or not np.all(np.isfinite(band)):
            raise ValueError(f'`band` must be a finite (kd + 1, n) array; got {band.shape}')
        return cls('banded', band.shape[1], band, apply, solve, matrix)

    @property
    def bandwidth(self) -> int:
        """Half-bandwidth kd (0 for a diagonal, n - 1 for a dense matrix)."""
        if self.kind == 'diagonal':
            return 0
        if self.kind == 'dense':
            return max(self.n - 1, 0)
        return self.values.shape[0] - 1

    @property
    def band(self) -> np.ndarray | None:
        """The upper band storage of a banded operator (None for the other kinds)."""
        return self.values if self.kind == 'banded' else None

    def apply(self, a: np.ndarray) -> np.ndarray:
        """``M a`` for ``a`` of shape (n,) or (n, k)."""
        if self._apply is not None:
            return self._apply(a)
        if self.kind == 'diagonal':
            return self.values * a if np.ndim(a) == 1 else self.values[:, None] * a
        return self.matrix() @ a

    def solve(self, f: np.ndarray) -> np.ndarray:
        """``M^-1 f`` for ``f`` of shape (n,) or (n, k)."""
        if self._solve is not None:
            return self._solve(f)
        if self.kind == 'diagonal':
            return f / self.values if np.ndim(f) == 1 else f / self.values[:, None]
        return self._inverse @ f

    def matrix(self) -> np.ndarray:
        """M as a dense (n, n) array."""
        if self._matrix is not None:
            return self._matrix()
        if self.kind == 'diagonal':
            return np.diag(self.values)
        if self.kind == 'dense':
            return self.values.copy()
        kd, n = self.bandwidth, self.n
        M = np.zeros((n, n))
        for j in range(n):
            for i in range(max(0, j - kd), j + 1):
                M[i, j] = M[j, i] = self.values[kd + i - j, j]
        return M

    @functools.cached_property
    def _inverse(self) -> np.ndarray:
        return np.linalg.inv(self.matrix())

    @functools.cached_property
    def factorised(self) -> MassMatrix:
        """The same M with its symmetric square roots (`MassMatrix`), for the fundamental
        equation's form 1."""
        if self.kind == 'diagonal':
            return MassMatrix.from_diagonal(self.values)
        return MassMatrix.from_dense(self.matrix())


@dataclass(frozen=True, eq=False)
class MassMatrix:
    """A symmetric positive definite matrix with its square roots, factorised once.

    Dense matrices are factorised by the symmetric eigen-decomposition ``M = V diag(w) V^T``
    (``numpy.linalg.eigh``), which gives the symmetric roots ``M^(+-1/2) = V diag(w^(+-1/2))
    V^T`` used literally in spec eq. 2.7. A Cholesky factor ``L`` would give the same force
    (``F_C = L (A L^-T)^+ (b - A a)``), but the symmetric root is the one the spec writes.
    Diagonal matrices keep only the vectors ``m``, ``m^(1/2)``, ``m^(-1/2)``, ``1/m``.

    The same class serves for the cost weight ``N`` of the fundamental equation's weighted
    form (`ucm_dynamics.fundamental`).

    Build it with `from_dense` or `from_diagonal`; do not call the constructor directly.

    Attributes
    ----------
    n : int
        Dimension.
    diagonal : ndarray, shape (n,) or None
        The diagonal entries [kg] when the matrix is diagonal, otherwise None.
    """

    n: int
    diagonal: np.ndarray | None
    _dense: np.ndarray | None
    _sqrt: np.ndarray
    _inv_sqrt: np.ndarray
    _inv: np.ndarray

    @classmethod
    def from_dense(cls, M: np.ndarray, *, name: str = 'M') -> MassMatrix:
        """Factorise a dense symmetric positive definite matrix.

        Parameters
        ----------
        M : ndarray, shape (n, n)
            Symmetric (to relative 1e-10) positive definite, every entry finite.
        name : str
            Name of the argument, used in error messages.

        Raises
        ------
        ValueError
            If `M` is not square, not finite, not symmetric or not positive definite.
        """
        M = np.asarray(M, dtype=float)
        if M.ndim != 2 or M.shape[0] != M.shape[1]:
            raise ValueError(f'`{name}` must be a square matrix (n, n), got shape {M.shape}')
        if not np.all(np.isfinite(M)):
            raise ValueError(f'`{name}` must be finite')
        scale = np.max(np.abs(M), initial=0.0)
        if np.max(np.abs(M - M.T), initial=0.0) > 1e-10 * scale:
            raise ValueError(f'`{name}` must be symmetric')
        M = 0.5 * (M + M.T)
        w, V = np.linalg.eigh(M)
        n = M.shape[0]
        if n and not w[0] > max(n, 1) * _EPS * w[-1]:
            raise ValueError(
                f'`{name}` must be positive definite (smallest eigenvalue {w[0]:.3g}, '
                f'largest {w[-1]:.3g})'
            )
        root = np.sqrt(w)
        return cls(
            n=n,
            diagonal=None,
            _dense=M,
            _sqrt=(V * root) @ V.T,
            _inv_sqrt=(V / root) @ V.T,
            _inv=(V / w) @ V.T,
        )

    @classmethod
    def from_diagonal(cls, m: np.ndarray, *, name: str = 'M') -> MassMatrix:
        """Store a diagonal matrix ``diag(m)`` without forming an ``n x n`` array.

        Parameters
        ----------
        m : ndarray, shape (n,)
            Diagonal entries, each finite and > 0 [kg].
        name : str
            Name of the argument, used in error messages.

        Raises
        ------
        ValueError
            If `m` is not 1-D, not finite or has an entry <= 0.
        """
        m = np.array(m, dtype=float)
        if m.ndim != 1:
            raise ValueError(f'`{name}` diagonal masses must be 1-D (n,), got shape {m.shape}')
        if not np.all(np.isfinite(m)) or not np.all(m > 0.0):
            raise ValueError(f'`{name}` diagonal masses must be finite and > 0')
        m.setflags(write=False)
        root = np.sqrt(m)
        return cls(
            n=m.size, diagonal=m, _dense=None, _sqrt=root, _inv_sqrt=1.0 / root, _inv=1.0 / m
        )

    @classmethod
    def identity(cls, n: int) -> MassMatrix:
        """The identity (the gyros' master-slave system, spec §3.3: M = I)."""
        return cls.from_diagonal(np.ones(n), name='M')

    @property
    def is_diagonal(self) -> bool:
        """True when only the diagonal is stored."""
        return self.diagonal is not None

    def to_dense(self) -> np.ndarray:
        """The matrix as a dense ``(n, n)`` array (for tests and small systems)."""
        return np.diag(self.diagonal) if self.is_diagonal else self._dense.copy()

    def matvec(self, x: np.ndarray) -> np.ndarray:
        """``M x`` for ``x`` of shape (n,)."""
        return self.diagonal * x if self.is_diagonal else self._dense @ x

    def solve(self, x: np.ndarray) -> np.ndarray:
        """``M^-1 x`` for ``x`` of shape (n,) or (n, k)."""
        if not self.is_diagonal:
            return self._inv @ x
        return self._inv * x if np.ndim(x) == 1 else self._inv[:, None] * x

    def sqrt_matvec(self, x: np.ndarray) -> np.ndarray:
        """``M^(1/2) x`` for ``x`` of shape (n,)."""
        return self._sqrt * x if self.is_diagonal else self._sqrt @ x

    def inv_sqrt_matvec(self, x: np.ndarray) -> np.ndarray:
        """``M^(-1/2) x`` for ``x`` of shape (n,)."""
        return self._inv_sqrt * x if self.is_diagonal else self._inv_sqrt @ x

    def times_inv_sqrt(self, A: np.ndarray) -> np.ndarray:
        """``A M^(-1/2)`` for ``A`` of shape (m, n)."""
        return A * self._inv_sqrt if self.is_diagonal else A @ self._inv_sqrt

    def times_inv(self, A: np.ndarray) -> np.ndarray:
        """``A M^-1`` for ``A`` of shape (m, n)."""
        return A * self._inv if self.is_diagonal else A @ self._inv


class System:
    """A plant's physics ``M(q) q'' = F(t, q, v) + u`` (module docstring).

    A plant subclasses it and gives ``names``, `mass`, `applied_force` and `energies`;
    `accel` and `energy` follow (a plant may give faster ones with the same numbers). The
    capabilities default to None: a plant overrides those it has.
    """

    #: coordinate names, as in ``/<plant>/state``
    names: tuple[str, ...] = ()

    @property
    def n(self) -> int:
        """Number of generalised coordinates."""
        return len(self.names)

    def mass(self, q: np.ndarray) -> MassOperator:
        """The mass operator M(q)."""
        raise NotImplementedError(f'{type(self).__name__} gives no mass operator')

    def applied_force(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """F(t, q, v): every generalised force except the control u."""
        raise NotImplementedError(f'{type(self).__name__} gives no applied force')

    def energies(self, q: np.ndarray, v: np.ndarray) -> dict[str, float]:
        """Named energies [J], ``'total'`` among them."""
        raise NotImplementedError(f'{type(self).__name__} gives no energies')

    def energy(self, q: np.ndarray, v: np.ndarray) -> float:
        """The total energy [J]."""
        return self.energies(q, v)['total']

    def accel(
        self, t: float, q: np.ndarray, v: np.ndarray, u: np.ndarray | None = None
    ) -> np.ndarray:
        """``q'' = M(q)^-1 (F(t, q, v) + u)``; ``u`` the generalised control (None: 0)."""
        force = self.applied_force(t, q, v)
        if u is not None:
            force = force + u
        return self.mass(q).solve(force)

    # --- capabilities (None: the plant has none) ------------------------------------------

    def held_stepper(self, config: IntegratorConfig) -> HeldStepper | None:
        """The compiled sample-and-hold interval under ``config`` (asked for DOP853 only),
        or None (the generic solver runs)."""
        return None

    def continuous_run(
        self,
        law: Any,
        q0: np.ndarray,
        v0: np.ndarray,
        duration: float,
        config: IntegratorConfig,
        record_period: float,
    ) -> Iterator[Segment] | None:
        """A compiled continuous run of the closed loop ``u = law(t, q, v)`` from t = 0 at
        the record instants, as segments handed out as it goes; None when it does not cover
        this law or integrator (the generic solver runs)."""
        return None

    def implicit_system(self) -> Any | None:
        """The `generalized_alpha.ImplicitSystem` of this plant (banded M and tangent), or
        None (the implicit method is refused)."""
        return None

    def run_check(
        self,
        config: IntegratorConfig,
        record_period: float | None,
        control_period: float | None,
    ) -> Callable[[float, np.ndarray, np.ndarray], None] | None:
        """A fresh ``check(t, q, v)`` for one run, called at every recorded sample and
        every tick; it raises a one-line error when the run has gone bad. None: no check."""
        return None

    def compiled_accel(self, q0: np.ndarray) -> CompiledAccel | None:
        """The uncontrolled right-hand side as numba code for a run from ``q0`` (its guard
        that of ``q0``), or None (closed loops around this plant run in Python)."""
        return None

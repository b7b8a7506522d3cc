"""Generalized-alpha time integration of M q̈ = Q(t, q, v) + u with Newton on a banded system.

The method of Chung & Hulbert (1993) in the form of Arnold & Brüls (2007): equilibrium is
imposed at the new time, and an acceleration-like variable ``a`` carries the α-weighting,

    M q̈_{n+1} = Q(t_{n+1}, q_{n+1}, v_{n+1}) + u_{n+1}
    q_{n+1} = q_n + h v_n + h² (½ − β) a_n + h² β a_{n+1}
    v_{n+1} = v_n + h (1 − γ) a_n + h γ a_{n+1}
    (1 − α_m) a_{n+1} + α_m a_n = (1 − α_f) q̈_{n+1} + α_f q̈_n,        a_0 = q̈_0

with, for the spectral radius ρ∞ ∈ [0, 1] at infinite frequency,

    α_m = (2ρ∞ − 1)/(ρ∞ + 1),  α_f = ρ∞/(ρ∞ + 1),  γ = ½ − α_m + α_f,  β = ¼ (1 − α_m + α_f)².

It is second order in q and v for any ρ∞ (γ = ½ − α_m + α_f), unconditionally stable for
linear systems, and damps frequencies with ω h ≫ 1 by the factor ρ∞ per step while keeping
the resolved ones (its numerical damping vanishes as ωh → 0). ρ∞ = 1 gives α_m = α_f = ½,
γ = ½, β = ¼ and a ≡ q̈: the trapezoidal rule (Newmark's average acceleration), which
conserves the energy of a linear system exactly; ρ∞ = 0 annihilates the highest
frequencies in one step. Because the equation holds at t_{n+1}, a control law
u = law(t, q, v) is evaluated at the new state inside the residual (continuous control),
and a held force u (sample-and-hold) is just a constant.

Newton. The unknown is q̈_{n+1}; with the increments Δq of q_{n+1} (so Δv = γ' Δq and
Δq̈ = β' Δq, β' = (1 − α_m)/(h² β (1 − α_f)), γ' = γ/(h β)) the iteration matrix is

    S = β' M + K − ∂u/∂q − γ' ∂u/∂v,      K = −∂Q/∂q (the tangent stiffness).

M and K are symmetric and banded: S is factorised by a compiled banded Cholesky
(`ucm_dynamics.band_kernels.factorise_band`, LAPACK's ``dpbtf2`` column by column) and the
factor is kept across steps (a modified Newton iteration). A step starts from the
predictor q̈_{n+1} = q̈_n and is accepted when its last correction satisfies
‖Δq‖∞ <= newton_tol (units of q: m for positions, 1 for the beam's gradients): at least
two corrections per step, the second one showing that the first converged. The factor is
renewed (K at the current iterate):

- within a step, when a correction does not shrink or an old factor needs more than
  `SLOW_ITERATIONS` corrections (at most `MAX_STEP_REFRESHES` times, then `NewtonError`,
  one line with t, the step, dt, the correction, the residual and the advice);
- before a step, once the corrections beyond two per step since the last refresh reach the
  system's ``refresh_cost`` (the cost of a refresh in corrections, default `WASTE_BUDGET`):
  when the contraction of an old factor worsens steadily with its age, refreshing once the
  accumulated extra work equals the cost of a refresh minimises the total;
- when h changes (S refactorised from the stored K).

Why not the estimated stopping rule of the simplified Newton iteration (Hairer & Wanner,
Solving ODEs II, §IV.8, as in RADAU5), which accepts when η_k ‖Δ_k‖ <= κ·tol with
θ_k = ‖Δ_k‖/‖Δ_{k−1}‖, η_k = θ_k/(1 − θ_k), so a well-contracting factor accepts after one
correction: on the beam a single correction leaves a Newton error of the order of the
tolerance at every step, and these errors accumulate over the steps; and θ from the first
two corrections underestimates the rate of what remains (Δ₁ is mostly the predictor's
error, which the factor removes at once, Δ₂ the part an old factor gets wrong, the turning
volumetric stiffness, which contracts slowly), so factors age until they stall.
‖Δ₂‖ <= newton_tol bounds that slow part directly. The measurements: docs/beam.md, "The
estimated stopping rule of simplified Newton".

Why an old factor degrades fast on the beam: its error is the stiff volumetric stiffness
(κ = 1e9 Pa) turning with the cross-sections; in the soft directions, where β'M dominates S,
it is amplified by about (ω_max h)²/4, so a rotation of 1e-3 rad since the refresh already
gives a contraction factor of order one at h = 5e-5 s. A system with a split tangent
(``tangent_part_banded``) therefore refreshes only its stiff part at every refresh (cheap)
and the rest every `SOFT_REFRESH_EVERY`-th time.

Control. The law's own Jacobian is ignored in S unless the caller supplies a low-rank
linearisation ∂u/∂q ≈ U V_qᵀ, ∂u/∂v ≈ U V_vᵀ (U, V of a few columns, e.g. u = Aᵀλ of a
constraint-based control), which enters through the Woodbury identity with the same banded
factor. Either way the converged residual contains the law at the new state: the Jacobian
only decides how fast Newton converges, never the answer. A system's ``compiled_force`` is
called directly in the corrections (one compiled call per residual).

Compiled steps. A system may also offer ``compiled_steps``: its own numba loop doing
`GeneralizedAlpha.step` for a held force (or none) with the same arithmetic in the same
order, so that `GeneralizedAlpha.advance` runs many steps in one call (for the beam,
``ucm_dynamics.beam.implicit_numba``, which removes the per-step Python). It must
give the bits, the statistics and the errors of the Python step, which stays the
reference and runs every case the loop does not cover (a law, ``compiled=False``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
import functools
import math

import numpy as np

from ucm_dynamics import band_storage
from ucm_dynamics.integrator_config import (
    DEFAULT_NEWTON_TOL,
    DEFAULT_RHO_INF,
    MAX_ITERATIONS,
    validate_max_iterations,
    validate_newton_tol,
    validate_rho_inf,
)
from ucm_dynamics.system import MassOperator

Law = Callable[[float, np.ndarray, np.ndarray], np.ndarray]
#: ``(t, q, v, Q) -> u``: a law given the force Q(t, q, v) the integrator just evaluated
ForceLaw = Callable[[float, np.ndarray, np.ndarray, np.ndarray], np.ndarray]
#: ``(t, q, v, K) -> (U, Vq, Vv)`` with ∂u/∂q ≈ U Vqᵀ and ∂u/∂v ≈ U Vvᵀ, each (n, m);
#: ``K`` is the plant's tangent K = −∂Q/∂q (upper band) the integrator just refreshed
Linearisation = Callable[
    [float, np.ndarray, np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]
]

SLOW_ITERATIONS = 6
WASTE_BUDGET = 20
SOFT_REFRESH_EVERY = 10
MAX_STEP_REFRESHES = 3
#: corrections a fresh factor needs (about: it converges quadratically from a close iterate)
FRESH_ITERATIONS = 2
#: a factor at most this many steps old that needs a refresh at the iterate means a motion
#: too fast for factors of the last state; then that many steps refresh at their iterate:
YOUNG_STEPS = 2
EAGER_STEPS = 20
#: outcomes of a run of corrections with one factor
FAILED, CONVERGED, SLOW = 0, 1, 2
#: status of a system's ``compiled_steps`` (0: done)
COMPILED_NEWTON_FAILED, COMPILED_NOT_POSITIVE_DEFINITE = 1, 2
_NO_FORCE = np.zeros(0)
_EMPTY_NM = np.zeros((0, 0))


class ImplicitSystem:
    """What the implicit integrator needs from a model M q̈ = Q(t, q, v) + u (a base class:
    a system subclasses it and gives the methods below).

    M must be constant, symmetric positive definite and share the band of K. The
    capabilities have defaults that a system overrides when it has them:

    - ``refresh_cost``: cost of a tangent refresh in Newton corrections;
    - ``compiled_force``: ``(fn, args)`` with a numba function ``fn(q, *args)`` = Q(t, q, v)
      for a time- and velocity-independent Q, called in place of ``force`` in the
      corrections (None: ``force``);
    - ``compiled_steps``: ``(fn, args)``, a numba loop of whole steps (see
      `GeneralizedAlpha.advance`; None: the Python step);
    - ``tangent_part_banded(t, q, v, part)``: K split as K_stiff (``part='stiff'``) +
      K_soft (``'soft'``), each in the band of `mass` (the part that an old factor
      gets wrong first and the rest; for the beam the volumetric penalty, whose rotation
      with the cross-sections is amplified by (ω_max h)² in the iteration): then the
      integrator refreshes K_stiff at every refresh and K_soft at every
      ``soft_refresh_every``-th one (None: the whole K by `tangent_banded`).
    """

    #: half-bandwidth kd of M and K (upper band storage has kd + 1 rows)
    bandwidth: int
    #: M as a banded `ucm_dynamics.system.MassOperator` with the band of K (``mass.band``,
    #: ``mass.solve``)
    mass: MassOperator
    refresh_cost: float = WASTE_BUDGET
    soft_refresh_every: int = SOFT_REFRESH_EVERY
    compiled_force: tuple | None = None
    compiled_steps: tuple | None = None
    tangent_part_banded: Callable[..., np.ndarray] | None = None

    def force(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Q(t, q, v): every generalised force except the control u."""
        raise NotImplementedError

    def tangent_banded(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """K = −∂Q/∂q (symmetric) in the band storage of `mass` (``mass.band``)."""
        raise NotImplementedError


class NewtonError(RuntimeError, ArithmeticError):
    """Newton's iteration of an implicit step did not converge (one-line message).

    An `ArithmeticError` like the plants' instability errors, so that ``ucm run`` stops
    with its one-line message and keeps the recording."""


def _not_positive_definite(t: float, h: float, info: int) -> None:
    raise NewtonError(
        f"generalized-alpha: the iteration matrix beta' M + K is not positive "
        f'definite at t = {t:.6g} s (dt = {h:.3g} s, Cholesky pivot {info} not positive); '
        f'use a smaller dt'
    )


@dataclass(frozen=True)
class AlphaCoefficients:
    """Chung–Hulbert coefficients of one ρ∞ (module docstring)."""

    rho_inf: float
    alpha_m: float
    alpha_f: float
    gamma: float
    beta: float

    @classmethod
    def from_rho_inf(cls, rho_inf: float) -> AlphaCoefficients:
        validate_rho_inf(rho_inf)
        rho = float(rho_inf)
        alpha_m = (2.0 * rho - 1.0) / (rho + 1.0)
        alpha_f = rho / (rho + 1.0)
        gamma = 0.5 - alpha_m + alpha_f
        beta = 0.25 * (1.0 - alpha_m + alpha_f) ** 2
        return cls(rho, alpha_m, alpha_f, gamma, beta)


@dataclass(frozen=True)
class NewtonStats:
    """Work of an implicit integration.

    Attributes
    ----------
    steps : int
        Time steps taken.
    iterations : int
        Newton corrections over all steps (each one residual = one force evaluation).
    max_iterations : int
        Most corrections one step needed.
    forced_refreshes : int
        Refreshes within a step (an old factor converging too slowly or not at all).
    refreshes : int
        Tangent refreshes (of K, or of K_stiff for a split tangent; with the law's
        linearisation when given).
    factorizations : int
        Banded Cholesky factorisations of S.
    force_evaluations : int
        Calls of ``system.force`` by the integrator (not counting those inside tangents).
    full_refreshes : int
        Evaluations of the whole K (K_soft for a split tangent).
    """

    steps: int = 0
    iterations: int = 0
    max_iterations: int = 0
    forced_refreshes: int = 0
    refreshes: int = 0
    factorizations: int = 0
    force_evaluations: int = 0
    full_refreshes: int = 0

    @property
    def mean_iterations(self) -> float:
        return self.iterations / self.steps if self.steps else 0.0

    def summary(self) -> str:
        """One line: steps, corrections per step (mean, max), refreshes."""
        return (
            f'generalized-alpha: {self.steps} steps, {self.mean_iterations:.2f} Newton '
            f'corrections/step (max {self.max_iterations}), {self.refreshes} tangent '
            f'refreshes ({self.forced_refreshes} within a step)'
        )

    def __add__(self, other: NewtonStats) -> NewtonStats:
        return NewtonStats(
            self.steps + other.steps,
            self.iterations + other.iterations,
            max(self.max_iterations, other.max_iterations),
            self.forced_refreshes + other.forced_refreshes,
            self.refreshes + other.refreshes,
            self.factorizations + other.factorizations,
            self.force_evaluations + other.force_evaluations,
            self.full_refreshes + other.full_refreshes,
        )


class NewtonCache:
    """The factorised iteration matrix, owned by the caller.

    One cache can be carried over many calls (e.g. the sample-and-hold intervals of a
    plant) so that the factor is reused across them; without one, every call starts with a
    fresh factor. Results are deterministic for the same sequence of calls.
    """

    def __init__(self) -> None:
        self.stiffness: np.ndarray | None = None  # K at the last refresh (band)
        self.factor: np.ndarray | None = None  # Cholesky band of S
        self.beta_prime = math.nan
        self.gamma_prime = math.nan
        self.lowrank: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # U, Vq, Vv
        self.woodbury: tuple[np.ndarray, np.ndarray] | None = None  # Z = S⁻¹U, C Wᵀ
        self.stale = True  # refresh before the next step
        self.waste = 0  # iterations beyond two per step since the last refresh
        self.soft: np.ndarray | None = None  # K_soft of a split tangent
        self.soft_age = 0  # refreshes since K_soft was evaluated
        self.eager = 0  # steps left that refresh at their iterate after one correction
        self.age = 0  # steps since the last refresh


@dataclass
class _State:
    """(t, q, v, a, q̈) of the integration; a is the α-variable, q̈ the acceleration."""

    t: float
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    qdd: np.ndarray


class GeneralizedAlpha:
    """One generalized-alpha integration of ``system`` with a held force or a law.

    Parameters
    ----------
    system : ImplicitSystem
    rho_inf : float in [0, 1]
    newton_tol : float
        Accept a step when ‖Δq‖∞ of its last Newton correction is at most this [units of q].
    u : ndarray, optional
        Held generalised force (sample-and-hold), added to Q.
    law : callable ``law(t, q, v) -> u``, optional
        Control law evaluated at the new state in every residual (continuous control). A
        law that has ``law_from_force`` is called through it, saving a force.
    law_from_force : callable ``(t, q, v, Q) -> u``, optional
        The same u as ``law`` given Q = Q(t, q, v) (e.g. a UK law that compensates the
        plant's force; only with ``law``).
    law_linearisation : callable, optional
        ``(t, q, v, K) -> (U, Vq, Vv)`` low-rank ∂u/∂q ≈ U Vqᵀ, ∂u/∂v ≈ U Vvᵀ for the
        iteration matrix (only with ``law``; ``K`` is the plant's tangent band just
        refreshed, for laws that compensate the plant's forces, see
        `ucm_dynamics.band_kernels.band_times`);
        default: the law's Jacobian is ignored there.
    cache : NewtonCache, optional
        Factorisation to reuse (and update) across calls; default a new one.
    max_iterations : int
        Newton corrections allowed per factor (a fresh one) within a step.
    compiled : bool
        Evaluate Q with the system's ``compiled_force`` and run `advance` with its
        ``compiled_steps`` when it has them (default); ``False`` runs the Python step with
        ``system.force`` (the same bits for the beam).
    """

    def __init__(
        self,
        system: ImplicitSystem,
        rho_inf: float = DEFAULT_RHO_INF,
        newton_tol: float = DEFAULT_NEWTON_TOL,
        *,
        u: np.ndarray | None = None,
        law: Law | None = None,
        law_linearisation: Linearisation | None = None,
        law_from_force: ForceLaw | None = None,
        cache: NewtonCache | None = None,
        max_iterations: int = MAX_ITERATIONS,
        compiled: bool = True,
    ) -> None:
        self.coefficients = AlphaCoefficients.from_rho_inf(rho_inf)
        validate_newton_tol(newton_tol)
        if u is not None and law is not None:
            raise ValueError('give either a held force `u` or a `law`, not both')
        if (law_linearisation is not None or law_from_force is not None) and law is None:
            raise ValueError('`law_linearisation` and `law_from_force` need a `law`')
        validate_max_iterations(max_iterations)
        self.system = system
        self.newton_tol = float(newton_tol)
        self.held = None if u is None else np.asarray(u, dtype=float)
        self.law = law
        self.law_linearisation = law_linearisation
        self.law_from_force = law_from_force
        self.cache = NewtonCache() if cache is None else cache
        self.max_iterations = int(max_iterations)
        self.mass_band = np.asfortranarray(system.mass.band, dtype=float)
        self.mass_sparse = band_storage.mass_sparse(self.mass_band)
        self.refresh_cost = float(system.refresh_cost)
        self.soft_refresh_every = int(system.soft_refresh_every)
        self._use_compiled = bool(compiled)
        self._system_steps = system.compiled_steps if compiled else None
        # steps, iterations, max_iterations, forced_refreshes, jacobians, factorizations,
        # force evaluations (the fields of NewtonStats)
        self._counts = [0, 0, 0, 0, 0, 0, 0, 0]
        self._last = (math.nan, math.nan, 0, 0)

    @functools.cached_property
    def _bk(self):
        """The compiled band kernels (`ucm_dynamics.band_kernels`), imported by the first
        Python step or factorisation: numba's import is paid only by the processes that
        need them (a run of the system's compiled steps ahead of time does not)."""
        from ucm_dynamics import band_kernels

        return band_kernels

    @functools.cached_property
    def compiled(self) -> tuple | None:
        """The system's ``compiled_force`` ``(fn, args)`` for the Python step's corrections,
        or None (``compiled=False``, or the system has none); looked up on first use."""
        return self.system.compiled_force if self._use_compiled else None

    @property
    def stats(self) -> NewtonStats:
        """The work of this integrator object so far."""
        return NewtonStats(*self._counts)

    # --- forces -----------------------------------------------------------------------

    def control(
        self, t: float, q: np.ndarray, v: np.ndarray, Q: np.ndarray | None = None
    ) -> np.ndarray | None:
        """u at (t, q, v); ``Q`` = Q(t, q, v) if known, for ``law_from_force``."""
        if self.law is not None:
            if Q is not None and self.law_from_force is not None:
                return np.asarray(self.law_from_force(t, q, v, Q), dtype=float)
            return np.asarray(self.law(t, q, v), dtype=float)
        return self.held

    def acceleration(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """q̈ = M⁻¹ (Q + u) (the consistent start a_0 = q̈_0)."""
        self._counts[6] += 1
        rhs = self.system.force(t, q, v)
        u = self.control(t, q, v, rhs)
        if u is not None:
            rhs = rhs + u
        return self.system.mass.solve(rhs)

    def start(self, t: float, q: np.ndarray, v: np.ndarray) -> _State:
        q = np.array(q, dtype=float)
        v = np.array(v, dtype=float)
        qdd = self.acceleration(t, q, v)
        return _State(t, q, v, qdd.copy(), qdd)

    # --- iteration matrix ---------------------------------------------------------------

    def _band(self, name: str, band) -> np.ndarray:
        band = np.asarray(band, dtype=float)
        if band.shape != self.mass_band.shape:
            raise ValueError(
                f'`{name}` must return the band shape {self.mass_band.shape} of '
                f'`mass.band`; got {band.shape}'
            )
        return band

    def _refresh(self, t: float, q: np.ndarray, v: np.ndarray) -> None:
        cache, system = self.cache, self.system
        split = system.tangent_part_banded
        if split is None:
            cache.stiffness = self._band('tangent_banded', system.tangent_banded(t, q, v))
            self._counts[7] += 1
        else:
            if cache.soft is None or cache.soft_age >= self.soft_refresh_every - 1:
                cache.soft = self._band('tangent_part_banded', split(t, q, v, 'soft'))
                cache.soft_age = 0
                self._counts[7] += 1
            else:
                cache.soft_age += 1
            stiff = self._band('tangent_part_banded', split(t, q, v, 'stiff'))
            cache.stiffness = stiff + cache.soft
        cache.lowrank = None
        if self.law_linearisation is not None:
            parts = self.law_linearisation(t, q, v, cache.stiffness)
            U, Vq, Vv = (np.asarray(x, dtype=float) for x in parts)
            cache.lowrank = (U, Vq, Vv)
        self._counts[4] += 1
        cache.stale = False
        cache.waste = 0
        cache.age = 0
        cache.beta_prime = math.nan  # force a factorisation

    def _refresh_at(self, t, q, v, beta_prime, gamma_prime) -> bool:
        """Refresh and factorise at (t, q, v); False if β'M + K is not positive definite."""
        self._refresh(t, q, v)
        return self._factorise(beta_prime, gamma_prime, t, math.nan, check=False)

    def _factorise(
        self, beta_prime: float, gamma_prime: float, t: float, h: float, check: bool = True
    ) -> bool:
        cache = self.cache
        factor = np.empty(self.mass_band.shape, order='F')
        info = self._bk.factorise_band(self.mass_band, cache.stiffness, beta_prime, factor)
        self._counts[5] += 1
        if info != 0:
            if not check:
                return False
            _not_positive_definite(t, h, info)
        cache.factor = factor
        cache.beta_prime = beta_prime
        cache.gamma_prime = gamma_prime
        cache.woodbury = None
        if cache.lowrank is not None:
            U, Vq, Vv = cache.lowrank
            W = Vq + gamma_prime * Vv
            Z = np.empty(U.shape)  # S⁻¹U column by column (LAPACK dpbtrs: ~20x slower here)
            for j in range(U.shape[1]):
                column = np.array(U[:, j], dtype=float)
                self._bk.band_cholesky_solve(factor, column)
                Z[:, j] = column
            C = np.linalg.inv(np.eye(U.shape[1]) - W.T @ Z)
            cache.woodbury = (np.ascontiguousarray(Z), np.ascontiguousarray(C @ W.T))
        return True

    # --- steps ---------------------------------------------------------------------------

    @property
    def compiled_steps(self) -> tuple | None:
        """The system's compiled step loop ``(fn, args)`` when `advance` uses it (a held
        force or none, a cache without a law's low-rank part), else None."""
        if self.law is not None or self.cache.woodbury is not None:
            return None
        return self._system_steps

    def advance(self, s: _State, h: float, steps: int, index: int = 0) -> _State:
        """``steps`` steps of ``h`` [s] from ``s``: `step` repeated (``index`` labels the
        first step in the error message).

        A system with ``compiled_steps`` (`ImplicitSystem`) runs them in one compiled call
        with the same arithmetic, hence the same bits, statistics and errors as `step`;
        otherwise (a law, ``compiled=False``, another system) `step` runs them. The call's
        signature: ``fn(steps, h, index, t, q, v, a, qdd, u, coefficients, max_iterations,
        mass_band, ptr, idx, val, factor, stiffness, soft, cache_state, cache_h, counts,
        last, *args) -> (status, t)``, the arrays updated in place (layouts in
        ``ucm_dynamics.beam.implicit_numba``).
        """
        kernel = self.compiled_steps
        if kernel is None:
            for k in range(steps):
                s = self.step(s, h, index + k)
            return s
        fn, args = kernel
        c, cache = self.coefficients, self.cache
        shape = self.mass_band.shape

        def band(array):
            return np.zeros(shape, order='F') if array is None else np.asfortranarray(array)

        stiffness, soft, factor = band(cache.stiffness), band(cache.soft), band(cache.factor)
        q, v, a, qdd = (np.array(x, dtype=float) for x in (s.q, s.v, s.a, s.qdd))
        u = _NO_FORCE if self.held is None else np.ascontiguousarray(self.held, dtype=float)
        state = np.array(
            [cache.stale, cache.waste, cache.soft_age, cache.eager, cache.age,
             cache.stiffness is not None, cache.soft is not None], dtype=np.int64,
        )  # fmt: skip
        cache_h = np.array([cache.beta_prime, cache.gamma_prime])
        counts = np.array(self._counts, dtype=np.int64)
        last = np.full(6, math.nan)
        coefficients = np.array([c.alpha_m, c.alpha_f, c.gamma, c.beta, self.newton_tol,
                                 self.refresh_cost, self.soft_refresh_every])  # fmt: skip
        status, t = fn(int(steps), float(h), int(index), float(s.t), q, v, a, qdd, u,
                       coefficients, self.max_iterations, self.mass_band, *self.mass_sparse,
                       factor, stiffness, soft, state, cache_h, counts, last,
                       *args)  # fmt: skip
        self._counts = [int(x) for x in counts]
        cache.stale, cache.waste, cache.soft_age, cache.eager, cache.age = (
            bool(state[0]), int(state[1]), int(state[2]), int(state[3]), int(state[4])
        )  # fmt: skip
        cache.stiffness = stiffness if state[5] else None
        cache.soft = soft if state[6] else None
        cache.factor = factor if state[5] else cache.factor
        cache.beta_prime, cache.gamma_prime = float(cache_h[0]), float(cache_h[1])
        cache.lowrank = cache.woodbury = None
        if status:
            self._last = (float(last[0]), float(last[1]), int(last[2]), int(last[3]))
            if status == COMPILED_NEWTON_FAILED:
                self._fail(float(last[4]), int(last[5]), h)
            _not_positive_definite(float(last[4]), h, int(last[5]))
        elif steps:
            self._last = (float(last[0]), float(last[1]), int(last[2]), int(last[3]))
        return _State(t, q, v, a, qdd)

    # --- one step -------------------------------------------------------------------------

    def step(self, s: _State, h: float, index: int = 0) -> _State:
        """Advance ``s`` by ``h`` [s]; ``index`` only labels the error message.

        Newton from the predictor q̈_{n+1} = q̈_n with the cached factor (module docstring,
        "Newton"): a factor that stops contracting, or needs more than `SLOW_ITERATIONS`
        corrections while old, is replaced by one at the current iterate (at most
        `MAX_STEP_REFRESHES` times per step, then `NewtonError`); the iterations beyond two
        per step accumulate, and at ``refresh_cost`` the next step starts with a refresh.
        """
        c = self.coefficients
        cache = self.cache
        counts = self._counts
        c1 = (1.0 - c.alpha_f) / (1.0 - c.alpha_m)
        beta_prime = (1.0 - c.alpha_m) / (h * h * c.beta * (1.0 - c.alpha_f))
        gamma_prime = c.gamma / (h * c.beta)
        t_new = s.t + h
        x, q, v, a_known = self._bk.predict(s.q, s.v, s.a, s.qdd, h, c.alpha_m, c.alpha_f, c.gamma,
                                    c.beta)  # fmt: skip
        fresh = cache.stale or cache.stiffness is None
        young = cache.age <= YOUNG_STEPS  # the factor at the start of this step
        eager = cache.eager > 0 and cache.stiffness is not None
        if eager:
            fresh = False  # a factor of the last state would be spoilt within this step
        if fresh:  # at the last converged state: the predictor may be far off in stiff
            self._refresh(s.t, s.q, s.v)  # directions (q̈ there is ω² times small)
        # refactorise when h changed (not for the last-bit changes of h between record
        # instants: the factor only steers Newton, the residual decides the answer)
        if not abs(cache.beta_prime - beta_prime) <= 1e-12 * beta_prime:
            self._factorise(beta_prime, gamma_prime, t_new, h)
        work = np.empty(q.size)
        total = refreshed = 0
        at_iterate = False  # the factor is one of an iterate of this step
        while True:
            limit = self.max_iterations if fresh else SLOW_ITERATIONS
            if eager and not refreshed:
                limit = 1  # one correction towards the solution, then a factor there
            # a factor of an earlier state (old, or fresh at the last converged state: a
            # fast motion turns the stiff directions within the step) that contracts too
            # slowly is replaced by one at the iterate as soon as that shows
            budget = math.inf if at_iterate else self.refresh_cost + FRESH_ITERATIONS
            status, k, size, residual = self._corrections(
                t_new, q, v, x, beta_prime, gamma_prime, limit, budget, work
            )
            total += k
            counts[1] += k
            counts[6] += k
            self._last = (size, residual, total, refreshed)
            if status == CONVERGED:
                break
            # not finite, not contracting or too slow: a factor at the current iterate
            if refreshed >= MAX_STEP_REFRESHES:
                self._fail(t_new, index, h)
            counts[3] += 1
            refreshed += 1
            finite = math.isfinite(size)
            if not finite:  # restart from the predictor
                x, q, v, a_known = self._bk.predict(s.q, s.v, s.a, s.qdd, h, c.alpha_m, c.alpha_f,
                                            c.gamma, c.beta)  # fmt: skip
            at_iterate = finite and self._refresh_at(t_new, q, v, beta_prime, gamma_prime)
            if not at_iterate:
                # K of the last converged state (an iterate can be far off in stiff
                # directions, where β'M + K need not be positive definite)
                self._refresh(s.t, s.q, s.v)
                self._factorise(beta_prime, gamma_prime, t_new, h)
            fresh = True
        # A fast motion (the beam whirled by its tip) spoils even a young factor within one
        # step. Then the next `EAGER_STEPS` steps skip refreshing at their start and refresh
        # at the iterate after one correction; a normal step after them tests it again.
        if cache.eager:
            cache.eager -= 1
        elif at_iterate and young:
            cache.eager = EAGER_STEPS
        cache.age += 1
        counts[0] += 1
        counts[2] = max(counts[2], total)
        cache.waste += max(0, total - 2)
        if cache.waste >= self.refresh_cost:
            cache.stale = True
        return _State(t_new, q, v, a_known + c1 * x, x)

    def _corrections(self, t, q, v, x, beta_prime, gamma_prime, limit, budget, work):
        """Newton corrections of (q, v, x) in place with the current factor: (status, k,
        ‖Δq‖∞, ‖r‖∞). Status `CONVERGED` when ‖Δq‖∞ <= newton_tol; `FAILED` when a
        correction does not shrink or after ``limit`` corrections; `SLOW` when the observed
        contraction predicts more than ``budget`` further corrections (`_too_slow`).

        Q comes from the system's ``compiled_force`` when it has one (a direct call: a
        compiled loop taking the force as a first-class function would be compiled anew in
        every process, 9-17 s, as numba cannot cache it), else from ``system.force``.
        """
        cache = self.cache
        Z, CWt = cache.woodbury if cache.woodbury is not None else (_EMPTY_NM, _EMPTY_NM)
        if self.compiled is not None:
            fn, args = self.compiled
        previous = math.inf
        size = residual = math.nan
        for k in range(1, limit + 1):
            Q = fn(q, *args) if self.compiled is not None else self.system.force(t, q, v)
            u = self.control(t, q, v, Q)
            size, residual = self._bk.newton_update(
                *self.mass_sparse, cache.factor, Z, CWt, Q, _NO_FORCE if u is None else u,
                q, v, x, beta_prime, gamma_prime, work,
            )  # fmt: skip
            if size <= self.newton_tol:
                return CONVERGED, k, size, residual
            if not size < previous:
                return FAILED, k, size, residual
            if self._bk.too_slow(size, previous, self.newton_tol, budget):
                return SLOW, k, size, residual
            previous = size
        return FAILED, limit, size, residual

    def _fail(self, t: float, index: int, h: float) -> None:
        size, residual, total, refreshed = self._last
        advice = ''
        if self.max_iterations < MAX_ITERATIONS:
            advice = f' or more than max_iterations = {self.max_iterations}'
        raise NewtonError(
            f'generalized-alpha: Newton did not converge at t = {t:.6g} s (step {index}, '
            f'dt = {h:.3g} s): correction {size:.3g} > newton_tol {self.newton_tol:.3g} '
            f'after {total} iterations and {refreshed} Jacobian refreshes in the step '
            f'(residual {residual:.3g}); use a smaller dt{advice}'
        )

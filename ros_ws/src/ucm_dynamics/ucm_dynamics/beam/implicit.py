"""The beam as an implicit-capable system: M_f f̈ = Q_ext,f − Q_el,f(f) + u (spec §8).

`BeamSystem` adapts a `BeamModel` to `ucm_dynamics.generalized_alpha.ImplicitSystem`: the
constant reduced mass M_f in the band of the tangent stiffness K_f = ∂Q_el,f/∂f
(`ucm_dynamics.beam.tangent`, half-bandwidth 2 · 3P − 1), the force Q = Q_ext,f − Q_el,f and
the mass solve of the model. The model stays pure; the adapter only holds precomputed,
read-only arrays. Use it with ``integrators.integrate_implicit`` or
``integrators.step_interval_implicit``::

    system = BeamSystem.of(model)
    run = integrate_implicit(system, (0.0, 0.5), *model.initial_state(), dt=1e-4)

`BeamSystem.of` is the beam's `System.implicit_system` (``BeamModel.implicit_system``), so
the generic sample-and-hold path (``simulate.advance_held``) finds it. `ImplicitUKLaw` gives
the UK tracking law (``beam.control.BeamTrackingLaw``) its exact Jacobian for Newton, and
`continuous_segments` runs a continuous closed loop with it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar
import weakref

import numpy as np

from ucm_dynamics import integrators
from ucm_dynamics.beam import compiled, elastic_compiled
from ucm_dynamics.beam import tangent as _tangent
from ucm_dynamics.beam.control import BeamTrackingLaw
from ucm_dynamics.beam.physics import BeamPhysics
from ucm_dynamics.generalized_alpha import ImplicitSystem
from ucm_dynamics.law import Law
from ucm_dynamics.system import MassOperator

_SYSTEMS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
TANGENTS = ('split', 'analytic', 'fd')
#: cost of one tangent refresh in Newton iterations (each one force evaluation plus a
#: banded solve), measured on the 30-element SRI beam (``scripts/bench beam-accuracy``):
#: the volumetric part alone with its factorisation ~3.5 corrections (the specialised
#: volumetric kernel, ~270 µs, and the compiled Cholesky, ~140 µs, against ~115 µs per
#: correction) plus a tenth of a K_soft refresh of the coarse rule (~1.2 ms) ~1; the whole
#: analytic tangent ~30 forces; coloured differences 72 forces. For 'split' the free fall
#: at 1 ms/17 took 5.05 s CPU with 3 against 5.2-6.0 s with 5, the same load; with the
#: coarse K_soft, costs 2, 3, 4 and 6 give the same work within 2 % (counts x pieces)
REFRESH_COSTS = {'split': 3.0, 'analytic': 20.0, 'fd': 50.0}
#: K_soft of the split tangent is refreshed at every this-many-th refresh. 30 was 7 %
#: faster at the goal step (4.69 s), but at 5e-4 s, where K_soft/(β'M) is 70x larger,
#: Newton then failed at t = 0.149 s on 6 elements: 10 keeps the large steps running
SOFT_REFRESH_EVERY = 10


@dataclass(frozen=True, eq=False)
class BeamSystem(ImplicitSystem):
    """Mass, force and banded tangent of one beam (for the implicit integrator).

    Build with `BeamSystem.of`. Attributes:

    Attributes
    ----------
    model : BeamPhysics
    tangent : str
        ``'split'`` (default; `SplitBeamSystem`): the analytic tangent refreshed as its
        volumetric part every time and its distortional part every tenth time;
        ``'analytic'``: the whole analytic tangent at each refresh; ``'fd'``: coloured
        central differences of the force (`ucm_dynamics.beam.tangent`).
    colouring : tangent.BandColouring
        Where the coloured differences of the tangent land in the band.
    mass : MassOperator
        M_f [kg, kg·m, kg·m²], banded with the tangent's kd (``mass.band``, shape
        (kd + 1, n_f)); products and solves by the model's `boundary.MassSolver`.
    kernels : elastic_compiled.ReducedKernels
        Compiled reduced force and analytic tangent.
    soft_kernels : elastic_compiled.ReducedKernels
        The kernels with the coarse distortional rule (``tangent.soft_kernels``): K_soft
        of the split tangent.
    gravity : ndarray, shape (n_f,), [N, N·m]
        Q_ext,f.
    refresh_cost : float
        Cost of a refresh in Newton iterations (`REFRESH_COSTS`), for the integrator's
        refresh rule.
    """

    model: BeamPhysics
    tangent: str
    colouring: _tangent.BandColouring
    mass: MassOperator
    kernels: elastic_compiled.ReducedKernels
    soft_kernels: elastic_compiled.ReducedKernels
    gravity: np.ndarray
    refresh_cost: float

    @staticmethod
    def of(model: BeamPhysics, tangent: str = 'split') -> BeamSystem:
        """The (cached) system of ``model`` with the tangent ``'split'``, ``'analytic'`` or
        ``'fd'``."""
        if tangent not in TANGENTS:
            raise ValueError(f'`tangent` must be one of {TANGENTS}; got {tangent!r}')
        systems = _SYSTEMS.setdefault(model, {})
        system = systems.get(tangent)
        if system is None:
            colouring = _tangent.BandColouring.build(model)
            mass_band = _tangent.dense_to_banded(model.mass_solver.dense(), colouring.bandwidth)
            mass_band.setflags(write=False)
            mass = MassOperator.banded(mass_band, apply=model.mass_times,
                                       solve=model.mass_solver.solve,
                                       matrix=model.mass_solver.dense)  # fmt: skip
            kind = SplitBeamSystem if tangent == 'split' else BeamSystem
            system = kind(
                model,
                tangent,
                colouring,
                mass,
                _tangent.reduced_kernels(model),
                _tangent.soft_kernels(model),
                model.gravity_force_f,
                REFRESH_COSTS[tangent],
            )
            systems[tangent] = system
        return system

    @property
    def bandwidth(self) -> int:
        return self.colouring.bandwidth

    @property
    def compiled_force(self) -> tuple:
        """(fn, args), ``fn(q, *args)`` = `force` compiled."""
        return self.kernels.compiled_force(self.gravity)

    @property
    def compiled_steps(self) -> tuple | None:
        """(fn, args) of the compiled step loop (`ucm_dynamics.beam.implicit_numba`) for
        `generalized_alpha.GeneralizedAlpha.advance`: an analytic tangent only (None for
        ``'fd'``: the Python step)."""
        if self.tangent == 'fd':
            return None
        k = self.kernels
        q_ext = np.ascontiguousarray(self.gravity, dtype=np.float64)
        G_s, w_s = self.soft_kernels.args[:2]
        args = (self.tangent == 'split', q_ext, k.free, k.fixed, k.fixed_values, k.e_to_f,
                k.n_nodes, k.P, k.bandwidth, *k.args, elastic_compiled.BLOCK, G_s,
                w_s)  # fmt: skip
        return compiled.function('advance_steps'), args

    def force(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Q = Q_ext,f − Q_el,f(f) [N, N·m] (the beam has no velocity-dependent force)."""
        return self.gravity - self._elastic(q)

    def _elastic(self, q: np.ndarray) -> np.ndarray:
        return self.kernels.force(q)

    def tangent_banded(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """K = −∂Q/∂f = ∂Q_el,f/∂f, symmetric upper band (kd + 1, n_f)."""
        method = 'fd' if self.tangent == 'fd' else 'analytic'
        return _tangent.tangent_banded(
            self.model, q, method=method, colouring=self.colouring, force=self._elastic
        )


@dataclass(frozen=True, eq=False)
class SplitBeamSystem(BeamSystem):
    """A `BeamSystem` with K = K_stiff + K_soft (``ImplicitSystem.tangent_part_banded``).

    K_stiff is the stiffness of the volumetric penalty ½κ(J − 1)² (κ = 1e9 Pa: the part
    whose rotation with the cross-sections spoils an old factor first; at the 5 SRI
    volumetric points it costs a tenth of the whole tangent), K_soft that of the
    distortional energy with the coarse rule of ``tangent.soft_kernels`` (12 points
    instead of 45 for SRI: an approximation that only steers Newton, the residual keeps
    the model's rule). K_soft is refreshed every `SOFT_REFRESH_EVERY`-th time.
    """

    soft_refresh_every: ClassVar[int] = SOFT_REFRESH_EVERY

    def tangent_part_banded(self, t: float, q: np.ndarray, v: np.ndarray, part: str) -> np.ndarray:
        if part not in ('stiff', 'soft'):
            raise ValueError(f"`part` must be 'stiff' or 'soft'; got {part!r}")
        if part == 'stiff':
            return self.kernels.tangent_band(q, elastic_compiled.VOLUMETRIC)
        return self.soft_kernels.tangent_band(q, elastic_compiled.DISTORTIONAL)


@dataclass(frozen=True, eq=False)
class ImplicitUKLaw(Law):
    """The UK tracking law Q_c = A_fᵀ G⁺ (b_f − Wᵀ Q_f) (spec §12) for generalized-alpha.

    With Q_f = Q_ext,f − Q_el,f(f) the force the integrator has just evaluated, the law is
    affine in Q_f and in (f, ḟ) through b_f = r̈ − c (A_f ḟ − ṙ) − k (A_f f − r), so its
    Jacobian is exact and of rank m (K = ∂Q_el,f/∂f):

        ∂Q_c/∂f = U V_qᵀ,  ∂Q_c/∂ḟ = U V_vᵀ,
        U = A_fᵀ G⁺,  V_q = K W − A_fᵀ diag(k),  V_v = −A_fᵀ diag(c),   W = M_f⁻¹ A_fᵀ.

    ``from_force`` reuses Q_f (one elastic force per Newton correction instead of two);
    `linearisation` is the ``law_linearisation`` of `integrators.integrate_implicit`.
    The converged residual M_f f̈ = Q_f + Q_c is the controlled beam's, so A_f f̈ = b_f
    holds to the Newton tolerance.
    """

    law: BeamTrackingLaw

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return self.law(t, q, v)

    def from_force(self, t: float, q: np.ndarray, v: np.ndarray, Q: np.ndarray) -> np.ndarray:
        """Q_c given Q_f = `BeamSystem.force` (t, q, v) [N]."""
        law = self.law
        if not law.m:
            return np.zeros(q.size)
        return law._apply_transpose(law.multipliers(t, q, v, Q @ law.W))

    def linearisation(
        self, t: float, q: np.ndarray, v: np.ndarray, K: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(U, V_q, V_v), each (n_f, m), given the plant tangent band ``K``."""
        law = self.law
        A = law.A_f
        U = A.T @ law.gram_pinv
        from ucm_dynamics.band_kernels import band_times

        Vq = band_times(K, law.W) - A.T * law.gains_k
        Vv = -A.T * law.gains_c
        return U, Vq, Vv


def continuous_segments(model: BeamPhysics, law, q0, v0, duration: float, config, record_period):
    """A continuous ``generalized_alpha`` run from t = 0 as segments
    (`integrators.implicit_segments`). The tracking law enters the residual at the new state
    with its exact Jacobian (`ImplicitUKLaw`); `NewtonError` stops the run with the time,
    the step, the residual and the advice."""
    if isinstance(law, BeamTrackingLaw) and law.m:
        implicit = ImplicitUKLaw(law)
        control = {
            'law': implicit,
            'law_linearisation': implicit.linearisation,
            'law_from_force': implicit.from_force,
        }
    elif law is None or law.is_zero:
        control = {}
    else:
        control = {'law': law}
    return integrators.implicit_segments(
        BeamSystem.of(model),
        (0.0, duration),
        q0,
        v0,
        dt=config.dt,
        rho_inf=config.rho_inf,
        newton_tol=config.newton_tol,
        max_iterations=config.max_iterations,
        record_period=record_period,
        **control,
    )

"""Symmetric gyroscopes on a vertically excited support, and the master-slave system.

One gyro, nutation θ from the upward vertical (spec lattice_and_gyros.md §3.1, thesis
eq. 4.1-4.2, App. G)::

    θ'' = F^gyro(θ, θ', t) = -G(θ) - c θ' - e θ'^3 + β sin θ - f sin θ sin(ω t)

with the gyroscopic term

    sleeping (p_φ = p_ψ = p, α = p/I):  G = α^2 (1 - cos θ)^2 / sin^3 θ
                                           = α^2 sin(θ/2) / (2 cos^3(θ/2))   (smooth at 0)
    non-sleeping (α = 1/I):              G = α^2 (p_φ - p_ψ cos θ)(p_ψ - p_φ cos θ) / sin^3 θ

Parameter sets, in the thesis's order:

    sleeping      P = {α, β, c, e, f, ω, I}          α [rad/s] = p/I
    non-sleeping  P = {α, β, c, e, f, ω, p_φ, p_ψ}    α [1/(kg m^2)] = 1/I

and β = m g r / I [1/s^2], c = c~/I [1/s], e = e~/I [s], f = m r d~ ω^2 / I [1/s^2],
ω [rad/s]. The equation is odd in θ: (θ, θ') -> (-θ, -θ') is an exact symmetry.

Singularities: the sleeping term is singular at θ = ±π, the non-sleeping one at θ = 0 and
±π (a repulsive barrier ``-α^2 (p_φ - p_ψ)^2 / θ^3``). A start there is refused
(:meth:`GyroSystem.check_initial`); a non-finite acceleration raises `GyroSingularity`
naming the gyro, the time and θ; :meth:`GyroSystem.guard` checks a trajectory against the
open interval each gyro started in.

The master-slave system (spec §3.3, eq. 4.8): ``q = [θ_m, θ_1, ..., θ_n]``, ``M = I_{n+1}``::

    θ_m'' = F^gyro_m + u_m,     θ_i'' = F^gyro_i + T_i(θ) / I_i + u_i

where ``T_i`` is the coupling torque on slave i (:mod:`.coupling`) and ``u`` the generalised
control in acceleration units; the physical torque is ``I_i u_i``.

The model is pure: frozen dataclasses of parameters and stateless functions of (t, q, q').
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
import functools
import math

import numpy as np

from ucm_dynamics.gyro import dynamics
from ucm_dynamics.gyro.coupling import Coupling
from ucm_dynamics.gyro.dynamics import (
    FORMS,
    NON_SLEEPING,
    SINGULAR_AT,
    SLEEPING,
    GyroSingularity,
)
from ucm_dynamics.system import MassOperator, System

#: the parameter set of each form, in the thesis's order (spec §3.1)
PARAMETER_NAMES = {
    SLEEPING: ('alpha', 'beta', 'c', 'e', 'f', 'omega', 'I'),
    NON_SLEEPING: ('alpha', 'beta', 'c', 'e', 'f', 'omega', 'p_phi', 'p_psi'),
}
#: most integration steps a run may need (`GyroSystem.check_time_scale`): 10^9 steps take
#: tens of minutes at the compiled integrator's ~1 µs per step
MAX_STEPS = 1e9


def _check_form(form: str) -> str:
    if form not in FORMS:
        raise ValueError(f'`form` must be one of {", ".join(FORMS)}; got {form!r}')
    return form


@dataclass(frozen=True, eq=False)
class Gyros:
    """Parameters of g gyroscopes of one form, as arrays (vectorised over the gyros).

    Build it with `from_sets`; the arrays are read-only.

    Attributes
    ----------
    form : {'sleeping', 'non_sleeping'}
    alpha : ndarray, shape (g,)
        α: p/I [rad/s] (sleeping) or 1/I [1/(kg m^2)] (non-sleeping), > 0 in that form.
    beta : ndarray, shape (g,)
        β = m g r / I [1/s^2] (gravity; > 0 makes the upright position unstable).
    c : ndarray, shape (g,)
        Linear damping c~/I [1/s], >= 0.
    e : ndarray, shape (g,)
        Cubic damping e~/I [s], >= 0.
    f : ndarray, shape (g,)
        Support forcing m r d~ ω^2 / I [1/s^2].
    omega : ndarray, shape (g,)
        Support frequency ω [rad/s].
    inertia : ndarray, shape (g,)
        Equatorial moment about the support I [kg m^2], > 0 (non-sleeping: 1/α).
    p_phi, p_psi : ndarray, shape (g,)
        Conserved momenta [kg m^2/s] (non-sleeping); sleeping: both p = α I.
    """

    form: str
    alpha: np.ndarray
    beta: np.ndarray
    c: np.ndarray
    e: np.ndarray
    f: np.ndarray
    omega: np.ndarray
    inertia: np.ndarray
    p_phi: np.ndarray
    p_psi: np.ndarray
    _alpha2: np.ndarray = field(init=False, repr=False)
    _non_sleeping: bool = field(init=False, repr=False)

    def __post_init__(self) -> None:
        _check_form(self.form)
        for name in ('alpha', 'beta', 'c', 'e', 'f', 'omega', 'inertia', 'p_phi', 'p_psi'):
            value = np.array(getattr(self, name), dtype=float).ravel()
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        alpha2 = self.alpha * self.alpha
        alpha2.setflags(write=False)
        object.__setattr__(self, '_alpha2', alpha2)
        object.__setattr__(self, '_non_sleeping', self.form == NON_SLEEPING)

    @classmethod
    def from_sets(
        cls,
        form: str,
        sets: Sequence[Sequence[float]],
        *,
        name: str = 'params',
        labels: Sequence[str] | None = None,
    ) -> Gyros:
        """Gyros from the thesis's parameter sets (spec §3.1, §3.6).

        Parameters
        ----------
        form : {'sleeping', 'non_sleeping'}
        sets : sequence of g sequences
            Each ``{α, β, c, e, f, ω, I}`` (sleeping, 7 values) or
            ``{α = 1/I, β, c, e, f, ω, p_φ, p_ψ}`` (non-sleeping, 8 values).
        name : str
            Field name used in error messages.
        labels : sequence of str, optional
            Gyro names used in error messages (default ``gyro1``, ...).

        Raises
        ------
        ValueError
            A set of the wrong length, a non-finite value, α <= 0 (non-sleeping), I <= 0,
            c < 0 or e < 0.
        """
        _check_form(form)
        names = PARAMETER_NAMES[form]
        rows = []
        for index, values in enumerate(sets):
            label = labels[index] if labels is not None else f'gyro{index + 1}'
            try:
                row = np.array(values, dtype=float)
            except (TypeError, ValueError):
                raise ValueError(
                    f'`{name}` of `{label}` must be a list of {len(names)} numbers '
                    f'{{{", ".join(names)}}}; got {values!r}'
                ) from None
            if row.shape != (len(names),):
                raise ValueError(
                    f'`{name}` of `{label}` must hold {len(names)} values {{{", ".join(names)}}} '
                    f'for the {form} form; got {row.size}'
                )
            if not np.all(np.isfinite(row)):
                raise ValueError(f'`{name}` of `{label}` must be finite; got {row.tolist()}')
            p = dict(zip(names, row, strict=True))
            if form == NON_SLEEPING and not p['alpha'] > 0:
                raise ValueError(
                    f'`{name}` of `{label}`: alpha = 1/I must be > 0 [1/(kg m^2)]; '
                    f'got {p["alpha"]}'
                )
            if form == SLEEPING and not p['I'] > 0:
                raise ValueError(f'`{name}` of `{label}`: I must be > 0 [kg m^2]; got {p["I"]}')
            for damping in ('c', 'e'):
                if p[damping] < 0:
                    raise ValueError(
                        f'`{name}` of `{label}`: damping {damping} must be >= 0 (dissipative); '
                        f'got {p[damping]}'
                    )
            rows.append(p)
        if not rows:
            raise ValueError(f'`{name}` must hold at least one parameter set')

        def column(key):
            return np.array([row[key] for row in rows])

        alpha = column('alpha')
        if form == SLEEPING:
            inertia = column('I')
            p_phi = p_psi = alpha * inertia
        else:
            inertia = 1.0 / alpha
            p_phi, p_psi = column('p_phi'), column('p_psi')
        return cls(
            form,
            alpha,
            column('beta'),
            column('c'),
            column('e'),
            column('f'),
            column('omega'),
            inertia,
            p_phi,
            p_psi,
        )

    @property
    def count(self) -> int:
        """Number of gyros g."""
        return self.alpha.size

    def parameter_sets(self) -> list[list[float]]:
        """The thesis's parameter set of each gyro (inverse of `from_sets`)."""
        if self.form == SLEEPING:
            columns = (self.alpha, self.beta, self.c, self.e, self.f, self.omega, self.inertia)
        else:
            columns = (
                self.alpha,
                self.beta,
                self.c,
                self.e,
                self.f,
                self.omega,
                self.p_phi,
                self.p_psi,
            )
        return np.column_stack(columns).tolist()

    def concat(self, other: Gyros) -> Gyros:
        """The gyros of ``self`` followed by those of ``other`` (same form)."""
        if other.form != self.form:
            raise ValueError(
                f'`form` must be the same for all gyros; got {self.form!r} and {other.form!r}'
            )
        names = ('alpha', 'beta', 'c', 'e', 'f', 'omega', 'inertia', 'p_phi', 'p_psi')
        return Gyros(
            self.form, *(np.concatenate((getattr(self, n), getattr(other, n))) for n in names)
        )

    def take(self, index: Sequence[int] | slice) -> Gyros:
        """A subset of the gyros."""
        names = ('alpha', 'beta', 'c', 'e', 'f', 'omega', 'inertia', 'p_phi', 'p_psi')
        return Gyros(self.form, *(np.atleast_1d(getattr(self, n)[index]) for n in names))

    # -----------------------------------------------------------------------------------
    # the equation of motion, vectorised over the gyros

    def gyroscopic(self, theta: np.ndarray) -> np.ndarray:
        """Gyroscopic term ``G(θ)`` [1/s^2] entering as ``θ'' = -G + ...`` (spec §3.1;
        `dynamics.gyroscopic`)."""
        return dynamics.gyroscopic(self._non_sleeping, self._alpha2, self.p_phi, self.p_psi,
                                   theta)[0]  # fmt: skip

    def gyroscopic_slope(self, theta: np.ndarray) -> np.ndarray:
        """``dG/dθ`` [1/s^2] (spec §3.1; `dynamics.gyroscopic_slope`)."""
        return dynamics.gyroscopic_slope(self._non_sleeping, self._alpha2, self.p_phi,
                                         self.p_psi, theta)[0]  # fmt: skip

    def free_accel(self, t: float, theta: np.ndarray, theta_dot: np.ndarray) -> np.ndarray:
        """``F^gyro(θ, θ', t)`` [rad/s^2] of each gyro (spec §3.1, eq. 4.2;
        `dynamics.free_accel`)."""
        term, sin = dynamics.gyroscopic(
            self._non_sleeping, self._alpha2, self.p_phi, self.p_psi, theta
        )
        return dynamics.free_accel(
            term, sin, theta_dot, self.beta, self.c, self.e, self.f, self.omega, t
        )

    def free_jacobian(
        self, t: float, theta: np.ndarray, theta_dot: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Diagonal derivatives of ``F^gyro``: ``(dF/dθ, dF/dθ', dF/dt)``, each (g,)
        (`dynamics.free_jacobian`)."""
        slope, cos, sin = dynamics.gyroscopic_slope(
            self._non_sleeping, self._alpha2, self.p_phi, self.p_psi, theta
        )
        return dynamics.free_jacobian(
            slope, cos, sin, theta_dot, self.beta, self.c, self.e, self.f, self.omega, t
        )

    def potential(self, theta: np.ndarray) -> np.ndarray:
        """Conservative potential per unit inertia ``U(θ)`` [1/s^2] with ``U' = G - β sin θ``.

        Sleeping ``U = α^2/2 tan^2(θ/2) + β (cos θ - 1)`` (zero at θ = 0); non-sleeping
        ``U = α^2 (p_φ - p_ψ cos θ)^2 / (2 sin^2 θ) + β (cos θ - 1)`` (the Routhian's
        effective potential divided by I).
        """
        cos = np.cos(theta)
        if self.form == SLEEPING:
            tan_half = np.tan(0.5 * theta)
            gyroscopic = 0.5 * self._alpha2 * tan_half * tan_half
        else:
            sin = np.sin(theta)
            gyroscopic = 0.5 * self._alpha2 * (self.p_phi - self.p_psi * cos) ** 2 / (sin * sin)
        return gyroscopic + self.beta * (cos - 1.0)

    def is_singular(self, theta: np.ndarray) -> np.ndarray:
        """True where θ is at a singularity or outside the form's open interval.

        Sleeping: ``|θ| >= π``; non-sleeping: ``θ = 0`` or ``|θ| >= π``; also wherever
        the gyroscopic term is not finite.
        """
        theta = np.asarray(theta, dtype=float)
        with np.errstate(all='ignore'):
            finite = np.isfinite(self.gyroscopic(theta))
        bad = ~finite | ~(np.abs(theta) < math.pi)
        if self.form == NON_SLEEPING:
            bad |= theta == 0.0
        return bad


def _gyro_names(n_slaves: int) -> tuple[str, ...]:
    return ('master', *(f'slave{i + 1}' for i in range(n_slaves)))


@dataclass(frozen=True, eq=False)
class GyroGroup:
    """Gyros with a coupling between them: ``θ_i'' = F^gyro_i + T_i(θ) / I_i``.

    The building block of `GyroSystem`; `GyroSystem.master_group` and `slave_group` give
    the two uncoupled halves (e.g. for their Lyapunov spectra, spec §3.7).

    Parameters
    ----------
    gyros : Gyros
    coupling : Coupling
        Over the ``g`` gyros of the group (`Coupling.none(g)` for none).
    names : tuple of str
        One name per gyro.
    """

    gyros: Gyros
    coupling: Coupling
    names: tuple[str, ...]

    def __post_init__(self) -> None:
        if self.coupling.n != self.gyros.count:
            raise ValueError(
                f'`coupling` is over {self.coupling.n} gyros; the group has {self.gyros.count}'
            )
        if len(self.names) != self.gyros.count:
            raise ValueError(f'`names` must hold {self.gyros.count} names')
        object.__setattr__(self, 'names', tuple(self.names))

    @property
    def n(self) -> int:
        """Number of coordinates (gyros)."""
        return self.gyros.count

    @property
    def group(self) -> GyroGroup:
        """The group itself (as `GyroSystem.group`: the compiled kernels read either)."""
        return self

    def _raise_if_singular(self, t: float, q: np.ndarray, out: np.ndarray) -> None:
        if np.all(np.isfinite(out)):
            return
        bad = np.flatnonzero(~np.isfinite(out))
        index = int(bad[0])
        raise GyroSingularity(self.names[index], t, q[index], self.gyros.form)

    def accel(
        self, t: float, q: np.ndarray, v: np.ndarray, u: np.ndarray | None = None
    ) -> np.ndarray:
        """``q'' = F^gyro + T(θ)/I + u`` [rad/s^2] (M = I); raises `GyroSingularity`."""
        with np.errstate(all='ignore'):
            out = self.gyros.free_accel(t, q, v)
            if self.coupling.bonds:
                out += self.coupling.torques(q) / self.gyros.inertia
        if u is not None:
            out = out + u
        self._raise_if_singular(t, q, out)
        return out

    def jacobian(
        self, t: float, q: np.ndarray, v: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(dq''/dq (n, n), dq''/dq' (n, n), dq''/dt (n,))`` of the uncontrolled group.

        ``dq''/dq' = diag(-c - 3 e θ'^2)`` (the divergence of the flow is its trace), the
        coupling enters ``dq''/dq`` as ``K(θ) / I_i`` row by row.
        """
        with np.errstate(all='ignore'):
            d_theta, d_rate, d_time = self.gyros.free_jacobian(t, q, v)
            dq = np.diag(d_theta)
            if self.coupling.bonds:
                dq += self.coupling.stiffness(q) / self.gyros.inertia[:, None]
        self._raise_if_singular(t, q, d_theta)
        return dq, np.diag(d_rate), d_time

    def energy(self, q: np.ndarray, v: np.ndarray) -> float:
        """Energy-like function ``E = Σ I_i (θ_i'^2/2 + U_i(θ_i)) + V(θ)`` [J].

        Conserved when ``c = e = f = 0`` and ``u = 0``; otherwise ``dE/dt`` = `power`.
        """
        gyros = self.gyros
        per_gyro = gyros.inertia * (0.5 * v * v + gyros.potential(q))
        return float(np.sum(per_gyro) + self.coupling.energy(q))

    def power(self, t: float, q: np.ndarray, v: np.ndarray, u: np.ndarray | None = None) -> float:
        """``dE/dt = Σ I_i θ_i' (-c θ_i' - e θ_i'^3 - f sin θ_i sin ω_i t + u_i)`` [W]."""
        gyros = self.gyros
        generalized = -v * (gyros.c + gyros.e * v * v) - gyros.f * np.sin(q) * np.sin(
            gyros.omega * t
        )
        if u is not None:
            generalized = generalized + u
        return float(np.sum(gyros.inertia * v * generalized))

    def guard(self, q0: np.ndarray) -> SingularityGuard:
        """The open θ interval each gyro started in, as a trajectory check (spec §3.1).

        Sleeping: ``(-π, π)``; non-sleeping: ``(0, π)`` or ``(-π, 0)`` by the sign of θ0.
        """
        q0 = np.asarray(q0, dtype=float)
        if self.gyros.form == SLEEPING:
            lo, hi = np.full(self.n, -math.pi), np.full(self.n, math.pi)
        else:
            positive = q0 > 0
            lo = np.where(positive, 0.0, -math.pi)
            hi = np.where(positive, math.pi, 0.0)
        return SingularityGuard(lo, hi, self.names, self.gyros.form)

    def divergence(self, t: float, q: np.ndarray, v: np.ndarray) -> float:
        """Divergence of the uncontrolled flow ``-Σ (c_i + 3 e_i θ_i'^2)`` [1/s] (spec §3.7)."""
        return float(-np.sum(self.gyros.c + 3.0 * self.gyros.e * v * v))


@dataclass(frozen=True, eq=False)
class GyroSystem(System):
    """A master gyro and n coupled slaves (spec §3.3, eq. 4.8): ``M = I``, q'' = a + u.

    ``q = [θ_m, θ_1, ..., θ_n]`` [rad]. The master is never coupled; the slaves are coupled
    among themselves by `coupling` (over the n slaves, 0-based slave indices). The gyros'
    `ucm_dynamics.system.System`: the applied force is the unconstrained acceleration a
    (M = I), and a system built for a run (`guarded`) checks its singularity guard in every
    acceleration.

    Parameters
    ----------
    master : Gyros
        One gyro.
    slaves : Gyros
        n >= 1 gyros of the same form.
    coupling : Coupling
        Over the n slaves.
    interval : SingularityGuard, optional
        Checked by `accel` before every evaluation (spec §3.1): a trajectory that reaches
        θ = 0 (non-sleeping) or π raises `GyroSingularity` naming the gyro, the time and
        the value, in the generic integrators, the compiled intervals and the plant node
        alike. None: only a non-finite acceleration is refused.
    """

    master: Gyros
    slaves: Gyros
    coupling: Coupling
    interval: SingularityGuard | None = None
    group: GyroGroup = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.master.count != 1:
            raise ValueError(f'`master` must be one gyro; got {self.master.count}')
        if self.slaves.count < 1:
            raise ValueError('`slaves` must hold at least one gyro')
        if self.slaves.form != self.master.form:
            raise ValueError(
                f'`form` must be the same for master and slaves; got {self.master.form!r} '
                f'and {self.slaves.form!r}'
            )
        if self.coupling.n != self.slaves.count:
            raise ValueError(
                f'`coupling` is over {self.coupling.n} slaves; there are {self.slaves.count}'
            )
        group = GyroGroup(
            self.master.concat(self.slaves),
            self.coupling.embedded(offset=1, total=self.slaves.count + 1),
            _gyro_names(self.slaves.count),
        )
        object.__setattr__(self, 'group', group)

    # -- structure -----------------------------------------------------------------------

    @property
    def form(self) -> str:
        return self.master.form

    @property
    def n_slaves(self) -> int:
        return self.slaves.count

    @property
    def n(self) -> int:
        """Number of coordinates n + 1."""
        return self.slaves.count + 1

    @property
    def names(self) -> tuple[str, ...]:
        """``('master', 'slave1', ..., 'slaveN')``."""
        return self.group.names

    @property
    def inertia(self) -> np.ndarray:
        """``I_i`` [kg m^2] of master and slaves, shape (n+1,)."""
        return self.group.gyros.inertia

    @property
    def masses(self) -> np.ndarray:
        """The diagonal of ``M = I_{n+1}`` (the equations are divided by ``I_i``)."""
        return np.ones(self.n)

    @property
    def actuated(self) -> np.ndarray:
        """0-based indices of the actuated coordinates: the slaves."""
        return np.arange(1, self.n)

    def mass(self, q: np.ndarray) -> MassOperator:
        """M = I: the equations are divided by the inertias (the control is in rad/s²)."""
        return self._mass

    @functools.cached_property
    def _mass(self) -> MassOperator:
        return MassOperator.identity(self.n)

    def applied_force(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The unconstrained acceleration a (M = I; `unconstrained_accel`)."""
        return self.group.accel(t, q, v)

    def guarded(self, q0: np.ndarray) -> GyroSystem:
        """This system with the guard of the intervals ``q0`` starts in (`guard`)."""
        return replace(self, interval=self.guard(q0))

    def same_physics(self, other: GyroSystem) -> bool:
        """True if ``other`` has this system's gyros and coupling (guarded or not)."""
        return (
            self.master is other.master
            and self.slaves is other.slaves
            and self.coupling is other.coupling
        )

    def master_group(self) -> GyroGroup:
        """The master alone (uncoupled)."""
        return GyroGroup(self.master, Coupling.none(1), ('master',))

    def slave_group(self) -> GyroGroup:
        """The n coupled slaves without the master (the uncontrolled slave system)."""
        return GyroGroup(self.slaves, self.coupling, self.names[1:])

    # -- dynamics ------------------------------------------------------------------------

    def accel(
        self, t: float, q: np.ndarray, v: np.ndarray, u: np.ndarray | None = None
    ) -> np.ndarray:
        """``q'' = a(t, q, q') + u`` [rad/s^2], ``u`` the generalised control (M = I).

        Raises `GyroSingularity` when the acceleration is not finite, or θ left the
        interval of the guard (`interval`).
        """
        if self.interval is not None:
            self.interval(t, q)
        return self.group.accel(t, q, v, u)

    def unconstrained_accel(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``a = [F^gyro_m; F^gyro_i + T_i/I_i]`` (spec eq. 4.8)."""
        return self.group.accel(t, q, v)

    def jacobian(
        self, t: float, q: np.ndarray, v: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(dq''/dq, dq''/dq', dq''/dt)`` of the uncontrolled system, shapes (n+1, n+1),
        (n+1, n+1), (n+1,). The master row has only its diagonal entry."""
        return self.group.jacobian(t, q, v)

    def energy(self, q: np.ndarray, v: np.ndarray) -> float:
        """Energy-like diagnostic ``Σ I_i (θ_i'^2/2 + U_i) + V`` [J] (see `GyroGroup.energy`)."""
        return self.group.energy(q, v)

    def energies(self, q: np.ndarray, v: np.ndarray) -> dict[str, float]:
        """Kinetic, potential (gyroscopic + gravity + coupling) and total [J]."""
        gyros = self.group.gyros
        kinetic = float(np.sum(0.5 * gyros.inertia * v * v))
        potential = float(np.sum(gyros.inertia * gyros.potential(q)) + self.coupling.energy(q[1:]))
        return {'kinetic': kinetic, 'potential': potential, 'total': kinetic + potential}

    def power(self, t: float, q: np.ndarray, v: np.ndarray, u: np.ndarray | None = None) -> float:
        """``dE/dt`` [W] of the energy-like diagnostic: damping, forcing and control."""
        return self.group.power(t, q, v, u)

    def torques(self, u: np.ndarray) -> np.ndarray:
        """Physical torques ``I_i u_i`` [N m] of a generalised control ``u`` (n+1,)."""
        return self.inertia * np.asarray(u, dtype=float)

    # -- validation ----------------------------------------------------------------------

    def check_initial(
        self,
        q0: np.ndarray,
        v0: np.ndarray,
        field_of: Callable[[int], str] | None = None,
    ) -> None:
        """Refuse an initial state at a singularity or across θ = 0 (spec §3.1).

        Sleeping: every ``|θ0| < π``. Non-sleeping: every ``0 < |θ0| < π`` and all θ0 of
        one sign (θ = 0 is a barrier the synchronisation would have to cross).

        Parameters
        ----------
        q0, v0 : ndarray, shape (n+1,)
        field_of : callable ``index -> str``, optional
            Field name for the message of coordinate ``index`` (default ``q0``).

        Raises
        ------
        ValueError
            One line naming the field, the gyro and what is allowed.
        """
        q0 = np.asarray(q0, dtype=float)
        v0 = np.asarray(v0, dtype=float)
        label = field_of or (lambda index: 'q0')
        if q0.shape != (self.n,) or v0.shape != (self.n,):
            raise ValueError(
                f'`q0` and `v0` must hold {self.n} values (master + {self.n_slaves} slaves); '
                f'got {q0.size} and {v0.size}'
            )
        for index in range(self.n):
            if not (math.isfinite(q0[index]) and math.isfinite(v0[index])):
                raise ValueError(
                    f'`{label(index)}` of gyro `{self.names[index]}` must be finite; got '
                    f"θ0 = {q0[index]}, θ0' = {v0[index]}"
                )
        bad = self.group.gyros.is_singular(q0)
        if np.any(bad):
            index = int(np.flatnonzero(bad)[0])
            allowed = '0 < |θ0| < π' if self.form == NON_SLEEPING else '|θ0| < π'
            raise ValueError(
                f'`{label(index)}` of gyro `{self.names[index]}`: θ0 = {q0[index]} is at a '
                f'singularity of the {self.form} equations ({SINGULAR_AT[self.form]}); '
                f'allowed: {allowed}'
            )
        if self.form == NON_SLEEPING and np.any(np.sign(q0) != np.sign(q0[0])):
            index = int(np.flatnonzero(np.sign(q0) != np.sign(q0[0]))[0])
            raise ValueError(
                f'`{label(index)}` of gyro `{self.names[index]}`: θ0 = {q0[index]} is on the '
                f'other side of θ = 0 from the master (θ0 = {q0[0]}); all gyros of a '
                'non-sleeping run must start on the same side of the barrier'
            )

    def check_time_scale(
        self,
        q0: np.ndarray,
        v0: np.ndarray,
        duration: float,
        field_of: Callable[[int], str] | None = None,
    ) -> None:
        """Refuse a start whose motion is so fast that the run could not end (near a
        singularity the gyroscopic term grows like 1/δ^3 in the distance δ to it).

        The rate of gyro i is ``sqrt(Σ_j |dq''_i/dq_j|) + Σ_j |dq''_i/dq'_j|`` [1/s] at the
        start (the frequency of its linearised motion, a Gershgorin bound); an integrator
        needs at least one step per 1/rate, ``duration · rate`` steps in all.

        Raises
        ------
        ValueError
            One line naming the field and the gyro, the distance to the singularity, the
            time scale and the step count, when more than `MAX_STEPS` steps would be needed.
        """
        label = field_of or (lambda index: 'q0')
        dq, dv, _ = self.group.jacobian(0.0, np.asarray(q0, float), np.asarray(v0, float))
        with np.errstate(all='ignore'):
            rate = np.sqrt(np.abs(dq).sum(axis=1)) + np.abs(dv).sum(axis=1)
            steps = duration * rate
        too_many = ~(steps <= MAX_STEPS)  # a nan rate too
        if not too_many.any():
            return
        index = int(np.flatnonzero(too_many)[0])
        theta = float(q0[index])
        gap = math.pi - abs(theta)
        if self.form == NON_SLEEPING:
            gap = min(gap, abs(theta))
        raise ValueError(
            f'`{label(index)}` of gyro `{self.names[index]}`: θ0 = {theta!r} rad is {gap:.2g} '
            f'rad from a singularity of the {self.form} equations ({SINGULAR_AT[self.form]}): '
            f'the motion there has a time scale of {1.0 / rate[index]:.2g} s, '
            f'~{steps[index]:.2g} steps for the {duration:g} s run (at most {MAX_STEPS:.0e}); '
            'start farther from the singularity'
        )

    def guard(self, q0: np.ndarray) -> SingularityGuard:
        """The open θ interval each gyro started in, as a trajectory check (spec §3.1)."""
        return self.group.guard(q0)

    # -- capabilities (`ucm_dynamics.system.System`) -----------------------------------------

    def held_stepper(self, config):
        """The compiled sample-and-hold interval with this system's guard
        (`gyro.compiled.held_stepper`, DOP853)."""
        from ucm_dynamics.gyro.compiled import held_stepper

        return held_stepper(self, self.interval, config.rtol, config.atol)

    def compiled_accel(self, q0):
        """The uncontrolled gyros as numba code (`gyro.compiled`), guarded by the intervals
        of ``q0`` (`guard`)."""
        from ucm_dynamics.gyro import compiled
        from ucm_dynamics.system import CompiledAccel

        def refused(code, t, y):
            return GyroSingularity(self.names[code], t, y[code], self.form)

        params = compiled.kernel_params(self, None, np.asarray(q0, dtype=float))
        return CompiledAccel(
            'gyro', compiled._closed_loop, compiled._guard, params, tuple(compiled._SOURCES),
            refused,
        )  # fmt: skip

    def continuous_run(self, law, q0, v0, duration, config, record_period):
        """The compiled DOP853 closed loop (`gyro.compiled.simulate_fast`) for no control
        or the closed-form `SyncLaw`, as one segment; None otherwise."""
        from ucm_dynamics.gyro import compiled

        if config.method != 'DOP853' or not compiled.supports(self, law):
            return None
        return compiled.segments_fast(
            self, law, q0, v0, duration, config.rtol, config.atol, record_period
        )


@dataclass(frozen=True, eq=False)
class SingularityGuard:
    """Open interval ``(lo_i, hi_i)`` that gyro i must stay in; ``guard(t, q)`` checks it.

    An integration driver calls it on every accepted or recorded state: a trajectory that
    reaches a singularity (or jumps across the θ = 0 barrier) raises `GyroSingularity`
    with the gyro, the time and the value instead of running on with wrong numbers.
    """

    lo: np.ndarray
    hi: np.ndarray
    names: tuple[str, ...]
    form: str

    def violation(self, q: np.ndarray) -> int:
        """Index of the first gyro outside its interval (or not finite), -1 if none."""
        bad = ~((q > self.lo) & (q < self.hi))
        return int(np.argmax(bad)) if np.any(bad) else -1

    def __call__(self, t: float, q: np.ndarray) -> None:
        index = self.violation(np.asarray(q, dtype=float))
        if index >= 0:
            raise GyroSingularity(self.names[index], t, q[index], self.form)

"""Energy control of a lattice by the fundamental equation (lattice spec §2.5–2.6).

Objective: ``H(q, q') -> H* > 0``. The constraint ``Φ = H - H* = 0`` is stabilised as
``Φ' + γ Φ = 0`` and joined by "no control on unactuated masses", ``N (M q'' - F) = 0``
(eq. 3.12–3.15). With ``γ = α0 q_C'^T M_C q_C'`` (eq. 3.17) the UK force has the closed
form (eq. 3.18)::

    F_C = -α0 (H - H*) C^T C M q'

:func:`energy_control_force` evaluates the closed form; :func:`energy_control_force_uk`
builds ``A, b`` of eq. 3.15 and calls the general solver; they agree to round-off.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ucm_dynamics import constraints, fundamental
from ucm_dynamics.law import Law
from ucm_dynamics.system import System

SOLVERS = ('closed_form', 'uk')


def validate_actuators(actuators: Sequence[int], n: int) -> np.ndarray:
    """Check 0-based actuator indices; return them sorted as an int array."""
    idx = np.array(sorted(set(int(i) for i in actuators)), dtype=int)
    if idx.size == 0:
        raise ValueError('`actuators` must name at least one mass')
    if idx[0] < 0 or idx[-1] >= n:
        bad = idx[0] if idx[0] < 0 else idx[-1]
        raise ValueError(f'`actuators` must be masses 1..{n}; got mass {bad + 1}')
    return idx


def placement_is_sufficient(actuators: np.ndarray, n: int) -> bool:
    """Sufficient condition for global convergence (§2.6, App. F).

    True if the actuated set holds the first mass, the last mass, or two neighbours.
    """
    act = set(int(i) for i in actuators)
    return 0 in act or (n - 1) in act or any(i + 1 in act for i in act)


def placement_message(actuators: np.ndarray, n: int) -> str:
    names = ', '.join(f'm{i + 1}' for i in actuators)
    return (
        f'`control.actuators` = {{{names}}} does not meet the sufficient condition for '
        f'H -> H* (it needs m1, m{n}, or two neighbouring masses); set '
        '`control.insist: true` to run it anyway'
    )


@dataclass(frozen=True)
class EnergyLaw(Law):
    """Energy-control law ``u = law(t, q, v)`` for one lattice (pure).

    Parameters
    ----------
    lattice : Lattice
        The lattice's `System` (`ucm_dynamics.lattice.model.Lattice`).
    h_star : float
        Target energy H* [J], > 0.
    alpha0 : float
        Gain α0 [1/(J·s)], > 0 (eq. 3.17).
    actuators : ndarray of int
        0-based indices of the actuated masses.
    solver : {'closed_form', 'uk'}
        Closed form (eq. 3.18) or the general fundamental equation with A, b of eq. 3.15.
    """

    lattice: System
    h_star: float
    alpha0: float
    actuators: np.ndarray
    solver: str = 'closed_form'

    def __post_init__(self) -> None:
        if not (np.isfinite(self.h_star) and self.h_star > 0):
            raise ValueError(f'`control.h_star` must be positive [J]; got {self.h_star}')
        if not (np.isfinite(self.alpha0) and self.alpha0 > 0):
            raise ValueError(f'`control.alpha0` must be positive; got {self.alpha0}')
        if self.solver not in SOLVERS:
            raise ValueError(f'`control.solver` must be one of {SOLVERS}; got {self.solver!r}')
        idx = validate_actuators(self.actuators, self.lattice.n)
        idx.setflags(write=False)
        object.__setattr__(self, 'actuators', idx)

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        if self.solver == 'uk':
            return energy_control_force_uk(
                self.lattice, q, v, self.h_star, self.alpha0, self.actuators
            )
        return energy_control_force(self.lattice, q, v, self.h_star, self.alpha0, self.actuators)

    def batch(
        self, t: np.ndarray, q: np.ndarray, v: np.ndarray, energies: dict | None = None
    ) -> np.ndarray:
        """The law at k states at once: ``t`` (k,), ``q, v`` (k, n) -> (k, n) [N].

        Row i is bit for bit ``self(t[i], q[i], v[i])`` (the closed form is evaluated over
        the batch, the UK solve state by state). `energies`: the lattice's energy view of
        these states (`Lattice.energies` of the batch), if already computed: its
        ``'total'`` is the H of eq. 3.18.
        """
        if self.solver == 'uk':
            return np.array([self(ti, qi, vi) for ti, qi, vi in zip(t, q, v, strict=True)])
        h = None if energies is None else energies['total']
        return energy_control_force(
            self.lattice, q, v, self.h_star, self.alpha0, self.actuators, energy=h
        )


def energy_control_force(
    lattice: System,
    q: np.ndarray,
    v: np.ndarray,
    h_star: float,
    alpha0: float,
    actuators: np.ndarray,
    energy=None,
) -> np.ndarray:
    """Closed-form energy control ``F_C = -α0 (H - H*) C^T C M q'`` [N] (eq. 3.18).

    ``q, v`` of shape (n,), or (k, n) for k states at once (-> (k, n)); ``energy``: H(q, q')
    [J] if known (default ``lattice.energy(q, v)``).
    """
    force = np.zeros_like(v)
    h = lattice.energy(q, v) if energy is None else energy
    gain = -alpha0 * (h - h_star)
    if v.ndim > 1:
        gain = gain[:, None]
    force[..., actuators] = gain * lattice.masses[actuators] * v[..., actuators]
    return force


def energy_constraint_matrices(
    lattice: System,
    q: np.ndarray,
    v: np.ndarray,
    h_star: float,
    alpha0: float,
    actuators: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """``A`` ((n-k+1)×n) and ``b`` of eq. 3.15 with ``γ = α0 q_C'^T M_C q_C'`` (3.17).

    The rows come from the constraint library: the stabilised energy constraint plus
    "no control on the unactuated masses", evaluated at this state.
    """
    mass = lattice.mass(q).factorised
    force = lattice.applied_force(0.0, q, v)
    objective = constraints.energy_control_constraints(
        lattice.energy(q, v), force, mass, h_star, alpha0, actuators
    )
    return constraints.stack(objective, 0.0, q, v)


def energy_control_force_uk(
    lattice: System,
    q: np.ndarray,
    v: np.ndarray,
    h_star: float,
    alpha0: float,
    actuators: np.ndarray,
) -> np.ndarray:
    """Energy control from the general fundamental equation (spec §1.3 with eq. 3.15)."""
    A, b = energy_constraint_matrices(lattice, q, v, h_star, alpha0, actuators)
    a = lattice.accel(0.0, q, v)
    return fundamental.uk_force(A, b, a, lattice.mass(q)).force

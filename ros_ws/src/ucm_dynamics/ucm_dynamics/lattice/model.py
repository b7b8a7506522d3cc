"""Inhomogeneous nonlinear lattice: n masses on a line joined by nonlinear springs.

Equations of motion (lattice spec §2.3, thesis eq. 3.4–3.10)::

    m_i q_i'' = f_i(q_{i+1} - q_i) - f_{i-1}(q_i - q_{i-1}) + u_i,    i = 1..n

with ``q_0 ≡ 0`` (left wall), ``q_{n+1} ≡ 0`` (fixed-fixed, n+1 springs) or spring n
removed (fixed-free, n springs). Energy (§2.4, eq. 3.3)::

    H(q, q') = Σ ½ m_i q_i'^2 + Σ_springs u_i(q_{i+1} - q_i)

The model is pure: a frozen dataclass of parameters and stateless functions of (q, q'),
the lattice's `ucm_dynamics.system.System` (M = diag(m), F the spring forces), with the
compiled DOP853 runs as capabilities (`held_stepper`, `continuous_run`). The spring laws
are `springs.spring`, which the compiled runs compile.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ucm_dynamics.lattice import springs
from ucm_dynamics.system import MassOperator, System

BOUNDARIES = ('fixed-fixed', 'fixed-free')


def _as_spring_array(name: str, value, count: int) -> np.ndarray:
    arr = np.array(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(count, float(arr))
    if arr.shape != (count,):
        raise ValueError(f'`{name}` must be a scalar or a list of {count} values; got {arr.size}')
    if not np.all(np.isfinite(arr)):
        raise ValueError(f'`{name}` must be finite')
    return arr


@dataclass(frozen=True, eq=False)
class Lattice(System):
    """Parameters of an n-mass lattice.

    Parameters
    ----------
    masses : ndarray, shape (n,)
        Masses m_i [kg], positive.
    kinds : ndarray of int, shape (s,)
        Spring family per spring (0..6, see :mod:`.springs`); ``s = n + 1``
        (fixed-fixed) or ``n`` (fixed-free).
    a, b : ndarray, shape (s,)
        Spring parameters, positive (``b`` unused by kinds 0, 2, 4).
    boundary : {'fixed-fixed', 'fixed-free'}
    """

    masses: np.ndarray
    kinds: np.ndarray
    a: np.ndarray
    b: np.ndarray
    boundary: str = 'fixed-fixed'
    _groups: tuple = field(init=False, repr=False)
    _mass: MassOperator = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if self.boundary not in BOUNDARIES:
            raise ValueError(f'`boundary` must be one of {BOUNDARIES}; got {self.boundary!r}')
        masses = np.array(self.masses, dtype=float).ravel()
        n = masses.size
        if n < 1:
            raise ValueError('`masses` must hold at least one mass')
        if not np.all(np.isfinite(masses) & (masses > 0)):
            bad = int(np.argmax(~(np.isfinite(masses) & (masses > 0))))
            raise ValueError(f'`masses` must be positive [kg]; mass {bad + 1} is {masses[bad]}')
        count = n + 1 if self.boundary == 'fixed-fixed' else n
        kinds = np.array(self.kinds).ravel()
        if kinds.size == 1:
            kinds = np.full(count, kinds[0])
        if kinds.shape != (count,) or not np.all(np.isin(kinds, springs.KINDS)):
            raise ValueError(
                f'`kinds` must be a kind in 0..6 or a list of {count} of them; got {kinds}'
            )
        kinds = kinds.astype(int)
        a = _as_spring_array('a', self.a, count)
        b = _as_spring_array('b', self.b, count)
        if np.any(a <= 0):
            bad = int(np.argmax(a <= 0))
            raise ValueError(f'`a` must be positive; spring {bad} has a = {a[bad]}')
        needs_b = ~np.isin(kinds, springs.SINGLE_PARAMETER_KINDS)
        if np.any(needs_b & (b <= 0)):
            bad = int(np.argmax(needs_b & (b <= 0)))
            raise ValueError(f'`b` must be positive; spring {bad} has b = {b[bad]}')
        # spring index groups per kind, so each family is evaluated vectorised
        groups = tuple(
            (int(k), np.flatnonzero(kinds == k), a[kinds == k], b[kinds == k])
            for k in np.unique(kinds)
        )
        for name, value in (('masses', masses), ('kinds', kinds), ('a', a), ('b', b)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        object.__setattr__(self, '_groups', groups)
        object.__setattr__(self, '_mass', MassOperator.diagonal(masses))

    @property
    def n(self) -> int:
        """Number of moving masses (degrees of freedom)."""
        return self.masses.size

    @property
    def names(self) -> tuple[str, ...]:
        """``m1`` ... ``mn``."""
        return tuple(f'm{i + 1}' for i in range(self.n))

    def mass(self, q: np.ndarray) -> MassOperator:
        """M = diag(m_i) [kg] (constant)."""
        return self._mass

    def applied_force(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The spring forces `force` (q) [N]."""
        return self.force(q)

    @property
    def spring_count(self) -> int:
        return self.kinds.size

    def stretches(self, q: np.ndarray) -> np.ndarray:
        """Spring stretches ``x_i = q_{i+1} - q_i`` [m], shape (s,), walls at 0.

        ``q`` may also be a batch of states, shape (k, n) -> (k, s) (row by row the same
        numbers). The differences are written in place, the walls' as ``q_1 - 0`` and
        ``0 - q_n`` exactly (the numbers of ``np.diff`` of the padded positions, -0.0 too).
        """
        n = q.shape[-1]
        x = np.empty((*q.shape[:-1], self.spring_count))
        x[..., 0] = q[..., 0]  # q_1 - 0 is q_1 itself, -0.0 included
        np.subtract(q[..., 1:], q[..., :-1], out=x[..., 1:n])
        if self.boundary == 'fixed-fixed':
            np.subtract(0.0, q[..., -1], out=x[..., n])
        return x

    def tensions(self, q: np.ndarray) -> np.ndarray:
        """Spring tensions ``f_i(x_i)`` [N], shape (s,)."""
        x = self.stretches(q)
        if len(self._groups) == 1:
            kind, _, a, b = self._groups[0]
            return springs.spring(kind, a, b, x, potential=False)[0]
        s = np.empty_like(x)
        for kind, index, a, b in self._groups:
            s[index] = springs.spring(kind, a, b, x[index], potential=False)[0]
        return s

    def force(self, q: np.ndarray) -> np.ndarray:
        """Spring force on each mass ``F_i = f_i - f_{i-1}`` [N], shape (n,) (§2.3)."""
        s = self.tensions(q)
        if self.boundary == 'fixed-fixed':
            return s[1:] - s[:-1]
        force = -s
        force[:-1] += s[1:]
        return force

    def potential_energy(self, q: np.ndarray) -> float:
        """Total spring energy ``Σ u_i(x_i)`` [J]; a batch of states (k, n) -> (k,)."""
        x = self.stretches(q)
        total = 0  # the family sums added in order, as ``sum`` of them would
        for kind, index, a, b in self._groups:
            # one family is every spring: no gather; a batch's rows made contiguous so
            # that numpy sums each pairwise, as it sums one state
            terms = springs.spring(
                kind, a, b, x if len(self._groups) == 1 else x[..., index], tension=False
            )[1]
            total = total + np.add.reduce(np.ascontiguousarray(terms), axis=-1)
        return float(total) if x.ndim == 1 else total

    def kinetic_energy(self, v: np.ndarray) -> float:
        """``Σ ½ m_i q_i'^2`` [J]; a batch of velocities (k, n) -> (k,).

        Summed by numpy's pairwise sum over each contiguous row (not a BLAS dot): a batch
        rounds exactly as the single states.
        """
        total = 0.5 * np.add.reduce(self.masses * (v * v), axis=-1)
        return float(total) if v.ndim == 1 else total

    def energy(self, q: np.ndarray, v: np.ndarray) -> float:
        """Total energy H(q, q') [J] (eq. 3.3); batches as `energies`."""
        return self.kinetic_energy(v) + self.potential_energy(q)

    def energies(self, q: np.ndarray, v: np.ndarray) -> dict[str, float]:
        """Kinetic, potential and total energy [J]: the plant's energy diagnostic.

        For a batch of states ``q, v`` of shape (k, n) the values are (k,) arrays, row i
        bit for bit the single-state values of state i (the embedded run's block writer).
        """
        kinetic = self.kinetic_energy(v)
        potential = self.potential_energy(q)
        return {'kinetic': kinetic, 'potential': potential, 'total': kinetic + potential}

    def accel(self, t: float, q: np.ndarray, v: np.ndarray, u: np.ndarray | None = None):
        """Acceleration ``q'' = M^-1 (F(q) + u)`` [m/s²]; ``u`` is the control force [N]."""
        force = self.force(q)
        if u is not None:
            force = force + u
        return force / self.masses

    def held_stepper(self, config):
        """The compiled sample-and-hold interval (`lattice.compiled.held_stepper`, DOP853)."""
        from ucm_dynamics.lattice.compiled import held_stepper

        return held_stepper(self, config.rtol, config.atol)

    def compiled_accel(self, q0):
        """The uncontrolled lattice as numba code (`lattice.compiled`; no guard)."""
        from ucm_dynamics import compiled_dop853
        from ucm_dynamics.lattice import compiled
        from ucm_dynamics.system import CompiledAccel

        def refused(code, t, y):  # no guard: never called
            return RuntimeError(f'the lattice state was refused at t = {t:.9g} s')

        params = compiled.kernel_params(self, None)
        sources = compiled.SOURCES
        return CompiledAccel(
            'lattice', compiled._rhs_t, compiled_dop853.no_guard, params, sources, refused
        )

    def continuous_run(self, law, q0, v0, duration, config, record_period):
        """The compiled DOP853 closed loop (`lattice.compiled.iter_energy_control_dop853`:
        scipy's steps, segments as it goes) for no control or the closed-form energy law;
        None otherwise."""
        from ucm_dynamics.lattice import compiled

        kernel_law = None if law is None or law.is_zero else law
        if config.method != 'DOP853' or not compiled.supports(kernel_law):
            return None
        return compiled.iter_energy_control_dop853(
            self, kernel_law, q0, v0, duration, config.rtol, config.atol, record_period
        )


def draw_toda_lattice(rng: np.random.Generator, n: int, boundary: str) -> dict:
    """Random inhomogeneous Toda lattice by the spec's seeded draw convention (§5.3).

    Draws ``a ~ U(1.5, 2.5, n+1)``, then ``b ~ U(0.5, 1.5, n+1)``, then
    ``m ~ U(0.5, 1.5, n)``; a fixed-free lattice uses the first n springs.
    """
    a = rng.uniform(1.5, 2.5, n + 1)
    b = rng.uniform(0.5, 1.5, n + 1)
    m = rng.uniform(0.5, 1.5, n)
    count = n + 1 if boundary == 'fixed-fixed' else n
    return {'masses': m, 'kinds': np.full(count, springs.TODA), 'a': a[:count], 'b': b[:count]}


def draw_mixed_lattice(
    rng: np.random.Generator, n: int, boundary: str, mass_range=(0.5, 1.5)
) -> dict:
    """Random lattice with a random family per spring (Example 6, spec §5.3).

    ``kinds = rng.integers(0, 7, n+1)``, then ``a, b ~ U(0.5, 1.5)`` (each n+1), then the
    masses ``~ U(mass_range)`` (n).
    """
    kinds = rng.integers(0, 7, n + 1)
    a = rng.uniform(0.5, 1.5, n + 1)
    b = rng.uniform(0.5, 1.5, n + 1)
    m = rng.uniform(mass_range[0], mass_range[1], n)
    count = n + 1 if boundary == 'fixed-fixed' else n
    return {'masses': m, 'kinds': kinds[:count], 'a': a[:count], 'b': b[:count]}

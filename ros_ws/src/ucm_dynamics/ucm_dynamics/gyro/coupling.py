"""Torsional couplings between slave gyros (spec lattice_and_gyros.md §3.2, eq. 4.3-4.19).

Every coupling is a potential ``V(Δ)`` of the angle difference ``Δ = θ_j - θ_i`` (i < j)
with force ``F(Δ) = V'(Δ)`` (`dynamics.bond_force`, which the compiled runs compile too):

=============  ================================  ====================  ==========
type           V(Δ)                              F(Δ) = V'(Δ)          parameters
=============  ================================  ====================  ==========
sine           κ (1 - cos Δ)                     κ sin Δ               κ
toda           (a/b) e^{bΔ} - a Δ - a/b          a (e^{bΔ} - 1)        a, b (b ≠ 0)
linear         κ Δ^2 / 2                         κ Δ                   κ
linear_cubic   f Δ^2/2 + g Δ^4/4                 f Δ + g Δ^3           f, g
=============  ================================  ====================  ==========

(``harmonic`` is accepted for ``sine``.)

**Sign convention (antisymmetry).** For a bond (i, j) with i < j, ``F_ij = F(θ_j - θ_i)`` is
the torque gyro j exerts on gyro i, and gyro i exerts ``F_ji = -F_ij`` on gyro j (Newton's
third law). For an asymmetric law such as Toda, ``F_ji = -a(e^{b(θ_j - θ_i)} - 1)``, which is
not ``a(e^{b(θ_i - θ_j)} - 1)``. Hence ``T_i = -∂V/∂θ_i``, the total torque is zero and the
coupling is conservative.

**Layouts.** A chain couples slave i to slave i+1 (free-free: no bond to the master or to
ground). The general layout is a symmetric incidence matrix with a zero diagonal whose
nonzero entry ``Γ_ij = k`` selects the k-th (1-based) law of a list of types and parameter
sets, so that one matrix can mix several laws (Example 2 mixes four). The master is never
coupled: a matrix over master and slaves is accepted only with a zero master row.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ucm_dynamics.gyro import dynamics
from ucm_dynamics.gyro.dynamics import LINEAR, SINE, TODA

TYPES = ('sine', 'toda', 'linear', 'linear_cubic')
ALIASES = {'harmonic': 'sine'}
#: parameter names of each law, in order
TYPE_PARAMETERS = {
    'sine': ('kappa',),
    'toda': ('a', 'b'),
    'linear': ('kappa',),
    'linear_cubic': ('f', 'g'),
}


def law_potential(code: int, delta: np.ndarray, p1: np.ndarray, p2: np.ndarray) -> np.ndarray:
    """``V(Δ)`` [J] of the law ``code``, zero at Δ = 0."""
    if code == SINE:
        s = np.sin(0.5 * delta)
        return 2.0 * p1 * s * s  # κ (1 - cos Δ) without the cancellation
    if code == TODA:
        return (p1 / p2) * np.expm1(p2 * delta) - p1 * delta
    d2 = delta * delta
    if code == LINEAR:
        return 0.5 * p1 * d2
    return d2 * (0.5 * p1 + 0.25 * p2 * d2)


@dataclass(frozen=True)
class Bond:
    """One coupled pair: 0-based gyro indices ``i < j``, a law and its parameters."""

    i: int
    j: int
    type: str
    params: tuple[float, ...]

    @property
    def code(self) -> int:
        return TYPES.index(self.type)


def _law(type_name, params, where: str) -> tuple[str, tuple[float, ...]]:
    """Validate one law: a known type and the right number of finite parameters."""
    if not isinstance(type_name, str):
        raise ValueError(f'`{where}` type must be a string; got {type_name!r}')
    name = ALIASES.get(type_name, type_name)
    if name not in TYPES:
        raise ValueError(
            f'`{where}` type must be one of {", ".join(TYPES)} (or harmonic); got {type_name!r}'
        )
    names = TYPE_PARAMETERS[name]
    if isinstance(params, int | float) and not isinstance(params, bool):
        params = [params]
    try:
        values = tuple(float(p) for p in params)
    except (TypeError, ValueError):
        raise ValueError(
            f'`{where}` parameters of a {name} coupling must be {len(names)} numbers '
            f'[{", ".join(names)}]; got {params!r}'
        ) from None
    if len(values) != len(names):
        raise ValueError(
            f'`{where}` parameters of a {name} coupling must be {len(names)} numbers '
            f'[{", ".join(names)}]; got {len(values)}'
        )
    if not all(np.isfinite(values)):
        raise ValueError(f'`{where}` parameters must be finite; got {list(values)}')
    if name == 'toda' and values[1] == 0.0:
        raise ValueError(f'`{where}` Toda parameter b must be nonzero (b -> 0 is linear)')
    return name, values


@dataclass(frozen=True, eq=False)
class Coupling:
    """A set of bonds between n gyros; evaluated vectorised per law.

    Parameters
    ----------
    n : int
        Number of gyros it acts on.
    bonds : tuple of Bond
        Each with ``0 <= i < j < n``; no pair twice.
    """

    n: int
    bonds: tuple[Bond, ...] = ()
    _groups: tuple = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if int(self.n) < 1:
            raise ValueError(f'`n` must be >= 1 gyros; got {self.n}')
        object.__setattr__(self, 'n', int(self.n))
        bonds = tuple(self.bonds)
        seen = set()
        for bond in bonds:
            if not (0 <= bond.i < bond.j < self.n):
                raise ValueError(
                    f'`bonds`: a bond needs 0 <= i < j < {self.n}; got ({bond.i}, {bond.j})'
                )
            if (bond.i, bond.j) in seen:
                raise ValueError(f'`bonds`: pair ({bond.i}, {bond.j}) appears twice')
            seen.add((bond.i, bond.j))
            _law(bond.type, bond.params, 'bonds')
        groups = []
        for code, name in enumerate(TYPES):
            members = [b for b in bonds if b.type == name]
            if not members:
                continue
            width = len(TYPE_PARAMETERS[name])
            p1 = np.array([b.params[0] for b in members])
            p2 = np.array([b.params[1] if width > 1 else 0.0 for b in members])
            i = np.array([b.i for b in members], dtype=np.int64)
            j = np.array([b.j for b in members], dtype=np.int64)
            for array in (p1, p2, i, j):
                array.setflags(write=False)
            groups.append((code, i, j, p1, p2))
        object.__setattr__(self, 'bonds', bonds)
        object.__setattr__(self, '_groups', tuple(groups))

    # -- constructors --------------------------------------------------------------------

    @classmethod
    def none(cls, n: int) -> Coupling:
        """No bonds."""
        return cls(n, ())

    @classmethod
    def chain(
        cls,
        n: int,
        types: str | Sequence[str],
        params: Sequence[Sequence[float]] | Sequence[float],
        *,
        prefix: str = 'coupling',
    ) -> Coupling:
        """Nearest-neighbour chain ``(0, 1), (1, 2), ..., (n-2, n-1)`` (spec §3.2).

        Parameters
        ----------
        n : int
            Number of gyros.
        types : str or sequence of str
            One law for every bond, or one per bond (n - 1).
        params : sequence
            One parameter set for every bond, or one per bond (n - 1 lists). A flat list of
            numbers for a one-parameter law gives one value per bond (``[2, 1.5, 2.5]``).
        prefix : str
            Field prefix for error messages (``{prefix}.types``, ``{prefix}.params``).
        """
        count = n - 1
        if count <= 0:
            return cls.none(max(n, 1))
        type_list = [types] if isinstance(types, str) else list(types)
        if len(type_list) not in (1, count):
            raise ValueError(
                f'`{prefix}.types` must name one law or one per bond ({count}); '
                f'got {len(type_list)}'
            )
        param_list = list(params)
        flat = all(isinstance(p, int | float) and not isinstance(p, bool) for p in param_list)
        if flat:
            if len(param_list) == count and all(
                len(TYPE_PARAMETERS[ALIASES.get(t, t)]) == 1
                for t in type_list
                if isinstance(t, str) and ALIASES.get(t, t) in TYPES
            ):
                param_list = [[p] for p in param_list]
            else:
                param_list = [param_list]
        if len(param_list) not in (1, count):
            raise ValueError(
                f'`{prefix}.params` must hold one parameter set or one per bond ({count}); '
                f'got {len(param_list)}'
            )
        bonds = []
        for k in range(count):
            type_name = type_list[k if len(type_list) > 1 else 0]
            p = param_list[k if len(param_list) > 1 else 0]
            name, values = _law(type_name, p, f'{prefix}.params[{k}]')
            bonds.append(Bond(k, k + 1, name, values))
        return cls(n, tuple(bonds))

    @classmethod
    def from_incidence(
        cls,
        matrix: Sequence[Sequence[float]],
        types: Sequence[str],
        params: Sequence[Sequence[float]],
        n: int,
        *,
        prefix: str = 'coupling',
    ) -> Coupling:
        """General coupling by a labelled incidence matrix (spec §3.2, eq. 4.16).

        Parameters
        ----------
        matrix : (n, n) nested sequence of non-negative integers
            Symmetric with a zero diagonal over the n slaves; ``Γ_ij = k > 0`` couples
            i and j by law k (1-based into `types`/`params`). An (n+1, n+1) matrix with the
            master first is accepted if its master row and column are zero.
        types : sequence of str
            Law k's type.
        params : sequence of sequences
            Law k's parameters.
        n : int
            Number of slaves.
        prefix : str
            Field prefix for error messages.

        Raises
        ------
        ValueError
            Not square, wrong size, non-integer or negative entries, asymmetric, nonzero
            diagonal, a bond to the master, a label without a law or a law never used.
        """
        where = f'{prefix}.incidence'
        try:
            rows = [list(row) for row in matrix]
        except TypeError:
            raise ValueError(f'`{where}` must be a list of rows (a square matrix)') from None
        size = len(rows)
        if size == 0 or any(len(row) != size for row in rows):
            raise ValueError(
                f'`{where}` must be square ({n}x{n} over the slaves); got rows of lengths '
                f'{[len(row) for row in rows]}'
            )
        try:
            gamma = np.array(rows, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(
                f'`{where}` entries must be numbers (law labels 0, 1, 2, ...)'
            ) from None
        if not np.all(np.isfinite(gamma)) or np.any(gamma < 0) or np.any(gamma != np.round(gamma)):
            raise ValueError(
                f'`{where}` entries must be non-negative integers: 0 (no bond) or the 1-based '
                'label of a law in `types`/`params`'
            )
        if not np.array_equal(gamma, gamma.T):
            i, j = np.argwhere(gamma != gamma.T)[0]
            raise ValueError(
                f'`{where}` must be symmetric; entry ({i + 1}, {j + 1}) = {gamma[i, j]:g} but '
                f'({j + 1}, {i + 1}) = {gamma[j, i]:g}'
            )
        if np.any(np.diag(gamma) != 0):
            i = int(np.flatnonzero(np.diag(gamma))[0])
            raise ValueError(
                f'`{where}` must have a zero diagonal (no self-coupling); entry '
                f'({i + 1}, {i + 1}) is {gamma[i, i]:g}'
            )
        if size == n + 1:
            if np.any(gamma[0] != 0):
                j = int(np.flatnonzero(gamma[0])[0])
                raise ValueError(
                    f'`{where}` couples the master to slave {j}; the master must stay '
                    'uncoupled (give the matrix over the slaves only)'
                )
            gamma = gamma[1:, 1:]
        elif size != n:
            raise ValueError(f'`{where}` must be {n}x{n} (over the {n} slaves); got {size}x{size}')
        type_list = [types] if isinstance(types, str) else list(types)
        param_list = list(params)
        if len(param_list) != len(type_list):
            raise ValueError(
                f'`{prefix}.params` must hold one parameter set per law in `{prefix}.types` '
                f'({len(type_list)}); got {len(param_list)}'
            )
        labels = sorted({int(k) for k in gamma[np.triu_indices(n, 1)] if k > 0})
        if labels and labels[-1] > len(type_list):
            raise ValueError(
                f'`{where}` uses law label {labels[-1]} but `{prefix}.types` has only '
                f'{len(type_list)} laws'
            )
        unused = sorted(set(range(1, len(type_list) + 1)) - set(labels))
        if unused:
            raise ValueError(
                f'`{prefix}.types` law {unused[0]} is not used by any entry of `{where}`'
            )
        laws = [
            _law(t, p, f'{prefix}.params[{k}]')
            for k, (t, p) in enumerate(zip(type_list, param_list, strict=True))
        ]
        bonds = []
        for i in range(n):
            for j in range(i + 1, n):
                label = int(gamma[i, j])
                if label:
                    name, values = laws[label - 1]
                    bonds.append(Bond(i, j, name, values))
        return cls(n, tuple(bonds))

    def embedded(self, offset: int, total: int) -> Coupling:
        """The same bonds with every index shifted by ``offset`` in a set of ``total`` gyros."""
        if offset < 0 or offset + self.n > total:
            raise ValueError(f'`offset` {offset} does not fit {self.n} gyros into {total}')
        return Coupling(
            total, tuple(Bond(b.i + offset, b.j + offset, b.type, b.params) for b in self.bonds)
        )

    # -- evaluation ----------------------------------------------------------------------

    def incidence(self) -> np.ndarray:
        """The 0/1 incidence matrix Γ, (n, n)."""
        gamma = np.zeros((self.n, self.n), dtype=int)
        for b in self.bonds:
            gamma[b.i, b.j] = gamma[b.j, b.i] = 1
        return gamma

    def torques(self, theta: np.ndarray) -> np.ndarray:
        """Coupling torque on each gyro ``T_i = Σ_j Γ_ij F_ij`` [N m], shape (n,)."""
        out = np.zeros(self.n)
        for code, i, j, p1, p2 in self._groups:
            force = dynamics.bond_force(code, p1, p2, theta[j] - theta[i])[0]
            out += np.bincount(i, force, self.n) - np.bincount(j, force, self.n)
        return out

    def stiffness(self, theta: np.ndarray) -> np.ndarray:
        """``∂T_a/∂θ_b`` [N m/rad], shape (n, n): symmetric, rows sum to zero."""
        out = np.zeros((self.n, self.n))
        for code, i, j, p1, p2 in self._groups:
            slope = dynamics.bond_force(code, p1, p2, theta[j] - theta[i])[1]
            np.add.at(out, (i, i), -slope)
            np.add.at(out, (j, j), -slope)
            np.add.at(out, (i, j), slope)
            np.add.at(out, (j, i), slope)
        return out

    def energy(self, theta: np.ndarray) -> float:
        """Total coupling energy ``Σ_bonds V(θ_j - θ_i)`` [J]."""
        return float(
            sum(
                np.sum(law_potential(code, theta[j] - theta[i], p1, p2))
                for code, i, j, p1, p2 in self._groups
            )
        )

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Flat bond arrays ``(i, j, code, p1, p2)`` (int64, int64, int64, float, float)."""
        i = np.array([b.i for b in self.bonds], dtype=np.int64)
        j = np.array([b.j for b in self.bonds], dtype=np.int64)
        code = np.array([b.code for b in self.bonds], dtype=np.int64)
        p1 = np.array([b.params[0] for b in self.bonds], dtype=float)
        p2 = np.array([b.params[1] if len(b.params) > 1 else 0.0 for b in self.bonds])
        return i, j, code, p1, p2

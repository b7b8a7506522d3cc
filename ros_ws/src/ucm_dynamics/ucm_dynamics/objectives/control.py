"""The Udwadia-Kalaba force of a written objective on any plant (spec §1.3, eq. 2.6-2.7).

A plant ``M(q) q'' = F(t, q, q') + F_C``, unconstrained acceleration ``a = M^-1 F``, with the
objective's rows ``A q'' = b``. When only the coordinates ``S_C`` are actuated, the others get
the no-control rows of the thesis, ``N M q'' = N F`` (`ucm_dynamics.constraints`), held
exactly: the force is ``F_C = S_C^T u`` and ``u`` is the least-effort solution of the
objective alone, by `ucm_dynamics.fundamental.uk_force`::

    all actuated        F_C = M^(1/2) (A M^(-1/2))^+ (b - A a)          (form 1; form 2,
                                                                          `uk_force_gram`, for
                                                                          an operator M)
    diagonal M          u = M_C^(1/2) (A_C M_C^(-1/2))^+ (b - A a)      (a sub-plant)
    any M               u = W^(-1/2) (B W^(-1/2))^+ (b - A a),  B = A M^-1 S_C^T,
                        W = S_C M^-1 S_C^T                               (weighted form)

The three minimise Gauss's ``F_C^T M^-1 F_C`` over the forces on ``S_C`` that satisfy the
rows, which is the force of the stacked rows ``[A; N M] q'' = [b; N F]`` whenever the rows
are consistent. Rows that contradict each other are legal: ``A q'' = b`` holds in least
squares (the no-control rows still exactly), the residual ``||A q'' - b||`` is kept
(`ObjectiveLaw.max_residual`) and said once, as a ``[ucm] warning:`` line on stderr
(`contradictory_rows`).

Given the plant's `ucm_dynamics.system.System` with a compiled right-hand side
(`System.compiled_accel`) and a constant diagonal mass, the continuous run and the
recorded samples run in compiled code (`ucm_dynamics.objectives.compiled`); the single
samples of the nodes and of sample-and-hold runs take `solve` (the rows by one call of
their tape, the force by numpy), the same code in every process.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
import math
import sys

import numpy as np

from ucm_dynamics import fundamental
from ucm_dynamics.fundamental import MassMatrix
from ucm_dynamics.law import Law
from ucm_dynamics.objectives.derivation import Objective, ObjectiveError

__all__ = ['ObjectiveLaw', 'actuated_indices', 'contradictory_rows']

#: a residual above this fraction of ``1 + ||b|| + ||A a||`` means contradictory rows
#: (round-off stays near eps; a real contradiction is of the order of the rows' values)
RESIDUAL_TOLERANCE = 1e-8


def contradictory_rows(t: float, residual: float) -> str:
    """The warning line for rows that contradict each other (at `t`, `residual`)."""
    return (
        f'[ucm] warning: the objective rows contradict each other at t = {t:.6g} s: the '
        f"control is the least-squares force, ||A q'' - b|| = {residual:.3g} "
        '(the uk_residual row of /objective/constraint_error)'
    )


def actuated_indices(
    actuated: Sequence[str] | None, names: Sequence[str], where: str
) -> np.ndarray:
    """0-based indices of the coordinates named in `actuated` (None: all), sorted.

    ObjectiveError naming `where` and the closest names for a name that is not a coordinate.
    """
    from ucm_dynamics.objectives.expressions import closest

    if actuated is None:
        return np.arange(len(names))
    if isinstance(actuated, str) or not all(isinstance(a, str) for a in actuated):
        raise ObjectiveError(f'`{where}` must be a list of coordinate names, got {actuated!r}')
    index = {name: i for i, name in enumerate(names)}
    out = []
    for name in actuated:
        if name not in index:
            raise ObjectiveError(
                f'`{where}`: {name!r} is not a coordinate of this plant{closest(name, names)}'
            )
        out.append(index[name])
    if not out:
        raise ObjectiveError(f'`{where}` must name at least one coordinate (or be left out)')
    if len(set(out)) != len(out):
        raise ObjectiveError(f'`{where}` names a coordinate twice')
    return np.array(sorted(out), dtype=int)


@dataclass(frozen=True, eq=False)
class ObjectiveLaw(Law):
    """``u = law(t, q, v)``: the UK force of an objective on a plant.

    Parameters
    ----------
    objective : Objective
        The rows ``A q'' = b``.
    mass : callable ``q -> mass operator``
        ``M(q)``: a plant's `ucm_dynamics.system.MassOperator` (``System.mass``) or a
        `MassMatrix`.
    accel : callable ``(t, q, v) -> ndarray (n,)``
        The unconstrained acceleration ``a = M^-1 F`` [m/s^2] (generalised).
    actuated : ndarray of int
        0-based coordinates the control may push; the others get the no-control rows.
    constant_mass : bool
        `mass` returns one operator whatever q: with a constant A, the force is then a
        constant linear map of ``b - A a``, formed once (`_linear_map`).
    plant : System, optional
        The plant whose `mass` and `accel` these are: its compiled acceleration
        (`System.compiled_accel`) runs the continuous loop and the recorded samples in
        compiled code (module docstring).
    """

    objective: Objective
    mass: Callable[[np.ndarray], object]
    accel: Callable[[float, np.ndarray, np.ndarray], np.ndarray]
    actuated: np.ndarray
    constant_mass: bool = False
    plant: object = None
    unactuated: np.ndarray = field(init=False, repr=False)
    _seen: dict = field(init=False, repr=False, default_factory=dict)

    def __post_init__(self) -> None:
        actuated = np.asarray(self.actuated, dtype=int)
        actuated.setflags(write=False)
        object.__setattr__(self, 'actuated', actuated)
        unactuated = np.setdiff1d(np.arange(self.objective.n), actuated)
        unactuated.setflags(write=False)
        object.__setattr__(self, 'unactuated', unactuated)
        self._seen['max_residual'] = 0.0

    @property
    def max_residual(self) -> float:
        """The largest ``||A q'' - b||`` met so far (round-off when the rows agree)."""
        return self._seen['max_residual']

    def solve(self, t: float, q: np.ndarray, v: np.ndarray) -> fundamental.UKResult:
        """The fundamental equation at (t, q, v): force (n,), acceleration, the residual
        ``||A q'' - b||`` of the objective's rows, rank."""
        mass = self.mass(q)
        a = np.asarray(self.accel(t, q, v), dtype=float)
        A, b = self.objective.rows(t, q, v)
        y = b - A @ a
        if self.constant_mass and self.objective.A_is_constant:
            K, L, R, rank = self._linear_map(A, mass)
            force, acceleration, gap = K @ y, a + L @ y, R @ y
        else:
            force, rank = self._force(A, y, mass)
            acceleration = a + mass.solve(force)
            gap = A @ acceleration - b
        result = fundamental.UKResult(force, acceleration, math.sqrt(float(gap @ gap)), rank)
        self._record(t, result.residual, b, A, a)
        return result

    def _linear_map(self, A: np.ndarray, mass) -> tuple:
        """For a constant A and mass: the force is linear in ``y = b - A a``, ``F_C = K y``;
        ``K`` (n, m) is `_force` of the unit vectors, once, with ``L = M^-1 K`` and ``R = A L
        - I`` (the residual ``A q'' - b = R y``)."""
        cached = self._seen.get('linear')
        if cached is None:
            m = A.shape[0]
            columns = [self._force(A, unit, mass) for unit in np.eye(m)]
            K = (
                np.column_stack([force for force, _ in columns])
                if m
                else np.zeros((A.shape[1], 0))
            )
            L = mass.solve(K) if m else K
            rank = max((r for _, r in columns), default=0)
            cached = self._seen['linear'] = (K, L, A @ L - np.eye(m), rank)
        return cached

    def _force(self, A: np.ndarray, y: np.ndarray, mass) -> tuple[np.ndarray, int]:
        """``(F_C, rank)`` for ``A q'' = b`` with ``y = b - A a`` (the solver of the module
        docstring: all actuated, a diagonal sub-plant, or the weighted form)."""
        zero = np.zeros(A.shape[1])
        if not self.unactuated.size:
            if _kind(mass) == 'banded':  # no square root: form 2 through the operator
                result = fundamental.uk_force_gram(A, y, zero, mass, check=False)
            else:
                result = fundamental.uk_force(A, y, zero, mass, check=False)
            return result.force, result.rank
        C = self.actuated
        if _kind(mass) == 'diagonal':
            part = fundamental.uk_force(A[:, C], y, zero[C], self._sub_mass(mass), check=False)
        else:
            selection = np.zeros((self.objective.n, C.size))
            selection[C, np.arange(C.size)] = 1.0
            inverse_columns = mass.solve(selection)  # M^-1 S_C^T
            weight = MassMatrix.from_dense(inverse_columns[C], name='S_C M^-1 S_C^T')
            part = fundamental.uk_force(A @ inverse_columns, y, zero[C], None, N=weight)
        force = np.zeros(self.objective.n)
        force[C] = part.force
        return force, part.rank

    def closed_loop_accel(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``q'' = a + M^-1 F_C`` of the controlled plant from one evaluation of ``a`` (the
        continuous run's right-hand side, `ucm_dynamics.simulate`)."""
        return self.solve(t, q, v).acceleration

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """The control force ``F_C`` [N], shape (n,), zero off `actuated`."""
        return self.solve(t, q, v).force

    def _sub_mass(self, mass) -> MassMatrix:
        """``M_C`` of a diagonal `mass`, factorised once per mass object."""
        cached = self._seen.get('sub')
        if cached is None or cached[0] is not mass:
            diagonal = mass.diagonal if isinstance(mass, MassMatrix) else mass.values
            cached = (mass, MassMatrix.from_diagonal(diagonal[self.actuated]))
            self._seen['sub'] = cached
        return cached[1]

    def _record(self, t: float, residual: float, b: np.ndarray, A: np.ndarray, a) -> None:
        """Keep the largest residual; warn once when it is beyond round-off of the rows'
        scale (``b`` and the acceleration ``A a`` that the force cancels)."""
        if residual <= RESIDUAL_TOLERANCE * (1.0 + math.sqrt(float(b @ b))):
            self._keep(t, residual, 0.0)
            return
        drift = A @ a
        self._keep(t, residual, math.sqrt(float(b @ b) + float(drift @ drift)))

    def _keep(self, t: float, residual: float, scale: float) -> None:
        """The largest residual so far; the warning line once, when `residual` is beyond
        round-off of `scale` (``sqrt(||b||^2 + ||A a||^2)``)."""
        seen = self._seen
        if residual > seen['max_residual']:
            seen['max_residual'] = residual
        if not seen.get('warned') and residual > RESIDUAL_TOLERANCE * (1.0 + scale):
            seen['warned'] = True
            print(contradictory_rows(t, residual), file=sys.stderr, flush=True)

    # --- compiled code (`ucm_dynamics.objectives.compiled`) ---------------------------------

    def _compiled(self, q0: np.ndarray):
        """The `CompiledObjective` of a run from ``q0`` at t = 0, or None (Python
        only): needs the plant's compiled right-hand side, a constant diagonal mass and a
        tape of the rows (`compiled.TapedObjective.tape`)."""
        if self.plant is None or not self.constant_mass:
            return None
        mass = self.mass(q0)
        if _kind(mass) != 'diagonal':
            return None
        arrays = self._seen.get('arrays')
        if arrays is None:
            arrays = self._seen['arrays'] = self._law_arrays(mass)
        if arrays is False:
            return None
        accel = self.plant.compiled_accel(q0)
        if accel is None:
            return None
        from ucm_dynamics.objectives.compiled import CompiledObjective

        return CompiledObjective(self.objective, arrays, accel)

    def _law_arrays(self, mass):
        """What `compiled.objective_force` reads, or False when the rows have no tape."""
        tape = self.objective.tape
        if tape is None:
            return False
        n, m = self.objective.n, self.objective.m
        diagonal = mass.diagonal if isinstance(mass, MassMatrix) else mass.values
        if self.objective.A_is_constant:
            K, _, _, rank = self._linear_map(self.objective.constant_A, mass)
        else:
            K, rank = np.zeros((n, 0)), 0
        rcond = max(m, self.actuated.size) * np.finfo(float).eps
        return (tape.arrays, np.ascontiguousarray(diagonal, dtype=float),
                np.ascontiguousarray(self.actuated, dtype=np.int64),
                np.ascontiguousarray(K, dtype=float), int(rank), float(rcond))  # fmt: skip

    def continuous_run(self, q0, v0, duration: float, config, record_period: float):
        """The compiled DOP853 closed loop from t = 0 (segments at the record instants),
        or None (the generic solver runs the Python `closed_loop_accel`)."""
        if config.method != 'DOP853':
            return None
        compiled = self._compiled(np.asarray(q0, dtype=float))
        if compiled is None:
            return None
        self._seen['samples'] = compiled
        return compiled.run(q0, v0, duration, config.rtol, config.atol, record_period)

    def solve_samples(self, t: np.ndarray, q: np.ndarray, v: np.ndarray):
        """At k samples: ``(force (k, n), residual (k,), rank (k,), value (k, m),
        rate (k, m))``, in compiled code when a compiled run is under way (else None).
        Keeps the largest residual and warns as `solve` does."""
        compiled = self._seen.get('samples')
        if compiled is None or len(t) == 0:
            return None
        force, gap, rank, value, rate = compiled.solve_samples(t, q, v)
        worst = int(np.argmax(gap[:, 0]))
        self._keep(float(t[worst]), float(gap[worst, 0]), float(gap[worst, 1]))
        return force, gap[:, 0], rank, value, rate

    def batch(
        self, t: np.ndarray, q: np.ndarray, v: np.ndarray, energies: dict | None = None
    ) -> np.ndarray:
        """``F_C`` at k samples (k, n) (`Law.batch`; `energies` unused)."""
        solved = self.solve_samples(t, q, v)
        if solved is not None:
            return solved[0]
        return np.array([self(float(t[i]), q[i], v[i]) for i in range(len(t))]).reshape(
            np.shape(q)
        )


def _kind(mass) -> str:
    """'diagonal', 'dense' or 'banded' of a plant's `MassOperator` or a `MassMatrix`."""
    if isinstance(mass, MassMatrix):
        return 'diagonal' if mass.is_diagonal else 'dense'
    return mass.kind

"""Constraint rows from objective text: A and b derived symbolically once, then compiled.

The conventions are those of `ucm_dynamics.constraints` (spec §1.2, eq. 2.3-2.5)::

    holonomic     phi(q, t) = 0        phi'' + c phi' + k phi = 0
        A_j = dphi/dq_j,   phi' = sum_j A_j v_j + dphi/dt
        gamma_terms = phi'' - A q'' = sum_j d(phi')/dq_j v_j + d(phi')/dt
        b = -gamma_terms - c phi' - k phi

    nonholonomic  psi(q, q', t) = 0    psi' + gamma psi = 0
        A_j = dpsi/dv_j,   drift = psi' - A q'' = sum_j dpsi/dq_j v_j + dpsi/dt
        b = -drift - gamma psi

Each row is compiled by `sympy.lambdify` (common subexpressions shared, the ``math``
module: the rows are evaluated one state at a time) into one function of ``(t, q, v, k)``
(lists; ``k`` the row's float constants, `expressions`) that returns its non-constant A
entries, b, the value and the rate. Only the coordinates that appear enter a row (A is
sparse by rows); A entries that do not depend on the state are filled once.

At load, `check_row` compares A and b with central finite differences of the compiled
value at the initial state: a mismatch is a bug of the derivation, reported with the row.
`compiled.TapedObjective` runs the rows as one `compiled.Tape` (all rows in one numba
call), checked against these functions at the initial state too.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
import math

import numpy as np
import sympy

from ucm_dynamics.constraints import HolonomicConstraint, NonholonomicConstraint
from ucm_dynamics.objectives import expressions
from ucm_dynamics.objectives.expressions import ExpressionError, SymbolTable
from ucm_dynamics.scenarios.base import ScenarioError

__all__ = [
    'KINDS',
    'DerivedRow',
    'Objective',
    'ObjectiveError',
    'RowSource',
    'derive',
    'symbol_table',
]

KINDS = ('holonomic', 'nonholonomic')

#: the exceptions a compiled row raises where it is not defined (log(0), 1/0, exp(1000))
MATH_ERRORS = (ValueError, OverflowError, ZeroDivisionError)


class ObjectiveError(ScenarioError):
    """An objective that cannot be used: one line naming the constraint and the field."""


@dataclass(frozen=True)
class RowSource:
    """One constraint as written.

    Attributes
    ----------
    kind : {'holonomic', 'nonholonomic'}
    text : str
        ``phi(q, t)`` or ``psi(q, v, t)`` in the grammar of `expressions`.
    c, k : float
        Holonomic gains [1/s], [1/s^2], >= 0.
    gamma : float
        Nonholonomic decay rate [1/s], >= 0.
    label : str
        The row's name in diagnostics.
    where : str
        What names the constraint in messages (``control.constraints[2]``; '' for a row
        given alone, from Python).
    """

    kind: str
    text: str
    c: float = 0.0
    k: float = 0.0
    gamma: float = 0.0
    label: str = ''
    where: str = ''

    def path(self, name: str) -> str:
        """A field of this constraint in messages: `` `where.name` `` (`` `name` `` alone)."""
        return f'`{self.where}.{name}`' if self.where else f'`{name}`'

    @property
    def field(self) -> str:
        """The message prefix naming the expression field: `` `where.kind` ``."""
        return self.path(self.kind)


def symbol_table(names: Sequence[str], params: Mapping | None, where: str) -> SymbolTable:
    """Coordinate names and checked params (finite numbers under unreserved names)."""
    checked = {}
    for name, value in (params or {}).items():
        if not (isinstance(name, str) and name.isidentifier()):
            raise ObjectiveError(f'`{where}`: param names must be identifiers, got {name!r}')
        if name in expressions.RESERVED:
            raise ObjectiveError(
                f'`{where}.{name}`: {name!r} is reserved (t, pi, q, v and the functions)'
            )
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ObjectiveError(f'`{where}.{name}` must be a number, got {value!r}')
        if not math.isfinite(value):
            raise ObjectiveError(f'`{where}.{name}` must be finite, got {value!r}')
        checked[name] = value
    return SymbolTable(tuple(names), checked)


@dataclass(frozen=True, eq=False)
class DerivedRow:
    """One compiled row.

    Attributes
    ----------
    source : RowSource
    columns : tuple of int
        0-based coordinates with a non-zero A entry.
    A_constant : ndarray or None
        The A entries on `columns` when none depends on the state (filled once).
    function : callable ``(t, q, v, k) -> list``
        Non-constant A entries (none if `A_constant`), then b, the value, the rate
        (``phi'``; 0 for a nonholonomic row).
    constants : list of float
        The row's ``k`` argument.
    exprs : dict
        The symbolic pieces (``value``, ``A``, ``rate``, ``b`` and ``gamma_terms``/``phi_t``
        or ``drift``) in the plain symbols of `expressions`.
    """

    source: RowSource
    columns: tuple[int, ...]
    A_constant: np.ndarray | None
    function: object
    constants: list
    exprs: dict = field(repr=False)

    def evaluate(self, t: float, q: list, v: list) -> list:
        """The compiled outputs at (t, q, v) given as lists (MATH_ERRORS where undefined)."""
        return self.function(t, q, v, self.constants)

    def value(self, t: float, q: list, v: list) -> float:
        return self.evaluate(t, q, v)[-2]


def _fail(source: RowSource, message: str) -> ObjectiveError:
    return ObjectiveError(f'{source.field}: {message}')


def _derive_exprs(source: RowSource, parsed: expressions.Parsed) -> dict:
    """The symbolic A entries (by column), b, value and rate of one row."""
    t = expressions.time_symbol()

    def q(i):
        return expressions.coordinate_symbol('q', i)

    def v(i):
        return expressions.coordinate_symbol('v', i)

    value = parsed.expr
    if source.kind == 'holonomic':
        A = {i: sympy.diff(value, q(i)) for i in parsed.q}
        A = {i: entry for i, entry in A.items() if entry != 0}
        if not A:
            raise _fail(source, 'does not involve any coordinate q[...] (phi must depend on q)')
        phi_t = sympy.diff(value, t)
        rate = sum((entry * v(i) for i, entry in A.items()), phi_t)
        gamma_terms = sum((sympy.diff(rate, q(i)) * v(i) for i in parsed.q), sympy.diff(rate, t))
        b = -gamma_terms - source.c * rate - source.k * value
        return {
            'value': value,
            'A': A,
            'rate': rate,
            'b': b,
            'gamma_terms': gamma_terms,
            'phi_t': phi_t,
        }
    A = {i: sympy.diff(value, v(i)) for i in parsed.v}
    A = {i: entry for i, entry in A.items() if entry != 0}
    if not A:
        raise _fail(source, 'does not involve any velocity v[...] (psi must depend on v)')
    drift = sum((sympy.diff(value, q(i)) * v(i) for i in parsed.q), sympy.diff(value, t))
    b = -drift - source.gamma * value
    return {'value': value, 'A': A, 'rate': sympy.Integer(0), 'b': b, 'drift': drift}


#: the arguments of every compiled function: time, positions, velocities, constants
_T = expressions.time_symbol()
_Q, _V, _K = (sympy.IndexedBase(name) for name in ('q', 'v', 'k'))


def compile_exprs(exprs: Sequence[sympy.Expr]):
    """``f(t, q, v, k) -> list``: `exprs` in the plain symbols compiled over lists."""
    symbols = set().union(*(e.free_symbols for e in exprs)) if exprs else set()
    replace = {}
    for symbol in symbols:
        name = symbol.name
        if name != 't':
            replace[symbol] = {'q': _Q, 'v': _V, 'k': _K}[name[0]][int(name[1:])]
    indexed = [sympy.sympify(e).xreplace(replace) for e in exprs]
    return sympy.lambdify((_T, _Q, _V, _K), indexed, modules='math', cse=True, docstring_limit=0)


def derive(source: RowSource, table: SymbolTable) -> DerivedRow:
    """Parse, derive and compile one row (ObjectiveError naming the row on bad input)."""
    if source.kind not in KINDS:
        raise ObjectiveError(f'{source.path("kind")} must be one of {", ".join(KINDS)}')
    for name in ('c', 'k', 'gamma'):
        value = getattr(source, name)
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ObjectiveError(f'{source.path(name)} must be a number >= 0, got {value!r}')
        if not (math.isfinite(value) and value >= 0):
            raise ObjectiveError(f'{source.path(name)} must be finite and >= 0, got {value}')
    try:
        parsed = expressions.parse(source.text, table, velocities=source.kind == 'nonholonomic')
        exprs = _derive_exprs(source, parsed)
    except ExpressionError as exc:
        raise _fail(source, str(exc)) from None
    except RecursionError:
        raise _fail(source, 'is too deeply nested to differentiate') from None
    columns = tuple(sorted(exprs['A']))
    entries = [exprs['A'][i] for i in columns]
    constant = all(not e.free_symbols for e in entries)
    outputs = ([] if constant else entries) + [exprs['b'], exprs['value'], exprs['rate']]
    function = compile_exprs(outputs)
    A_constant = np.array([float(e) for e in entries]) if constant else None
    return DerivedRow(source, columns, A_constant, function, list(parsed.constants), exprs)


@dataclass(frozen=True, eq=False)
class Objective:
    """Compiled constraint rows ``A q'' = b`` over the n coordinates of a plant.

    Behaves as a `ucm_dynamics.constraints.Constraint` (``rows``, ``error``), so it stacks
    with hand-written constraints.

    Attributes
    ----------
    derived : tuple of DerivedRow
    n : int
        Number of coordinates.
    labels : tuple of str
        The rows' names.
    """

    derived: tuple[DerivedRow, ...]
    n: int
    labels: tuple[str, ...] = field(init=False)
    #: the rows as one compiled tape (`compiled.TapedObjective`); None: the rows' functions
    tape = None

    def __post_init__(self) -> None:
        object.__setattr__(self, 'labels', tuple(r.source.label for r in self.derived))
        template = np.zeros((len(self.derived), self.n))
        for i, row in enumerate(self.derived):
            if row.A_constant is not None:
                template[i, list(row.columns)] = row.A_constant
        template.setflags(write=False)
        object.__setattr__(self, '_template', template)
        object.__setattr__(
            self,
            'A_is_constant',
            all(row.A_constant is not None for row in self.derived),
        )
        object.__setattr__(self, '_scratch', np.zeros((1, self.n)))  # A unwritten

    @property
    def m(self) -> int:
        """Number of rows."""
        return len(self.derived)

    @property
    def constant_A(self) -> np.ndarray | None:
        """A when no entry depends on the state (read-only), else None."""
        return self._template if self.A_is_constant else None

    def evaluate(self, t: float, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, ...]:
        """``(A (m, n), b (m,), value (m,), rate (m,))`` at (t, q, v), by the rows'
        functions (`evaluate_python`; `compiled.TapedObjective` runs them as one tape).

        ``value`` is phi or psi, ``rate`` phi' (0 for a nonholonomic row). A row that is
        not defined or not finite there raises ObjectiveError naming it and the time.
        """
        return self.evaluate_python(t, q, v)

    def evaluate_python(self, t: float, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, ...]:
        """`evaluate` by the rows' lambdified functions, one by one (the reference the tape
        is checked against, `compiled.check_tape`)."""
        # the arrays themselves: a row reads only its few entries (no list of all n)
        A = self._template if self.A_is_constant else self._template.copy()
        outs = []
        for i, row in enumerate(self.derived):
            try:
                out = row.function(t, q, v, row.constants)
            except MATH_ERRORS as exc:
                raise _fail(row.source, f'not defined at t = {t:.9g} s ({exc})') from None
            if row.A_constant is None:
                A[i, list(row.columns)] = out[:-3]
            outs.append(out[-3:])
        b, value, rate = np.array(outs).T
        if not math.isfinite(sum(out[0] for out in outs)):
            i = int(np.flatnonzero(~np.isfinite(b))[0])
            raise _fail(self.derived[i].source, f'b is not finite at t = {t:.9g} s')
        return A, b, value, rate

    def rows(self, t: float, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(A, b)`` of ``A q'' = b`` (the `Constraint` protocol)."""
        A, b, _, _ = self.evaluate(t, q, v)
        return A, b

    def error(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Each row's phi or psi, shape (m,)."""
        return self.evaluate(t, q, v)[2]

    def constraints(self) -> list[HolonomicConstraint | NonholonomicConstraint]:
        """The rows as `ucm_dynamics.constraints` objects (compiled once more, per piece)."""
        return [as_constraint(row, self.n) for row in self.derived]


def as_constraint(row: DerivedRow, n: int) -> HolonomicConstraint | NonholonomicConstraint:
    """A `HolonomicConstraint` or `NonholonomicConstraint` from the row's symbolic pieces."""
    exprs, columns, k = row.exprs, list(row.columns), row.constants
    jacobian = [exprs['A'][i] for i in columns]

    def scalar(expr):
        function = compile_exprs([expr])
        return lambda t, q, v=None: np.array(function(t, _list(q), _list(v), k), dtype=float)

    def matrix(exprs_):
        function = compile_exprs(exprs_)

        def evaluate(t, q, v=None):
            A = np.zeros((1, n))
            A[0, columns] = function(t, _list(q), _list(v), k)
            return A

        return evaluate

    source = row.source
    if source.kind == 'holonomic':
        return HolonomicConstraint(
            phi=scalar(exprs['value']),
            jacobian=matrix(jacobian),
            gamma_terms=scalar(exprs['gamma_terms']),
            phi_t=scalar(exprs['phi_t']),
            c=source.c,
            k=source.k,
        )
    return NonholonomicConstraint(
        psi=scalar(exprs['value']),
        velocity_jacobian=matrix(jacobian),
        drift=scalar(exprs['drift']),
        gamma=source.gamma,
    )


def _list(x) -> list:
    return [] if x is None else np.asarray(x, dtype=float).tolist()


# ---------------------------------------------------------------------------------------
# checks at load


def check_initial(objective: Objective, t: float, q: np.ndarray, v: np.ndarray) -> None:
    """Every row finite at the initial state and its A and b equal to finite differences
    (the tape is checked against the rows by `compiled.check_tape`).

    Raises ObjectiveError naming the row: "not finite at the initial state" for bad input,
    "disagrees with finite differences" for a bug of the derivation.
    """
    ql, vl = np.asarray(q, dtype=float).tolist(), np.asarray(v, dtype=float).tolist()
    for row in objective.derived:
        try:
            out = row.evaluate(t, ql, vl)
        except MATH_ERRORS as exc:
            raise _fail(row.source, f'not finite at the initial state ({exc})') from None
        bad = [x for x in out if not math.isfinite(x)]
        if bad:
            what = 'phi' if row.source.kind == 'holonomic' else 'psi'
            detail = f'{what} = {out[-2]}' if not math.isfinite(out[-2]) else 'a derivative'
            raise _fail(row.source, f'not finite at the initial state ({detail} is {bad[0]})')
        check_row(row, t, np.asarray(q, dtype=float), np.asarray(v, dtype=float), out)


#: relative agreement asked of the derivatives and their finite differences
FD_TOLERANCE = 1e-6


def _richardson(difference, h: float) -> float:
    """A central difference of step h improved by Richardson extrapolation (error O(h^4))."""
    return (4.0 * difference(0.5 * h) - difference(h)) / 3.0


def _agree(derived: float, estimate: float, roundoff: float) -> bool:
    scale = 1.0 + abs(derived) + abs(estimate)
    return abs(derived - estimate) <= FD_TOLERANCE * scale + roundoff


def check_row(row: DerivedRow, t: float, q: np.ndarray, v: np.ndarray, out: list) -> None:
    """A, phi' and gamma_terms (or A and drift) against central differences at (t, q, v)."""
    source = row.source
    holonomic = source.kind == 'holonomic'
    A = row.A_constant if row.A_constant is not None else out[:-3]
    b, value, rate = out[-3:]
    eps = np.finfo(float).eps

    def at(dt: float, dq: np.ndarray, dv: np.ndarray) -> float:
        try:
            return row.value(t + dt, (q + dq).tolist(), (v + dv).tolist())
        except MATH_ERRORS as exc:
            raise _fail(source, f'not defined near the initial state ({exc})') from None

    zero = np.zeros_like(q)
    magnitude = abs(value) + 1.0
    for column, entry in zip(row.columns, A, strict=True):
        base = q if holonomic else v
        h = 1e-4 * (1.0 + abs(base[column]))
        unit = np.zeros_like(q)
        unit[column] = 1.0

        def first(step, unit=unit):
            if holonomic:
                return (at(0.0, step * unit, zero) - at(0.0, -step * unit, zero)) / (2 * step)
            return (at(0.0, zero, step * unit) - at(0.0, zero, -step * unit)) / (2 * step)

        estimate = _richardson(first, h)
        if not _agree(entry, estimate, 100 * eps * magnitude / h):
            raise _bug(source, f'A[{column}]', entry, estimate)
    h = 1e-3 / (1.0 + float(np.max(np.abs(v), initial=0.0)))

    def path(step: float) -> float:
        return at(step, step * v, zero)

    def slope(step):
        return (path(step) - path(-step)) / (2 * step)

    def curvature(step):
        return (path(step) - 2.0 * value + path(-step)) / step**2

    if holonomic:
        gamma_terms = -(b + source.c * rate + source.k * value)
        checks = (
            ("phi'", rate, _richardson(slope, h), 100 * eps * magnitude / h),
            ('gamma_terms', gamma_terms, _richardson(curvature, h), 1e3 * eps * magnitude / h**2),
        )
    else:
        drift = -(b + source.gamma * value)
        checks = (('drift', drift, _richardson(slope, h), 100 * eps * magnitude / h),)
    for name, derived, estimate, roundoff in checks:
        if not _agree(derived, estimate, roundoff):
            raise _bug(source, name, derived, estimate)


def _bug(source: RowSource, what: str, derived: float, estimate: float) -> ObjectiveError:
    return _fail(
        source,
        f'derived {what} = {float(derived):.17g} disagrees with finite differences '
        f'({float(estimate):.17g}) at the '
        'initial state: a bug of ucm_dynamics.objectives, please report it with this row',
    )

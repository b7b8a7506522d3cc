"""A written objective's closed loop in compiled code (spec §1.3, eq. 2.6-2.7).

The rows' A, b, value and rate (`derivation`) are turned into a *tape*: the expressions,
their common subexpressions shared (``sympy.cse``), as a list of register operations
``dst = op(src1, src2)`` over a register file that holds t, q, v and every constant. One
numba function, `run_tape`, executes any tape, so no code is generated from the text and
nothing is compiled per objective: the tape is data, built from the validated sympy tree
only (numbers, symbols, ``+ * **`` and the grammar's functions; a node of any other kind
leaves the objective in Python).

Around it, for a plant that gives its uncontrolled right-hand side ``(v, a)`` as numba code
(`ucm_dynamics.system.CompiledAccel`), the templates below are copied once per plant and
compiled with ``cache=True`` (`compiled_dop853.specialise`): the closed-loop right-hand
side of the compiled DOP853 (``q'' = a + M^-1 F_C``, the force of `control.ObjectiveLaw`)
and the force, residual and rows at k recorded samples. The force, for a constant
diagonal M (other masses stay in Python):

    constant A      F_C = K (b - A a)        K formed once by `ObjectiveLaw` (n, m)
    otherwise       u = M_C^(1/2) (A_C M_C^(-1/2))^+ (b - A a),  F_C = S_C^T u

with the pseudo-inverse of `fundamental.pinv_solve` (SVD, the same cut-off). The numbers
equal the Python law's to round-off (the operations' order differs).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
import functools
import math

from numba import njit
import numpy as np
import sympy

from ucm_dynamics import compiled_dop853
from ucm_dynamics.jit_notice import CompileNotice
from ucm_dynamics.objectives.derivation import Objective, ObjectiveError, check_initial
from ucm_dynamics.system import CompiledAccel, Segment

__all__ = [
    'CompiledObjective',
    'Tape',
    'TapedObjective',
    'build_tape',
    'check_objective',
    'check_tape',
    'evaluate_tape',
    'objective_force',
    'rows_into',
    'run_tape',
]

# opcodes of a tape: dst = op(a, b) over registers
ADD, MUL, DIV, POW, NEG = 0, 1, 2, 3, 4
SIN, COS, TAN, EXP, LOG, SQRT, SINH, COSH, TANH, ATAN2 = range(5, 15)
_UNARY = {
    sympy.sin: SIN,
    sympy.cos: COS,
    sympy.tan: TAN,
    sympy.exp: EXP,
    sympy.log: LOG,
    sympy.sinh: SINH,
    sympy.cosh: COSH,
    sympy.tanh: TANH,
}


class TapeError(Exception):
    """A node the tape has no operation for (the objective stays in Python)."""


@dataclass(frozen=True, eq=False)
class Tape:
    """An objective's rows as register operations (module docstring).

    Registers: 0 is t, ``1..n`` q, ``n+1..2n`` v, then constants (filled once in
    `registers`), then the results of `ops` (rows ``(op, dst, a, b)``).

    Attributes
    ----------
    ops : ndarray of int64, shape (k, 4)
    registers : ndarray, shape (r,)
        The initial register file (constants set, the rest 0).
    a_rows, a_cols, a_regs : ndarray of int64, shape (z,)
        The non-zero A entries: ``A[a_rows[i], a_cols[i]] = reg[a_regs[i]]``.
    b_regs, value_regs, rate_regs : ndarray of int64, shape (m,)
        Where each row's b, value (phi or psi) and rate (phi'; 0) are.
    """

    ops: np.ndarray
    registers: np.ndarray
    a_rows: np.ndarray
    a_cols: np.ndarray
    a_regs: np.ndarray
    b_regs: np.ndarray
    value_regs: np.ndarray
    rate_regs: np.ndarray

    @functools.cached_property
    def arrays(self) -> tuple:
        """The tape as the tuple the kernels read."""
        return (self.ops, self.registers, self.a_rows, self.a_cols, self.a_regs,
                self.b_regs, self.value_regs, self.rate_regs)  # fmt: skip


class _Emitter:
    """Builds the register operations of sympy expressions, node by node."""

    def __init__(self, n: int):
        self.n = n
        self.constants: list[float] = []
        self.constant_index: dict[float, int] = {}
        self.ops: list[tuple[int, int, int, int]] = []
        self.symbols: dict[sympy.Symbol, tuple[str, int]] = {sympy.Symbol('t'): ('s', 0)}
        for i in range(n):
            self.symbols[sympy.Symbol(f'q{i}')] = ('s', 1 + i)
            self.symbols[sympy.Symbol(f'v{i}')] = ('s', 1 + n + i)
        self.results = 0  # registers written by ops, numbered after the constants

    def constant(self, value: float) -> tuple[str, int]:
        """The register of a finite constant (one register per value)."""
        value = float(value)
        if not math.isfinite(value):
            raise TapeError(f'constant {value}')
        key = value if value != 0.0 else 0.0  # -0.0 and 0.0 as one register
        if key not in self.constant_index:
            self.constant_index[key] = len(self.constants)
            self.constants.append(value)
        return ('c', self.constant_index[key])

    def emit(self, op: int, a, b=('c', -1)) -> tuple[str, int]:
        """A new result register ``op(a, b)`` (``b`` unused by a unary op)."""
        self.ops.append((op, self.results, a, b))
        self.results += 1
        return ('r', self.results - 1)

    def node(self, expr) -> tuple[str, int]:
        """The register of `expr` (emitting its operations)."""
        if expr in self.symbols:
            return self.symbols[expr]
        if isinstance(expr, sympy.Symbol):
            raise TapeError(f'symbol {expr}')
        if expr.is_number:
            try:
                return self.constant(float(expr))
            except TypeError:  # not real
                raise TapeError(str(expr)) from None
        if isinstance(expr, sympy.Add | sympy.Mul):
            op = ADD if isinstance(expr, sympy.Add) else MUL
            args = list(expr.args)
            if op == MUL:
                return self._product(args)
            out = self.node(args[0])
            for arg in args[1:]:
                out = self.emit(op, out, self.node(arg))
            return out
        if isinstance(expr, sympy.Pow):
            base, exponent = expr.args
            if exponent == sympy.Rational(1, 2):
                return self.emit(SQRT, self.node(base))
            if exponent == -1:
                return self.emit(DIV, self.constant(1.0), self.node(base))
            if exponent == 2:
                b = self.node(base)
                return self.emit(MUL, b, b)
            return self.emit(POW, self.node(base), self.node(exponent))
        if isinstance(expr, sympy.atan2):
            return self.emit(ATAN2, self.node(expr.args[0]), self.node(expr.args[1]))
        op = _UNARY.get(type(expr))
        if op is not None:
            return self.emit(op, self.node(expr.args[0]))
        raise TapeError(type(expr).__name__)

    def _product(self, args) -> tuple[str, int]:
        """A product with its ``x**-1`` factors as divisions and a -1 as a negation."""
        sign = 1
        if args and args[0] == -1:
            sign, args = -1, args[1:]
        numerator = [a for a in args if not (isinstance(a, sympy.Pow) and a.args[1] == -1)]
        denominator = [a.args[0] for a in args if a not in numerator]
        out = self.node(numerator[0]) if numerator else self.constant(1.0)
        for arg in numerator[1:]:
            out = self.emit(MUL, out, self.node(arg))
        for arg in denominator:
            out = self.emit(DIV, out, self.node(arg))
        return self.emit(NEG, out) if sign < 0 else out

    def bind(self, symbol: sympy.Symbol, register: tuple[str, int]) -> None:
        """Read `symbol` from `register` (a row's constant, a common subexpression)."""
        self.symbols[symbol] = register

    def resolve(self, register: tuple[str, int]) -> int:
        """The final register index (symbols, then constants, then results)."""
        kind, index = register
        first_constant = 1 + 2 * self.n
        if kind == 's':
            return index
        if kind == 'c':
            return first_constant + index
        return first_constant + len(self.constants) + index


def build_tape(objective: Objective) -> Tape | None:
    """The tape of an objective's rows, or None if a node has no tape operation."""
    n = objective.n
    emitter = _Emitter(n)
    outputs, a_rows, a_cols, renames = [], [], [], []
    for i, row in enumerate(objective.derived):
        # each row's float constants k_j as this row's own registers
        rename = {}
        for j, value in enumerate(row.constants):
            rename[sympy.Symbol(f'k{j}')] = own = sympy.Symbol(f'k{i}_{j}')
            emitter.bind(own, emitter.constant(value))
        renames.append(rename)
        for column in row.columns:
            a_rows.append(i)
            a_cols.append(column)
            outputs.append(sympy.sympify(row.exprs['A'][column]).xreplace(rename))
    for key in ('b', 'value', 'rate'):
        for row, rename in zip(objective.derived, renames, strict=True):
            outputs.append(sympy.sympify(row.exprs[key]).xreplace(rename))
    try:
        replacements, reduced = sympy.cse(outputs, symbols=sympy.numbered_symbols('_x'))
        for symbol, expr in replacements:
            emitter.bind(symbol, emitter.node(expr))
        registers = [emitter.node(expr) for expr in reduced]
    except (TapeError, RecursionError, TypeError):
        return None
    resolve = emitter.resolve
    first_constant = 1 + 2 * n
    size = first_constant + len(emitter.constants) + emitter.results
    file = np.zeros(size)
    file[first_constant : first_constant + len(emitter.constants)] = emitter.constants
    ops = np.array(
        [(op, resolve(('r', dst)), resolve(a), resolve(b) if b[1] >= 0 else 0)
         for op, dst, a, b in emitter.ops],
        dtype=np.int64,
    ).reshape(-1, 4)  # fmt: skip
    out = np.array([resolve(r) for r in registers], dtype=np.int64)
    z, m = len(a_rows), objective.m
    as_int = np.asarray
    return Tape(
        ops,
        file,
        as_int(a_rows, dtype=np.int64),
        as_int(a_cols, dtype=np.int64),
        out[:z].copy(),
        out[z : z + m].copy(),
        out[z + m : z + 2 * m].copy(),
        out[z + 2 * m :].copy(),
    )


def evaluate_tape(tape: Tape, t: float, q: np.ndarray, v: np.ndarray) -> tuple:
    """``(A (m, n), b, value, rate)`` of the tape at one state (as `Objective.evaluate`)."""
    q, v = np.ascontiguousarray(q, dtype=float), np.ascontiguousarray(v, dtype=float)
    A, out = np.zeros((tape.b_regs.size, q.size)), np.empty((3, tape.b_regs.size))
    rows_into(tape.arrays, float(t), q, v, A, out, True)
    return A, out[0], out[1], out[2]


#: relative agreement asked of the tape and the Python evaluation at the initial state
TAPE_TOLERANCE = 1e-9


def check_tape(tape: Tape, objective: Objective, t: float, q, v) -> None:
    """The tape against `Objective.evaluate_python` at ``(t, q, v)``: a mismatch is a bug of this
    module, reported (ObjectiveError) with the row."""
    q, v = np.asarray(q, dtype=float), np.asarray(v, dtype=float)
    expected = objective.evaluate_python(t, q, v)
    for name, got, want in zip(('A', 'b', 'value', 'rate'), evaluate_tape(tape, t, q, v),
                               expected, strict=True):  # fmt: skip
        bad = np.abs(got - want) > TAPE_TOLERANCE * (1.0 + np.abs(want))
        if np.any(bad):
            row = int(np.argwhere(bad)[0][0])
            raise ObjectiveError(
                f'{objective.derived[row].source.field}: the compiled {name} '
                f'({float(np.ravel(got)[np.flatnonzero(bad)[0]]):.17g}) disagrees with the '
                'derived one at the initial state: a bug of ucm_dynamics.objectives, please '
                'report it with this row'
            )


@dataclass(frozen=True, eq=False)
class TapedObjective(Objective):
    """An `Objective` whose `evaluate` runs its rows' `tape` (one numba call for all rows;
    the rows' Python functions where a node has no tape operation)."""

    @functools.cached_property
    def tape(self) -> Tape | None:
        """The rows as a `Tape`, or None when a node has no tape operation (then
        `evaluate_python` serves)."""
        return build_tape(self)

    def evaluate(self, t: float, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, ...]:
        """``(A (m, n), b (m,), value (m,), rate (m,))`` at (t, q, v), by the `tape`.

        ``value`` is phi or psi, ``rate`` phi' (0 for a nonholonomic row). A row that is
        not defined or not finite there raises ObjectiveError naming it and the time.
        """
        tape = self.tape
        if tape is None:
            return self.evaluate_python(t, q, v)
        q = np.ascontiguousarray(q, dtype=float)
        v = np.ascontiguousarray(v, dtype=float)
        constant = self.A_is_constant
        A = self._template if constant else self._template.copy()
        out = np.empty((3, self.m))
        if not rows_into(tape.arrays, float(t), q, v, self._scratch if constant else A, out,
                         not constant):  # fmt: skip
            self.evaluate_python(t, q, v)  # names the row (and why), else:
            source = self.derived[0].source
            raise ObjectiveError(f'{source.field}: A is not finite at t = {t:.9g} s')
        return A, out[0], out[1], out[2]


def check_objective(objective: TapedObjective, t: float, q: np.ndarray, v: np.ndarray) -> None:
    """`derivation.check_initial` of the rows at ``(t, q, v)``, then the tape that
    `TapedObjective.evaluate` runs against them (`check_tape`)."""
    check_initial(objective, t, q, v)
    if objective.tape is not None:
        check_tape(objective.tape, objective, t, q, v)


# ---------------------------------------------------------------------------------------
# kernels shared by every plant


@njit(cache=True, error_model='numpy')
def run_tape(ops, reg, t, q, v):
    """Execute a tape at ``(t, q, v)`` (n each) into the register file ``reg``."""
    n = q.size
    reg[0] = t
    for i in range(n):
        reg[1 + i] = q[i]
        reg[1 + n + i] = v[i]
    for k in range(ops.shape[0]):
        op, dst, a, b = ops[k, 0], ops[k, 1], ops[k, 2], ops[k, 3]
        x = reg[a]
        if op == ADD:
            reg[dst] = x + reg[b]
        elif op == MUL:
            reg[dst] = x * reg[b]
        elif op == DIV:
            reg[dst] = x / reg[b]
        elif op == POW:
            reg[dst] = x ** reg[b]
        elif op == NEG:
            reg[dst] = -x
        elif op == SIN:
            reg[dst] = math.sin(x)
        elif op == COS:
            reg[dst] = math.cos(x)
        elif op == TAN:
            reg[dst] = math.tan(x)
        elif op == EXP:
            reg[dst] = math.exp(x)
        elif op == LOG:
            reg[dst] = math.log(x) if x > 0.0 else (-math.inf if x == 0.0 else math.nan)
        elif op == SQRT:
            reg[dst] = math.sqrt(x) if x >= 0.0 else math.nan
        elif op == SINH:
            reg[dst] = math.sinh(x)
        elif op == COSH:
            reg[dst] = math.cosh(x)
        elif op == TANH:
            reg[dst] = math.tanh(x)
        else:
            reg[dst] = math.atan2(x, reg[b])


@njit(cache=True)
def rows_into(tape, t, q, v, A, out, fill_A):
    """The rows at ``(t, q, v)``: ``out`` (3, m) = b, value, rate; the A entries into ``A``
    (m, n) when ``fill_A``. True if every A entry and b are finite."""
    ops, registers, a_rows, a_cols, a_regs, b_regs, value_regs, rate_regs = tape
    reg = registers.copy()
    run_tape(ops, reg, t, q, v)
    finite = True
    for e in range(a_regs.size):
        x = reg[a_regs[e]]
        finite = finite and math.isfinite(x)
        if fill_A:
            A[a_rows[e], a_cols[e]] = x
    for i in range(b_regs.size):
        out[0, i] = reg[b_regs[i]]
        out[1, i] = reg[value_regs[i]]
        out[2, i] = reg[rate_regs[i]]
        finite = finite and math.isfinite(out[0, i])
    return finite


@njit(cache=True)
def _pinv_solve(B, y, rcond):
    """`fundamental.pinv_solve`: ``(B^+ y, rank)`` by SVD, cut-off ``rcond * s_max``."""
    U, s, Vt = np.linalg.svd(B, full_matrices=False)
    rank = 0
    if s[0] > 0.0:
        for value in s:
            if value > rcond * s[0]:
                rank += 1
    x = np.zeros(B.shape[1])
    for r in range(rank):
        coefficient = 0.0
        for i in range(y.size):
            coefficient += U[i, r] * y[i]
        coefficient /= s[r]
        for j in range(x.size):
            x[j] += Vt[r, j] * coefficient
    return x, rank


@njit(cache=True)
def objective_force(law, t, y, a, reg, force):
    """The UK force ``F_C`` (n,) of the rows at ``(t, y)`` given ``a``, with ``reg`` the
    caller's copy of the tape's register file (kernels may run in two threads); returns
    ``(the first row whose A or b is not finite or -1, rank)``. ``reg`` then holds every
    row's value and rate."""
    tape, mass, actuated, K, rank_K, rcond = law
    ops, _, a_rows, a_cols, a_regs, b_regs = tape[:6]
    n = mass.size
    m = b_regs.size
    run_tape(ops, reg, t, y[:n], y[n:])
    rhs = np.empty(m)
    bad = -1
    for i in range(m):
        rhs[i] = reg[b_regs[i]]
    for e in range(a_regs.size):
        rhs[a_rows[e]] -= reg[a_regs[e]] * a[a_cols[e]]
    for i in range(m):
        if not math.isfinite(rhs[i]):
            bad = i
            break
    force[:] = 0.0
    if bad >= 0:
        return bad, 0
    if K.shape[1] == m:  # constant A and M: one linear map
        for j in range(n):
            total = 0.0
            for i in range(m):
                total += K[j, i] * rhs[i]
            force[j] = total
        return -1, rank_K
    root = np.sqrt(mass[actuated])
    B = np.zeros((m, actuated.size))
    for e in range(a_regs.size):
        for c in range(actuated.size):
            if actuated[c] == a_cols[e]:
                B[a_rows[e], c] += reg[a_regs[e]] / root[c]
    u, rank = _pinv_solve(B, rhs, rcond)
    for c in range(actuated.size):
        force[actuated[c]] = root[c] * u[c]
    return -1, rank


# ---------------------------------------------------------------------------------------
# templates: copied per plant with `_free_rhs` and `_free_guard` bound


def _free_rhs(params, t, y, dydt):  # pragma: no cover - replaced in every copy
    raise NotImplementedError('bound per plant by CompiledObjective')


def _free_guard(params, t, y):  # pragma: no cover - replaced in every copy
    raise NotImplementedError('bound per plant by CompiledObjective')


def _rhs(params, t, y, dydt):
    """``y = (q, v)`` -> ``(v, a + M^-1 F_C)``; a row not finite is noted in ``event``."""
    plant, law, event = params
    mass = law[1]
    n = mass.size
    _free_rhs(plant, t, y, dydt)
    accel = dydt[n:]
    force = np.empty(n)
    bad, _ = objective_force(law, t, y, accel, law[0][1].copy(), force)
    if bad >= 0 and event[0] < 0.0:
        event[0] = bad
        event[1] = t
    for i in range(n):
        accel[i] += force[i] / mass[i]


def _guard(params, t, y):
    """The plant's guard; then ``n + row`` for a row noted not finite by `_rhs`."""
    plant, law, event = params
    code = _free_guard(plant, t, y)
    if code >= 0:
        return code
    if event[0] >= 0.0:
        return law[1].size + int(event[0])
    return -1


def _samples(params, t, q, v, force, gap, rank, value, rate):
    """At k samples: the force (k, n), ``gap`` (k, 2) = (``||A q'' - b||``, the rows' scale
    ``sqrt(||b||^2 + ||A a||^2)``), the rank (k,), every row's value and rate (k, m).
    Returns the first sample where a row is not finite, or -1."""
    plant, law, _ = params
    tape, mass = law[0], law[1]
    a_rows, a_cols, a_regs, b_regs, value_regs, rate_regs = tape[2:]
    reg = tape[1].copy()
    n, m = mass.size, b_regs.size
    y = np.empty(2 * n)
    dydt = np.empty(2 * n)
    accel = dydt[n:]
    for s in range(t.size):
        y[:n] = q[s]
        y[n:] = v[s]
        _free_rhs(plant, t[s], y, dydt)
        bad, rank[s] = objective_force(law, t[s], y, accel, reg, force[s])
        if bad >= 0:
            return s
        residual = np.empty(m)
        drift = np.zeros(m)
        for e in range(a_regs.size):
            drift[a_rows[e]] += reg[a_regs[e]] * accel[a_cols[e]]
        for i in range(n):
            accel[i] += force[s, i] / mass[i]
        scale = 0.0
        for i in range(m):
            b = reg[b_regs[i]]
            residual[i] = -b
            scale += b * b + drift[i] * drift[i]
            value[s, i] = reg[value_regs[i]]
            rate[s, i] = reg[rate_regs[i]]
        for e in range(a_regs.size):
            residual[a_rows[e]] += reg[a_regs[e]] * accel[a_cols[e]]
        gap[s, 0] = math.sqrt(np.sum(residual * residual))
        gap[s, 1] = math.sqrt(scale)
    return -1


_TEMPLATES = (_rhs, _guard, _samples)
#: compiled kernels per plant name and sources (built once per process)
_KERNELS: dict[tuple, tuple] = {}


def _kernels(plant: CompiledAccel):
    """``(dop853 kernels, samples kernel, its compile notice)`` around the plant's
    right-hand side (built once per process)."""
    key = (plant.name, plant.rhs, plant.guard, plant.sources)
    if key not in _KERNELS:
        sources = (__file__, compiled_dop853.__file__, *plant.sources)
        name = f'objective_{plant.name}'
        digest = compiled_dop853._digest(sources)
        bindings = {'_free_rhs': plant.rhs, '_free_guard': plant.guard}
        _, copies = compiled_dop853.specialise(_TEMPLATES, globals(), bindings, f'{name}_{digest}')
        dop853 = compiled_dop853.build(copies['_rhs'], copies['_guard'], name=name,
                                       sources=sources)  # fmt: skip
        notice = CompileNotice(f'{name} samples kernel', 10, copies['_samples'])
        _KERNELS[key] = (dop853, copies['_samples'], notice)
    return _KERNELS[key]


class CompiledObjective:
    """A written objective's law around its plant's `CompiledAccel`: the compiled
    continuous run and the force, residual and rows at recorded samples.

    Parameters
    ----------
    objective : Objective
        The rows (their sources name a row in errors; its Python evaluation says why a
        row is not defined).
    law_arrays : tuple
        ``(tape arrays, mass (n,), actuated, K (n, m) or (n, 0), rank of K, rcond)``: what
        `objective_force` reads.
    plant : CompiledAccel
    """

    def __init__(self, objective: Objective, law_arrays: tuple, plant: CompiledAccel):
        self.objective = objective
        self.law = law_arrays
        self.plant = plant
        self.event = np.full(2, -1.0)
        self.dop853, self.samples_kernel, self._notice = _kernels(plant)

    @property
    def params(self) -> tuple:
        """What the kernels read: the plant's, the law's and the event record."""
        return (self.plant.params, self.law, self.event)

    def _refusal(self, t: float, q: np.ndarray, v: np.ndarray, row: int) -> ObjectiveError:
        """The Python evaluation's error at a state where a row is not finite."""
        try:
            self.objective.evaluate(t, q, v)
        except ObjectiveError as exc:
            return exc
        source = self.objective.derived[row].source
        return ObjectiveError(f'{source.field}: A is not finite at t = {t:.9g} s')

    def run(self, q0, v0, duration: float, rtol: float, atol: float,
            record_period: float) -> Iterator[Segment]:  # fmt: skip
        """The closed loop from t = 0 at the record instants (`compiled_dop853.iterate`)."""
        self.event[:] = -1.0
        y0 = np.concatenate((np.asarray(q0, dtype=float), np.asarray(v0, dtype=float)))
        n = y0.size // 2
        segments = compiled_dop853.iterate(
            self.dop853, self.params, y0, (0.0, float(duration)), rtol, atol,
            float(record_period),
        )  # fmt: skip
        try:
            yield from segments
        except compiled_dop853.GuardTrippedError as exc:
            if exc.code >= n:
                raise self._undefined() from None
            raise self.plant.refused(exc.code, exc.t, exc.y) from None
        except RuntimeError:  # the step size collapsed: at a row that is not defined?
            if self.event[0] >= 0.0:
                raise self._undefined() from None
            raise

    def _undefined(self) -> ObjectiveError:
        """The row `_rhs` noted not finite, with the time."""
        source = self.objective.derived[int(self.event[0])].source
        return ObjectiveError(
            f'{source.field}: not defined at t = {self.event[1]:.9g} s (A or b is not finite)'
        )

    def solve_samples(self, t, q, v) -> tuple[np.ndarray, ...]:
        """``(force (k, n), gap (k, 2), rank (k,), value (k, m), rate (k, m))`` (`_samples`)
        at k samples ``t`` (k,), ``q, v`` (k, n); ObjectiveError where a row is not finite."""
        t = np.ascontiguousarray(t, dtype=float)
        q = np.ascontiguousarray(q, dtype=float)
        v = np.ascontiguousarray(v, dtype=float)
        k, n = q.shape
        m = self.objective.m
        force, gap = np.empty((k, n)), np.empty((k, 2))
        rank = np.empty(k, dtype=np.int64)
        value, rate = np.empty((k, m)), np.empty((k, m))
        if self._notice.pending:
            self._notice()
        bad = self.samples_kernel(self.params, t, q, v, force, gap, rank, value, rate)
        if bad >= 0:
            raise self._refusal(float(t[bad]), q[bad], v[bad], 0)
        return force, gap, rank, value, rate

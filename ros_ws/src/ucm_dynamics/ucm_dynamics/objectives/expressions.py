"""Objective expressions: scenario text -> sympy expression, by a whitelist (never `eval`).

The grammar (issue "Control objectives you write")::

    expr   := number | t | pi | PARAM | q[NAME] | v[NAME]
            | expr (+ | - | * | / | **) expr | -expr | +expr | (expr)
            | FUNC(expr) | atan2(expr, expr)
    FUNC   := sin cos tan exp log sqrt sinh cosh tanh
    NAME   := a coordinate name of /<plant>/state: m51, slave2, node31.r.z

The text is parsed by `ast.parse(text, mode='eval')` and the tree is walked with an explicit
whitelist of node types; anything else (attributes, calls of anything but the functions above,
strings, lambdas, comprehensions, comparisons, ...) is refused. The sympy expression is built
from the tree node by node, so no text ever reaches `eval`, `sympify` or `parse_expr`.

Limits are checked before parsing, so that hostile text is refused quickly and without a
traceback: at most `MAX_TEXT` characters, brackets nested at most `MAX_BRACKETS` deep, and
at most `MAX_NODES` tree nodes. Sub-expressions without a symbol are folded in floating
point as they are read (sympy never computes an exact huge power such as ``10**10**10``);
a folded constant that is not finite (``1e308**1e308``) is refused. Every float constant
(literal, param or folded) becomes a symbol ``k<j>`` whose value is passed to the compiled
function: sympy never rounds it (it prints floats to 15 digits), and the compiled
arithmetic is that of a hand-written law.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
import difflib
import math
import operator
import re

import sympy

__all__ = [
    'FUNCTIONS',
    'MAX_BRACKETS',
    'MAX_NODES',
    'MAX_TEXT',
    'ExpressionError',
    'Parsed',
    'SymbolTable',
    'constant_symbol',
    'coordinate_symbol',
    'parse',
    'time_symbol',
]

#: longest expression text [characters]
MAX_TEXT = 10_000
#: deepest nesting of ( and [
MAX_BRACKETS = 50
#: most nodes in the parsed tree
MAX_NODES = 20_000
#: deepest operator nesting once chains of + - and * / count as one level each
MAX_DEPTH = 100

#: the allowed functions: name -> (sympy function, number of arguments, float function)
FUNCTIONS = {
    'sin': (sympy.sin, 1, math.sin),
    'cos': (sympy.cos, 1, math.cos),
    'tan': (sympy.tan, 1, math.tan),
    'exp': (sympy.exp, 1, math.exp),
    'log': (sympy.log, 1, math.log),
    'sqrt': (sympy.sqrt, 1, math.sqrt),
    'sinh': (sympy.sinh, 1, math.sinh),
    'cosh': (sympy.cosh, 1, math.cosh),
    'tanh': (sympy.tanh, 1, math.tanh),
    'atan2': (sympy.atan2, 2, math.atan2),
}

#: names with a fixed meaning (not usable as params)
RESERVED = frozenset({'t', 'pi', 'q', 'v', *FUNCTIONS})

_BINARY = {
    ast.Add: (operator.add, '+'),
    ast.Sub: (operator.sub, '-'),
    ast.Mult: (operator.mul, '*'),
    ast.Div: (operator.truediv, '/'),
    ast.Pow: (operator.pow, '**'),
}
_CHAINS = {ast.Add: 'sum', ast.Sub: 'sum', ast.Mult: 'product', ast.Div: 'product'}
_EXACT_INT = 2**53
#: integer exponents of symbolic bases above this are taken as floats
_EXACT_POWER = 64


class ExpressionError(ValueError):
    """Text that is not an objective expression; the message says why, in one line."""


@dataclass(frozen=True)
class SymbolTable:
    """What names mean in an expression.

    Attributes
    ----------
    names : tuple of str
        The coordinate names, in state order (``q[NAME]``, ``v[NAME]``).
    params : dict
        Param name -> finite float.
    """

    names: tuple[str, ...]
    params: dict

    def __post_init__(self) -> None:
        object.__setattr__(self, '_index', {name: i for i, name in enumerate(self.names)})

    def index(self, name: str) -> int:
        """0-based index of coordinate `name` (ExpressionError with the closest names)."""
        index = self._index.get(name)
        if index is None:
            raise ExpressionError(f'unknown coordinate {name!r}{closest(name, self.names)}')
        return index


def closest(name: str, choices) -> str:
    """`` (closest: a, b)`` from `choices`, or '' when none is close."""
    matches = difflib.get_close_matches(name, list(choices), n=2, cutoff=0.6)
    return f' (closest: {", ".join(matches)})' if matches else ''


# Symbols carry no assumptions: with ``real=True`` sympy writes sqrt(x**2) as Abs(x), whose
# derivatives (sign, DiracDelta) have no float form.
def time_symbol() -> sympy.Symbol:
    return sympy.Symbol('t')


def coordinate_symbol(kind: str, index: int) -> sympy.Symbol:
    """``q<i>`` or ``v<i>`` (0-based state index)."""
    return sympy.Symbol(f'{kind}{index}')


def constant_symbol(index: int) -> sympy.Symbol:
    """``k<j>``: the j-th float constant of an expression."""
    return sympy.Symbol(f'k{index}')


@dataclass(frozen=True)
class Parsed:
    """A parsed expression.

    Attributes
    ----------
    expr : sympy.Expr
        In the symbols `time_symbol`, `coordinate_symbol` (``q<i>``, ``v<i>``) and
        `constant_symbol` (``k<j>``).
    q, v : tuple of int
        Sorted 0-based indices of the coordinates read as ``q[...]`` and ``v[...]``.
    constants : tuple of float
        The value of ``k<j>`` at position j.
    """

    expr: sympy.Expr
    q: tuple[int, ...]
    v: tuple[int, ...]
    constants: tuple[float, ...]


def check_limits(text: object) -> str:
    """The text itself, if it is a string within the limits (before any parsing)."""
    if not isinstance(text, str):
        raise ExpressionError(f'must be an expression in a string, got {type(text).__name__}')
    if len(text) > MAX_TEXT:
        raise ExpressionError(f'is {len(text)} characters long; at most {MAX_TEXT} are allowed')
    if not text.strip():
        raise ExpressionError('is empty')
    depth = deepest = 0
    for char in text:
        if char in '([{':
            depth += 1
            deepest = max(deepest, depth)
        elif char in ')]}':
            depth -= 1
    if deepest > MAX_BRACKETS:
        raise ExpressionError(f'nests brackets {deepest} deep; at most {MAX_BRACKETS} allowed')
    run = max((len(m.group()) for m in re.finditer(r'(?:[-+]\s*){2,}', text)), default=0)
    if run > MAX_BRACKETS:
        raise ExpressionError(f'has a run of {run} signs; at most {MAX_BRACKETS} allowed')
    return text


def parse_tree(text: str) -> ast.expr:
    """`ast.parse` of checked text (SyntaxError and parser limits -> ExpressionError)."""
    try:
        tree = ast.parse(text, mode='eval').body
    except SyntaxError as exc:
        raise ExpressionError(f'is not valid syntax ({exc.msg})') from None
    except (RecursionError, MemoryError, ValueError):
        raise ExpressionError('is too deeply nested to parse') from None
    count, deepest = _size(tree)
    if count > MAX_NODES:
        raise ExpressionError(f'has {count} syntax nodes; at most {MAX_NODES} are allowed')
    if deepest > MAX_DEPTH:
        raise ExpressionError(f'nests operators {deepest} deep; at most {MAX_DEPTH} allowed')
    return tree


def _size(tree: ast.AST) -> tuple[int, int]:
    """Node count and nesting depth (a chain of + - or of * / is one level), iteratively."""
    count = deepest = 0
    stack = [(tree, 1)]
    while stack:
        node, depth = stack.pop()
        count += 1
        deepest = max(deepest, depth)
        chain = _CHAINS.get(type(node.op)) if isinstance(node, ast.BinOp) else None
        for child in ast.iter_child_nodes(node):
            same = (
                chain is not None
                and child is node.left
                and isinstance(child, ast.BinOp)
                and _CHAINS.get(type(child.op)) == chain
            )
            stack.append((child, depth if same else depth + 1))
    return count, deepest


def parse(text: object, table: SymbolTable, *, velocities: bool = True) -> Parsed:
    """Parse objective text into a sympy expression.

    Parameters
    ----------
    text : str
        The expression (grammar in the module docstring).
    table : SymbolTable
        Coordinate names and params.
    velocities : bool
        Whether ``v[...]`` may appear (False for a holonomic row).

    Raises
    ------
    ExpressionError
        One line saying what is wrong (the caller adds which constraint and field).
    """
    tree = parse_tree(check_limits(text))
    walker = _Walker(table, velocities)
    expr = walker.symbolic(walker.build(tree))
    constants = tuple(walker.constants)
    return Parsed(expr, tuple(sorted(walker.q)), tuple(sorted(walker.v)), constants)


class _Walker:
    """Post-order walk with an explicit stack: the value of each node from its children's."""

    def __init__(self, table: SymbolTable, velocities: bool) -> None:
        self.table, self.velocities = table, velocities
        self.q: set[int] = set()
        self.v: set[int] = set()
        self.constants: list[float] = []
        self._symbols: dict[tuple, sympy.Symbol] = {}

    def symbolic(self, value) -> sympy.Expr:
        """A value as sympy: integers exact, floats as constant symbols."""
        if isinstance(value, int):
            return sympy.Integer(value)
        if not isinstance(value, float):
            return value
        key = (value, math.copysign(1.0, value))
        if key not in self._symbols:
            self._symbols[key] = constant_symbol(len(self.constants))
            self.constants.append(value)
        return self._symbols[key]

    def build(self, tree: ast.expr):
        values: dict[int, object] = {}
        stack = [(tree, False)]
        while stack:
            node, ready = stack.pop()
            if not ready:
                children = self._children(node)
                stack.append((node, True))
                stack.extend((child, False) for child in reversed(children))
                continue
            values[id(node)] = self._value(node, [values.pop(id(c)) for c in self._children(node)])
        return values[id(tree)]

    def _children(self, node: ast.AST) -> list[ast.expr]:
        """The sub-expressions to evaluate first; refuses every node type not whitelisted."""
        if isinstance(node, ast.BinOp):
            if type(node.op) not in _BINARY:
                raise ExpressionError(f'operator {_op_text(node.op)!r} is not allowed')
            return [node.left, node.right]
        if isinstance(node, ast.UnaryOp):
            if not isinstance(node.op, ast.USub | ast.UAdd):
                raise ExpressionError(f'operator {_op_text(node.op)!r} is not allowed')
            return [node.operand]
        if isinstance(node, ast.Call):
            return self._call_arguments(node)
        if isinstance(node, ast.Constant | ast.Name | ast.Subscript):
            return []
        raise ExpressionError(_refusal(node))

    def _call_arguments(self, node: ast.Call) -> list[ast.expr]:
        if not isinstance(node.func, ast.Name):
            raise ExpressionError(
                'only calls of the functions ' + _function_list() + ' are allowed'
            )
        name = node.func.id
        if name not in FUNCTIONS:
            raise ExpressionError(
                f'unknown function {name!r}{closest(name, FUNCTIONS)}; allowed: '
                + _function_list()
            )
        if node.keywords or any(isinstance(a, ast.Starred) for a in node.args):
            raise ExpressionError(f'{name}() takes plain arguments only')
        arity = FUNCTIONS[name][1]
        if len(node.args) != arity:
            raise ExpressionError(f'{name}() takes {arity} argument{"s" * (arity > 1)}')
        return list(node.args)

    def _value(self, node: ast.AST, args: list):
        if isinstance(node, ast.Constant):
            return _constant(node.value)
        if isinstance(node, ast.Name):
            return self._name(node.id)
        if isinstance(node, ast.Subscript):
            return self._coordinate(node)
        if isinstance(node, ast.UnaryOp):
            (operand,) = args
            return operand if isinstance(node.op, ast.UAdd) else -operand
        if isinstance(node, ast.BinOp):
            return self._binary(node.op, *args)
        function, _, numeric = FUNCTIONS[node.func.id]
        if all(isinstance(a, int | float) for a in args):
            return _fold(numeric, args, f'{node.func.id}({", ".join(map(repr, args))})')
        return function(*(self.symbolic(a) for a in args))

    def _binary(self, op: ast.AST, left, right):
        function, symbol = _BINARY[type(op)]
        if isinstance(left, int | float) and isinstance(right, int | float):
            if isinstance(op, ast.Pow):
                return _power(left, right)
            return _fold(function, [left, right], f'{left!r} {symbol} {right!r}')
        if isinstance(op, ast.Div) and isinstance(right, int | float) and right == 0:
            raise ExpressionError('division by zero')
        if isinstance(op, ast.Pow) and isinstance(right, int) and abs(right) > _EXACT_POWER:
            right = float(right)  # sympy would expand (2 x)**n into the exact integer 2**n
        return function(self.symbolic(left), self.symbolic(right))

    def _name(self, name: str):
        if name == 't':
            return time_symbol()
        if name == 'pi':
            return math.pi
        if name in self.table.params:
            return self.table.params[name]
        if name in ('q', 'v'):
            raise ExpressionError(f'{name} must be subscripted with a coordinate: {name}[NAME]')
        if name in FUNCTIONS:
            raise ExpressionError(f'{name} is a function: write {name}(...)')
        known = ('t', 'pi', *self.table.params)
        listed = ', '.join(self.table.params) or 'none'
        raise ExpressionError(f'unknown name {name!r}{closest(name, known)} (params: {listed})')

    def _coordinate(self, node: ast.Subscript):
        if not (isinstance(node.value, ast.Name) and node.value.id in ('q', 'v')):
            raise ExpressionError('only q[NAME] and v[NAME] may be subscripted')
        kind = node.value.id
        name = _dotted(node.slice)
        if name is None:
            raise ExpressionError(
                f'{kind}[...] takes a coordinate name such as m51, slave2 or node31.r.z'
            )
        index = self.table.index(name)
        if kind == 'v':
            if not self.velocities:
                raise ExpressionError(
                    f'v[{name}] in a holonomic row: phi(q, t) may not read velocities (write '
                    'the row as nonholonomic)'
                )
            self.v.add(index)
        else:
            self.q.add(index)
        return coordinate_symbol(kind, index)


def _function_list() -> str:
    return ', '.join(FUNCTIONS)


def _refusal(node: ast.AST) -> str:
    """Why a node type is refused, in words a scenario author knows."""
    if isinstance(node, ast.Attribute):
        return 'attribute access (.) is not allowed outside q[...] and v[...]'
    if isinstance(node, ast.Lambda):
        return 'lambda is not allowed'
    if isinstance(node, ast.Compare | ast.BoolOp | ast.IfExp):
        return 'comparisons and conditions are not allowed'
    if isinstance(node, ast.Tuple | ast.List | ast.Set | ast.Dict):
        return 'tuples, lists, sets and dicts are not allowed'
    if isinstance(node, ast.JoinedStr):
        return 'strings are not allowed'
    return (
        f'{type(node).__name__} is not allowed (numbers, t, pi, params, q[..], v[..], '
        '+ - * / **, and the functions ' + _function_list() + ' only)'
    )


def _op_text(op: ast.AST) -> str:
    return {
        ast.Mod: '%',
        ast.FloorDiv: '//',
        ast.MatMult: '@',
        ast.BitAnd: '&',
        ast.BitOr: '|',
        ast.BitXor: '^',
        ast.LShift: '<<',
        ast.RShift: '>>',
        ast.Invert: '~',
        ast.Not: 'not',
    }.get(type(op), type(op).__name__)


def _dotted(node: ast.AST) -> str | None:
    """``a.b.c`` of a Name/Attribute chain, None for anything else."""
    parts = []
    while isinstance(node, ast.Attribute):
        parts.append(node.attr)
        node = node.value
    if not isinstance(node, ast.Name):
        return None
    parts.append(node.id)
    return '.'.join(reversed(parts))


def _constant(value: object) -> int | float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        what = 'strings' if isinstance(value, str | bytes) else f'{type(value).__name__} values'
        raise ExpressionError(f'{what} are not allowed (numbers only)')
    if isinstance(value, int):
        if abs(value) < _EXACT_INT:
            return value
        value = float(value) if value.bit_length() < 1024 else math.inf
    return _finite(value, 'a number literal')


def _finite(value: float, what: str) -> float:
    if not math.isfinite(value):
        raise ExpressionError(f'{what} is not finite')
    return value


def _fold(function, args: list, text: str) -> int | float:
    """A numeric sub-expression evaluated in floating point, refused unless finite."""
    try:
        value = function(*args)
    except (OverflowError, ZeroDivisionError, ValueError):
        raise ExpressionError(f'{text} is not a finite real number') from None
    if isinstance(value, complex):
        raise ExpressionError(f'{text} is not a real number')
    if isinstance(value, int) and abs(value) < _EXACT_INT:
        return value
    return _finite(float(value), text)


def _power(base: int | float, exponent: int | float) -> int | float:
    """``base ** exponent`` of two numbers; exact for small integers, else a float."""
    text = f'{base!r} ** {exponent!r}'
    small = isinstance(base, int) and isinstance(exponent, int) and exponent >= 0
    if small and (base in (0, 1, -1) or exponent * math.log2(abs(base)) < 53):
        return base**exponent
    return _fold(math.pow, [float(base), float(exponent)], text)

"""The objective grammar refuses everything but the whitelist, quickly and in one line.

The bad inputs are those of the issue "Control objectives you write": code (``__import__``,
attributes, lambdas, strings), a 100 kB expression, 10 000 nested parentheses, a constant
that overflows; and the scenario mistakes (unknown coordinate with the closest names,
``v[...]`` in a holonomic row, a nonholonomic row without a velocity, an unknown param or
function). Each is refused by `ObjectiveError` before any sympy work that could take long.
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy

from ucm_dynamics import objectives
from ucm_dynamics.objectives import ObjectiveError
from ucm_dynamics.objectives.expressions import (
    MAX_TEXT,
    ExpressionError,
    SymbolTable,
    coordinate_symbol,
    parse,
    time_symbol,
)
from ucm_dynamics.scenarios import ScenarioError

LATTICE = tuple(f'm{i}' for i in range(1, 102))
BEAM = ('node31.r.x', 'node31.r.y', 'node31.r.z', 'node31.rx.x')
PARAMS = {'A': 0.5, 'w': 2.0}


def refusal(text: str, kind: str = 'holonomic', names=LATTICE, params=PARAMS) -> str:
    """The one-line message refusing row 2 of a scenario's constraints."""
    rows = [
        {'holonomic': f'q[{names[0]}]'},
        {'holonomic': f'q[{names[1]}]'},
        {kind: text},
    ]
    with pytest.raises(ObjectiveError) as caught:
        objectives.objective(rows, names, params)
    message = str(caught.value)
    assert '\n' not in message
    assert message.startswith(f'`control.constraints[2].{kind}`: '), message
    return message


@pytest.mark.parametrize(
    ('text', 'reason'),
    [
        ("__import__('os').system('touch x')", 'only calls of the functions'),
        ('().__class__', 'attribute access'),
        ('q[m1].real', 'attribute access'),
        ('lambda: 1', 'lambda is not allowed'),
        ("'q[m1]'", 'strings are not allowed'),
        ("f'{q}'", 'strings are not allowed'),
        ('[q[m1] for m1 in t]', 'ListComp is not allowed'),
        ('q[m1] if t else 0', 'conditions are not allowed'),
        ('q[m1] % 2', "operator '%'"),
        ('q[m1] // 2', "operator '//'"),
        ('(q[m1], 1)', 'tuples'),
        ('q', 'must be subscripted'),
        ('sin', 'is a function'),
        ('q[m1](2)', 'only calls of the functions'),
        ('sin(x=q[m1])', 'plain arguments'),
        ('atan2(q[m1])', 'takes 2 arguments'),
        ("q['m1']", 'takes a coordinate name'),
        ('q[m1:m3]', 'takes a coordinate name'),
        ('1j * q[m1]', 'complex values'),
        ('True * q[m1]', 'bool values'),
        ('q[m1] +', 'not valid syntax'),
        ('', 'is empty'),
    ],
)
def test_code_and_non_grammar_are_refused(text, reason):
    assert reason in refusal(text)


def test_a_100_kB_expression_is_refused_before_parsing():
    message = refusal('q[m1]+' * 16_666 + 'q[m1]')
    assert f'at most {MAX_TEXT}' in message


def test_10000_nested_parentheses_are_refused():
    assert 'at most' in refusal('(' * 10_000 + 'q[m1]' + ')' * 10_000)
    # within the length limit too: the bracket scan, not Python's parser, refuses
    assert 'nests brackets 4001 deep' in refusal('(' * 4000 + 'q[m1]' + ')' * 4000)


@pytest.mark.parametrize('text', ['-' * 9000 + 'q[m1]', 'q[m1]' + '**q[m1]' * 1500])
def test_deep_trees_within_the_length_limit_are_refused(text):
    refusal(text)


def test_a_long_sum_is_one_level_deep():
    parsed = parse('+'.join(f'q[m{i % 101 + 1}]' for i in range(1200)), SymbolTable(LATTICE, {}))
    assert parsed.q == tuple(range(101))


@pytest.mark.parametrize(
    'text', ['1e308**1e308', 'q[m1] * 1e308**1e308', '10**400', '2**2**2**2**2', '1e400']
)
def test_constants_that_overflow_are_refused(text):
    assert 'finite' in refusal(text)


def test_constants_are_folded_in_floats_not_by_sympy():
    # an exact 2**(10**9) would take sympy seconds; the exponent is taken as a float
    parsed = parse('(2*q[m1])**(10**9)', SymbolTable(LATTICE, {}))
    assert parsed.constants == (1e9,)


def test_unknown_coordinate_names_the_closest():
    message = refusal('q[m510] - 1')
    assert message.endswith("unknown coordinate 'm510' (closest: m51, m50)")
    beam = refusal('q[node31.r.w]', names=BEAM)
    assert "unknown coordinate 'node31.r.w' (closest: node31.r.z, node31.r.y)" in beam


def test_velocity_in_a_holonomic_row_is_refused():
    assert 'v[m40] in a holonomic row' in refusal('q[m1] - v[m40]')


def test_a_nonholonomic_row_must_involve_a_velocity():
    assert 'does not involve any velocity' in refusal('q[m1] - t', kind='nonholonomic')
    assert 'does not involve any velocity' in refusal('0 * v[m1] + q[m2]', kind='nonholonomic')


def test_a_holonomic_row_must_involve_a_coordinate():
    assert 'does not involve any coordinate' in refusal('sin(t) - A')


def test_unknown_param_and_function():
    assert refusal('B * q[m1]').endswith("unknown name 'B' (params: A, w)")
    message = refusal('sinc(q[m1])')
    assert "unknown function 'sinc' (closest: sin" in message


def test_not_finite_at_the_initial_state_names_the_row():
    rows = [{'holonomic': 'q[m1]'}, {'holonomic': 'log(q[m2])', 'c': 1.0, 'k': 1.0}]
    q0, v0 = np.zeros(101), np.zeros(101)
    with pytest.raises(ObjectiveError, match=r'constraints\[1\]\.holonomic`: not finite at the'):
        objectives.objective(rows, LATTICE, initial=(0.0, q0, v0))
    rows = [{'nonholonomic': 'v[m1] / q[m3]', 'gamma': 1.0}]
    with pytest.raises(ObjectiveError, match=r'constraints\[0\]\.nonholonomic`: not finite'):
        objectives.objective(rows, LATTICE, initial=(0.0, q0, v0))


@pytest.mark.parametrize(
    ('rows', 'message'),
    [
        ([], 'is empty'),
        ('q[m1]', 'must be a list'),
        ([{'holonomic': 'q[m1]', 'nonholonomic': 'v[m1]'}], 'exactly one of'),
        ([{'holonomic': 'q[m1]', 'gamma': 1.0}], '`control.constraints[0].gamma` is not a field'),
        ([{'nonholonomic': 'v[m1]', 'c': 1.0}], '`control.constraints[0].c` is not a field'),
        ([{'holonomic': 'q[m1]', 'c': -1.0}], '`control.constraints[0].c` must be finite'),
        ([{'holonomic': 'q[m1]', 'k': '2'}], '`control.constraints[0].k` must be a number'),
        ([{'holonomic': 'q[m1]', 'label': ''}], 'label` must be a non-empty string'),
        ([{'holonomic': 'q[m1]', 'label': 'a'}, {'holonomic': 'q[m2]', 'label': 'a'}], 'two rows'),
        ([{'holonomic': 7}], 'must be an expression in a string'),
    ],
)
def test_bad_constraint_lists(rows, message):
    with pytest.raises(ObjectiveError) as caught:
        objectives.objective(rows, LATTICE)
    assert message in str(caught.value)


@pytest.mark.parametrize(
    ('params', 'message'),
    [
        ({'t': 1.0}, 'reserved'),
        ({'sin': 1.0}, 'reserved'),
        ({'A': float('inf')}, '`control.params.A` must be finite'),
        ({'A': 'x'}, '`control.params.A` must be a number'),
        ({'A': True}, '`control.params.A` must be a number'),
        ({'1a': 1.0}, 'identifiers'),
    ],
)
def test_bad_params(params, message):
    with pytest.raises(ObjectiveError) as caught:
        objectives.objective([{'holonomic': 'q[m1]'}], LATTICE, params)
    assert message in str(caught.value)


def test_objective_errors_are_scenario_errors():
    # the CLI's one-line refusal with exit 2 for bad scenarios covers them
    assert issubclass(ObjectiveError, ScenarioError)
    assert not issubclass(ExpressionError, ScenarioError)


def test_the_tree_becomes_the_sympy_expression():
    table = SymbolTable(BEAM, {'A': 0.5})
    parsed = parse('-A*sin(2*t) + q[node31.r.z]**2 / 3 - +pi', table)
    t, z = time_symbol(), coordinate_symbol('q', 2)
    k0, k1 = sympy.Symbol('k0'), sympy.Symbol('k1')
    expected = k0 * sympy.sin(2 * t) + z**2 / 3 - k1
    assert sympy.simplify(parsed.expr - expected) == 0
    assert parsed.q == (2,) and parsed.v == ()
    assert parsed.constants == (-0.5, np.pi)  # -A folded: a float constant

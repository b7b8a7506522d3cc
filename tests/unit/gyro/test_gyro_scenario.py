"""Gyro scenario builder: the three built-ins as the spec reads Tables 4.1-4.3, the field
list, and bad input as one-line errors naming the field (spec §3.6, issue 8)."""

import math

from gyro_helpers import EXAMPLES, parts, resolved
import numpy as np
import pytest

from ucm_dynamics import scenarios
from ucm_dynamics.gyro import NoControl, SyncLaw
from ucm_dynamics.gyro.scenario import FIELDS, build_parts
from ucm_dynamics.scenarios.schema import Field

KINDS = {'int', 'float', 'str', 'bool', 'floats', 'ints', 'optional_float', 'strs', 'matrix'}


def test_fields_are_plant_specific_and_well_formed():
    names = [f.name for f in FIELDS]
    assert len(names) == len(set(names))
    assert all(isinstance(f, Field) and f.kind in KINDS for f in FIELDS)
    assert all(n.startswith(('gyros.', 'control.')) for n in names)
    for field in FIELDS:
        if field.choices:
            assert field.default in field.choices
    # the defaults alone are Example 1
    defaults = resolved('gyro_ex1_sine_chain')
    for field in FIELDS:
        node = defaults
        for part in field.name.split('.'):
            node = node[part]
        assert node == field.default, field.name


@pytest.mark.parametrize('name', EXAMPLES)
def test_builtin_examples_build(name):
    data = resolved(name)
    assert data['plant'] == 'gyros'
    integrator = {k: data['integrator'][k] for k in ('method', 'rtol', 'atol')}
    assert integrator == {'method': 'DOP853', 'rtol': 1e-9, 'atol': 1e-12}
    run = {k: data['run'][k] for k in ('duration', 'record_period')}
    assert run == {'duration': 100.0 if 'ex3' in name else 200.0, 'record_period': 0.01}
    system, q0, v0, law, actuated, names = build_parts(data)
    n = len(data['gyros']['slaves']['params'])
    assert names == ('master', *(f'slave{i + 1}' for i in range(n)))
    assert actuated.tolist() == list(range(1, n + 1))
    assert q0.shape == v0.shape == (n + 1,)
    assert isinstance(law, SyncLaw) and (law.c, law.k, law.solver) == (1.0, 2.0, 'closed_form')
    assert system.names == names


def test_example_readings_of_the_spec():
    ex1, q0, v0, *_ = parts('gyro_ex1_sine_chain')
    np.testing.assert_array_equal(q0, [-1.0, 0.5, 1.0, 0.5, 0.5])
    np.testing.assert_array_equal(v0, [0.5, 1.0, -0.5, 1.0, 0.5])
    assert [b.params for b in ex1.coupling.bonds] == [(2.0,), (1.5,), (2.5,)]
    assert ex1.master.parameter_sets() == [[10.5, 1.0, 0.5, 0.02, 38.7, 2.2, 1.0]]
    ex2, q0, v0, *_ = parts('gyro_ex2_incidence')
    assert q0[1] == q0[0] and v0[1] == v0[0]  # slave 1 starts on the master
    assert sorted(b.type for b in ex2.coupling.bonds) == sorted(
        ['toda', 'linear', 'sine', 'sine', 'linear', 'linear_cubic']
    )
    ex3, q0, v0, *_ = parts('gyro_ex3_toda_nonsleeping')
    assert ex3.form == 'non_sleeping' and np.all(q0 > 0)
    np.testing.assert_allclose(ex3.inertia, [1 / 2.5, 1 / 1.35, 1.0, 1 / 1.04, 1.0])
    assert [b.params for b in ex3.coupling.bonds] == [(1.2, 0.11), (1.5, 0.13), (1.25, 0.105)]


def test_control_none_gives_the_uncontrolled_system():
    _, q0, v0, law, actuated, _ = parts('gyro_ex1_sine_chain', {'control.law': 'none'})
    assert isinstance(law, NoControl) and law.is_zero
    assert np.array_equal(law(0.0, q0, v0), np.zeros(5))
    assert actuated.tolist() == [1, 2, 3, 4]


def test_coupling_none_and_uk_solver():
    system, _, _, law, _, _ = parts(
        'gyro_ex1_sine_chain', {'gyros.coupling.kind': 'none', 'control.solver': 'uk'}
    )
    assert system.coupling.bonds == () and law.solver == 'uk'


EX1 = 'gyro_ex1_sine_chain'
EX2 = 'gyro_ex2_incidence'
EX3 = 'gyro_ex3_toda_nonsleeping'
SLAVES = [[10.0, 1.0, 0.5, 0.05, 35.5, 2.0, 1.0]] * 4


@pytest.mark.parametrize(
    ('name', 'changes', 'match'),
    [
        (EX1, {'gyros.form': 'awake'}, '`gyros.form` must be one of sleeping, non_sleeping'),
        (EX1, {'gyros.master.params': [10.5, 1, 0.5]}, '`gyros.master.params` of `master`'),
        (EX1, {'gyros.slaves.params': [*SLAVES[:3], [1, 2]]}, 'of `slave4` must hold 7'),
        (EX3, {'gyros.form': 'sleeping'}, '`gyros.master.params` of `master` must hold 7'),
        (EX1, {'gyros.slaves.params': []}, '`gyros.slaves.params` must hold at least one'),
        (EX1, {'gyros.slaves.initial': [[0.5, 1, 0]] * 3}, 'one row per slave \\(4\\); got 3'),
        (EX1, {'gyros.master.initial': [1.0]}, '`gyros.master.initial` must be \\[theta0'),
        (EX1, {'gyros.master.initial': [math.pi, 0, 0]}, '`gyros.master.initial` of gyro'),
        (
            EX3,
            {'gyros.slaves.initial': [[0.5, 1, 0], [-1, 0, 0], [1, 0, 0], [1, 0, 0]]},
            r'`gyros.slaves.initial\[1\]` of gyro `slave2`: θ0 = -1.0 is on the other side',
        ),
        (
            EX3,
            {'gyros.slaves.initial': [[0.5, 1, 0], [0.0, 0, 0], [1, 0, 0], [1, 0, 0]]},
            r'`gyros.slaves.initial\[1\]` of gyro `slave2`: θ0 = 0.0 is at a singularity',
        ),
        (EX1, {'gyros.coupling.kind': 'mesh'}, '`gyros.coupling.kind` must be one of'),
        (EX1, {'gyros.coupling.types': ['spring']}, 'type must be one of sine, toda'),
        (EX1, {'gyros.coupling.params': [[2.0], [1.5]]}, '`gyros.coupling.params` must hold'),
        (EX1, {'gyros.coupling.incidence': [[0, 1], [1, 0]]}, 'only used with'),
        (
            EX2,
            {'gyros.coupling.incidence': [[0, 1, 0, 2, 3], [0, 0, 4, 0, 5]] + [[0] * 5] * 3},
            '`gyros.coupling.incidence` must be symmetric',
        ),
        (
            EX2,
            {
                'gyros.coupling.incidence': [
                    [1, 1, 0, 2, 3],
                    [1, 0, 4, 0, 5],
                    [0, 4, 0, 6, 0],
                    [2, 0, 6, 0, 0],
                    [3, 5, 0, 0, 0],
                ]
            },
            '`gyros.coupling.incidence` must have a zero diagonal',
        ),
        (
            EX2,
            {
                'gyros.coupling.incidence': [
                    [0, 0, 1, 0, 0, 0],
                    [0, 0, 1, 0, 2, 3],
                    [1, 1, 0, 4, 0, 5],
                    [0, 0, 4, 0, 6, 0],
                    [0, 2, 0, 6, 0, 0],
                    [0, 3, 5, 0, 0, 0],
                ]
            },
            'couples the master to slave 2; the master must stay uncoupled',
        ),
        (EX1, {'control.c': 0.0}, r'`control.c` must lie in \(0, inf\]'),
        (EX1, {'control.k': -1.0}, r'`control.k` must lie in \(0, inf\]'),
        (EX1, {'control.law': 'energy'}, '`control.law` must be one of sync, none'),
    ],
)
def test_bad_input_is_a_one_line_error_naming_the_field(name, changes, match):
    with pytest.raises(ValueError, match=match) as info:
        scenarios.load(name, changes)
    message = str(info.value)
    assert '\n' not in message and message.startswith('`')


@pytest.mark.parametrize(('gain', 'value'), [('c', 0.0), ('k', -1.0)])
def test_the_builder_refuses_gains_the_schema_would(gain, value):
    data = resolved(EX1)
    data['control'][gain] = value  # past the schema: the builder checks it again
    with pytest.raises(ValueError, match=f'`control.{gain}` must be a finite number > 0'):
        build_parts(data)

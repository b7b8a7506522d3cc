"""Beam constraints in nodal coordinates and the control fields (spec beam.md §8, §12).

Oracles: the thesis's printed A_f of Ex. 1-3 (eq. 6.15, 6.19 with [R-19], Ex. 3's
[O I3 O]); A_f = A B with the clamp's Boolean B; the closed-form circle derivatives of eq.
6.32 (beta, gamma) and central differences; one-line errors naming the field.
"""

from __future__ import annotations

import numpy as np
import pytest

from ucm_dynamics.beam import BeamModel
from ucm_dynamics.beam import constraints as bc
from ucm_dynamics.beam.control import BeamTrackingLaw
from ucm_dynamics.beam.control_scenario import EXAMPLES, FIELDS, build_control, load_example
from ucm_dynamics.constraints import LinearConstraint, selection_matrix, stack

L, R, OMEGA, ALPHA = 0.35, 0.05, 200.0, 40.0


@pytest.fixture(scope='module')
def model30():
    return BeamModel.from_params(n_elements=30, backend='numba')


@pytest.fixture(scope='module')
def partial5():
    return BeamModel.from_params(n_elements=5, clamp='partial')


def _law(model, control):
    return build_control(model, {'control': {'law': 'tracking', **control}})[0]


# --- the circle family ---------------------------------------------------------------------


def test_smooth_circle_acceleration_is_eq_6_32():
    path = bc.CircleTrajectory([L, 0, 0], R, OMEGA, alpha=ALPHA)
    for t in (0.0, 0.003, 0.0171, 0.2):
        e = np.exp(-ALPHA * t)
        beta = -R * (ALPHA**2 * e + OMEGA**2 * (1 - e))
        gamma = 2 * R * ALPHA * OMEGA * e
        s, c = np.sin(OMEGA * t), np.cos(OMEGA * t)
        expected = [0.0, beta * s + gamma * c, beta * c - gamma * s]
        scale = R * OMEGA**2
        assert np.allclose(
            path.acceleration(t), expected, rtol=0, atol=8 * np.finfo(float).eps * scale
        )
        assert np.array_equal(path.position(t)[0], L)


@pytest.mark.parametrize('alpha', [0.0, ALPHA])
@pytest.mark.parametrize('axes', [('y', 'z'), ('x', 'z'), ('z', 'y')])
def test_circle_derivatives_are_central_differences(alpha, axes):
    path = bc.CircleTrajectory([0.1, -0.02, 0.03], R, OMEGA, alpha=alpha, phase=0.3, axes=axes)
    h = 1e-6  # [s]; central-difference error ~ h^2 |p'''| / 6 ~ R w^3 h^2 / 6 = 7e-8 m/s
    for t in (0.0021, 0.05, 0.31):
        velocity = (path.position(t + h) - path.position(t - h)) / (2 * h)
        acceleration = (path.velocity(t + h) - path.velocity(t - h)) / (2 * h)
        assert np.allclose(path.velocity(t), velocity, rtol=0, atol=R * OMEGA**3 * h * h)
        assert np.allclose(path.acceleration(t), acceleration, rtol=0, atol=R * OMEGA**4 * h * h)
        p, p_dot, p_ddot = path.state(t)
        assert np.allclose(p, path.position(t), rtol=1e-15, atol=1e-17)
        assert np.allclose(p_dot, path.velocity(t), rtol=1e-14, atol=1e-15)
        assert np.allclose(p_ddot, path.acceleration(t), rtol=1e-14, atol=1e-12)
    assert np.linalg.norm(path.position(1.234) - path.centre) <= R * (1 + 1e-15)


def test_ex4_start_velocity_is_eq_6_31():
    path = bc.CircleTrajectory([L, 0, 0], R, OMEGA, alpha=ALPHA)
    assert np.array_equal(path.position(0.0), [L, 0, 0])
    assert np.allclose(path.velocity(0.0), [0, 0, R * ALPHA], rtol=1e-15)  # (0, 0, 2) m/s


# --- A_f of the four examples ---------------------------------------------------------------


def test_ex1_rows_are_eq_6_15(model30):
    law = load_example(EXAMPLES[0]).law
    expected = np.hstack([np.zeros((12, 12 * 29)), np.eye(12)])
    assert law.m == 12 and np.array_equal(law.A_f, expected)
    assert law.names[:3] == ('node31.r.x', 'node31.r.y', 'node31.r.z')
    assert law.names[3] == 'node31.rx.x' and law.names[-1] == 'node31.rz.z'


def test_ex2_rows_are_eq_6_19(model30):
    law = load_example(EXAMPLES[1]).law
    expected = set()
    for i in range(1, 4):  # A_f(i, 12(2 n_e / 3 - 1) + i) = 1, 1-based
        expected.add(12 * (2 * 30 // 3 - 1) + i - 1)
    for j in range(1, 13):  # A_f(3 + j, 12 (n_e - 1) + j) = 1 
        expected.add(12 * 29 + j - 1)
    rows = {int(np.flatnonzero(row)[0]) for row in law.A_f}
    assert law.m == 15 and rows == expected
    assert np.all(np.count_nonzero(law.A_f, axis=1) == 1) and np.all(law.A_f.sum(axis=1) == 1)


@pytest.mark.parametrize('name', EXAMPLES[2:])
def test_ex3_ex4_rows_are_the_tip_position(name):
    law = load_example(name).law
    expected = np.hstack([np.zeros((3, 12 * 29)), np.eye(3), np.zeros((3, 9))])
    assert np.array_equal(law.A_f, expected)


@pytest.mark.parametrize('name', EXAMPLES)
def test_reduced_rows_are_A_times_B(name):
    example = load_example(name)
    law, clamp = example.law, example.model.clamp
    A = np.vstack([g.constraint.A_rows for g in law.constraints])
    assert np.array_equal(law.A_f, A @ clamp.selection_matrix())
    # b_f = b: the e-space and f-space rows give the same right-hand side and error
    rng = np.random.default_rng(4)
    q = example.q0 + 1e-3 * rng.standard_normal(example.q0.size)
    v = rng.standard_normal(q.size)
    e, e_dot = clamp.expand(q), np.zeros(clamp.n_coordinates)
    e_dot[clamp.free] = v
    _, b_e = stack([g.constraint for g in law.constraints], 0.0123, e, e_dot)
    assert np.allclose(law.rhs(0.0123, q, v), b_e, rtol=1e-14, atol=1e-12)
    phi_e = np.concatenate([g.constraint.error(0.0123, e) for g in law.constraints])
    assert np.allclose(law.constraint_error(0.0123, q, v)[1], phi_e, rtol=0, atol=1e-16)


def test_examples_start_as_the_thesis_says():
    ex3, ex4 = load_example(EXAMPLES[2]), load_example(EXAMPLES[3])
    _, phi, phi_dot = ex3.law.constraint_error(0.0, ex3.q0, ex3.v0)
    assert np.allclose(phi, [0, 0, -R], atol=1e-17) and np.allclose(phi_dot, [0, -R * OMEGA, 0])
    _, phi, phi_dot = ex4.law.constraint_error(0.0, ex4.q0, ex4.v0)
    assert np.max(np.abs(phi)) == 0.0 and np.max(np.abs(phi_dot)) <= 1e-15
    tip = ex4.model.free_index(30, '1', 0)
    assert np.allclose(ex4.v0[tip : tip + 3], [0, 0, 2.0])
    assert np.count_nonzero(ex4.v0) == 1 and not np.any(ex3.v0)
    for name in EXAMPLES[:2]:
        ex = load_example(name)
        _, phi, phi_dot = ex.law.constraint_error(0.0, ex.q0, ex.v0)
        assert np.max(np.abs(phi)) == 0.0 and not np.any(phi_dot)


def test_partial_clamp_allows_the_free_root_coordinates(partial5):
    law = _law(partial5, {'fix_coordinates': ['node1.rx.x', 'node1.rz.z', 'node6.r.z']})
    assert law.names == ('node1.rx.x', 'node1.rz.z', 'node6.r.z')
    assert law.A_f.shape == (3, partial5.n_free)
    with pytest.raises(
        ValueError, match=r'`control.fix_coordinates` constrains node1.r.x, .*clamp'
    ):
        _law(partial5, {'fix_coordinates': ['node1.r.x']})


# --- redundant and inconsistent rows -------------------------------------------------------


def test_redundant_consistent_rows_give_the_same_force(model30):
    rng = np.random.default_rng(7)
    q0, _ = model30.initial_state()
    q = q0 + 1e-5 * rng.standard_normal(q0.size)
    v = 1e-2 * rng.standard_normal(q0.size)
    plain = _law(model30, {'fix_nodes': [31, 21]})
    redundant = _law(
        model30,
        {
            'fix_nodes': [31, 21],
            'fix_coordinates': ['node31.r.x', 'node31.rz.z'],
            'track': {'nodes': [21, 31]},  # both at their start positions, as the fixed rows
        },
    )
    assert redundant.m == 24 + 2 + 6 and redundant.rank == plain.rank == plain.m == 24
    u = plain(0.01, q, v)
    assert np.allclose(redundant(0.01, q, v), u, rtol=0, atol=1e-9 * np.max(np.abs(u)))


def test_linear_combination_rows_are_redundant(model30):
    """A general e-space row (x_21 + x_31 = 2L/3 + L) on top of the two selections."""
    rng = np.random.default_rng(8)
    q0, _ = model30.initial_state()
    q, v = q0 + 1e-5 * rng.standard_normal(q0.size), 1e-2 * rng.standard_normal(q0.size)
    pins = [bc.prescribed_position(model30, 21), bc.prescribed_position(model30, 31)]
    n_e = model30.clamp.n_coordinates
    row = selection_matrix([240, 360], n_e).sum(axis=0)
    combination = bc.NodalConstraint(
        LinearConstraint(row, [row @ model30.reference.reshape(-1)]),
        np.array([240]),
        ('x21+x31',),
        'custom',
    )
    base = BeamTrackingLaw(model30, pins)
    extra = BeamTrackingLaw(model30, [*pins, combination])
    assert extra.rank == base.rank == 6 and extra.m == 7
    u = base(0.0, q, v)
    assert np.allclose(extra(0.0, q, v), u, rtol=0, atol=1e-9 * np.max(np.abs(u)))
    shifted = bc.NodalConstraint(
        LinearConstraint(row, [row @ model30.reference.reshape(-1) + 1e-3]),
        np.array([240]),
        ('x21+x31',),
        'custom',
    )
    message = r'`control.track`, `custom`: inconsistent constraint rows on node21.r.x, node31.r.x'
    with pytest.raises(ValueError, match=message):
        BeamTrackingLaw(model30, [*pins, shifted])


@pytest.mark.parametrize(
    ('control', 'message'),
    [
        (
            {
                'fix_nodes': [31],
                'track': {'nodes': [31], 'center': [[L, 0, 0]], 'radius': R, 'omega': OMEGA},
            },
            r'`control.fix_nodes`, `control.track`: inconsistent constraint rows on node31.r.y, '
            r'node31.r.z \(',
        ),
        (
            {'fix_nodes': [31], 'track': {'nodes': [31], 'c': 10.0}},
            r'`control.fix_nodes`, `control.track`: .* on node31.r.x, node31.r.y, node31.r.z \(',
        ),
        (
            {'track': {'nodes': [21, 21], 'center': [[0.2, 0, 0], [0.21, 0, 0]]}},
            r'`control.track`: inconsistent constraint rows on node21.r.x \(',
        ),
    ],
)
def test_inconsistent_rows_are_rejected(model30, control, message):
    with pytest.raises(ValueError, match=message):
        _law(model30, control)


# --- bad input: one line naming the field ---------------------------------------------------


@pytest.mark.parametrize(
    ('control', 'message'),
    [
        ({'fix_nodes': [1]}, r'`control.fix_nodes` constrains node1.r.x, .* full clamp'),
        ({'fix_nodes': [0]}, r'`control.fix_nodes` names node 0; .* nodes 1..31'),
        ({'fix_nodes': [32]}, r'`control.fix_nodes` names node 32'),
        ({'track': {'nodes': [32]}}, r'`control.track.nodes` names node 32'),
        ({'track': {'nodes': [1]}}, r'`control.track.nodes` constrains node1.r.x'),
        ({'fix_coordinates': ['node31.q.x']}, r'`control.fix_coordinates` entry .*vector'),
        ({'fix_coordinates': ['tip']}, r'`control.fix_coordinates` entry .*node<k>'),
        (
            {'track': {'nodes': [31], 'center': [[L, 0, 0]], 'radius': 0.4, 'omega': 1.0}},
            r'`control.track.radius`: the circle of node 31 is out of reach',
        ),
        (
            {'track': {'nodes': [21], 'center': [[0.3, 0, 0]], 'radius': 0.01, 'omega': 1.0}},
            r'`control.track.center`: the circle of node 21 is out of reach',
        ),
        (
            {'track': {'nodes': [21], 'center': [[0.0, 0.0, 0.3]]}},
            r'`control.track.center`: position of node 21 is 0.3 m from the clamp',
        ),
        ({'track': {'nodes': [21, 31], 'radius': [0.01, 0.02, 0.03]}}, r'`control.track.radius`'),
        ({'track': {'nodes': [31], 'radius': -0.01}}, r'`control.track.radius` must be finite'),
        ({'track': {'nodes': [31], 'radius': 0.01, 'plane': ['yy']}}, r'`control.track.plane`'),
        ({'track': {'nodes': [31], 'center': [[L, 0]]}}, r'`control.track.center` rows'),
        ({'fix_nodes': [31], 'fix_c': -1.0}, r'`control.fix_c` must be finite and >= 0'),
        ({}, r'`control.law` tracking needs constraints'),
    ],
)
def test_bad_control_fields_name_the_field(model30, control, message):
    with pytest.raises(ValueError, match=message) as error:
        _law(model30, control)
    assert '\n' not in str(error.value)


def test_unknown_law_and_none(model30):
    with pytest.raises(ValueError, match=r'`control.law` must be one of none, tracking'):
        build_control(model30, {'control': {'law': 'pid'}})
    law, q0, v0 = build_control(model30, {'control': {'law': 'none', 'fix_nodes': [31]}})
    assert law is None
    assert np.array_equal(q0, model30.initial_state()[0]) and not np.any(v0)


def test_fields_cover_the_builtin_yamls():
    from importlib import resources

    import yaml

    allowed = {'int', 'float', 'str', 'bool', 'floats', 'ints', 'optional_float', 'strs', 'matrix'}
    names = {f.name for f in FIELDS}
    assert all(f.name.startswith('control.') and f.kind in allowed for f in FIELDS)
    assert len(names) == len(FIELDS)

    def flat(tree, prefix=''):
        for key, value in tree.items():
            if isinstance(value, dict):
                yield from flat(value, f'{prefix}{key}.')
            else:
                yield f'{prefix}{key}'

    for name in EXAMPLES:
        path = resources.files('ucm_dynamics.scenarios').joinpath('builtin', f'{name}.yaml')
        raw = yaml.safe_load(path.read_text())
        assert raw['name'] == name and raw['plant'] == 'beam'
        assert set(flat(raw['control'], 'control.')) <= names


def test_linear_constraint_in_reduced_coordinates():
    """``R q - r = R B f - (r - R C)`` for q = B f + C (constraints.LinearConstraint.reduced)."""
    rng = np.random.default_rng(3)
    n, free = 6, np.array([1, 2, 4, 5])
    C = np.zeros(n)
    C[[0, 3]] = [0.7, -1.1]
    rows = rng.standard_normal((2, n))
    target = lambda t: np.array([np.sin(t), t * t])  # noqa: E731
    velocity = lambda t: np.array([np.cos(t), 2 * t])  # noqa: E731
    acceleration = lambda t: np.array([-np.sin(t), 2.0])  # noqa: E731
    full = LinearConstraint(rows, target, velocity, acceleration, c=3.0, k=2.0)
    reduced = full.reduced(free, C)
    f, f_dot = rng.standard_normal(4), rng.standard_normal(4)
    q, v = C.copy(), np.zeros(n)
    q[free], v[free] = f, f_dot
    assert np.array_equal(reduced.A_rows, rows[:, free])
    assert np.allclose(reduced.error(0.3, f), full.error(0.3, q), rtol=0, atol=1e-15)
    assert np.allclose(reduced.rows(0.3, f, f_dot)[1], full.rows(0.3, q, v)[1], atol=1e-14)
    mixed = np.zeros(n)
    mixed[[0, 2]] = 1.0  # q0 + q2 = 1.2, with q0 = C0 = 0.7 removed: f[1] = 0.5
    constant = LinearConstraint(mixed, [1.2]).reduced(free, C)
    assert np.allclose(constant.error(0.0, f), [f[1] - 0.5], rtol=0, atol=1e-15)
    with pytest.raises(ValueError, match=r'`A_rows` rows \[0\] act only on removed coordinates'):
        LinearConstraint(selection_matrix([0], n), [0.7]).reduced(free, C)
    with pytest.raises(ValueError, match='`indices` must be 0-based'):
        selection_matrix([6], n)


def test_centres_may_be_given_flat(model30):
    """ROS parameters carry no nested lists: [x1, y1, z1, x2, y2, z2] equals the rows."""
    rows = {'nodes': [21, 31], 'center': [[0.2, 0, 0.01], [L, 0, 0]], 'radius': [0, R]}
    flat = {**rows, 'center': [0.2, 0, 0.01, L, 0, 0], 'omega': OMEGA}
    a = _law(model30, {'track': {**rows, 'omega': OMEGA}})
    b = _law(model30, {'track': flat})
    q, v = model30.initial_state()
    assert np.array_equal(a.rhs(0.1, q, v), b.rhs(0.1, q, v))
    assert np.array_equal(a.constraint_error(0.1, q, v)[1], b.constraint_error(0.1, q, v)[1])
    with pytest.raises(ValueError, match=r'`control.track.center` given flat'):
        _law(model30, {'track': {**flat, 'center': [0.2, 0, 0.01, L]}})

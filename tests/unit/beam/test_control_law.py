"""The beam's UK control force (spec beam.md §12) against independent formulations.

Oracles: the general fundamental equation `fundamental.uk_force` (SVD of A M^(-1/2) with the
dense reduced mass, form 1) and `uk_force_gram` (form 2); the constraint library's `stack`;
the thesis's printed right-hand sides b_f of Ex. 3 (eq. 6.25) and Ex. 4 (eq. 6.32, [R-10]);
the constrained acceleration satisfying ``A_f f'' = b_f``; ``A_f M_f^-1 A_f^T`` against a dense
inverse, and its tip-position block ``(m_f^-1)_pp I_3`` (spec §12).
"""

from __future__ import annotations

import numpy as np
import pytest
from scenario_runs import run

from ucm_dynamics.beam.control import BeamTrackingLaw
from ucm_dynamics.beam.control_scenario import EXAMPLES, load_example
from ucm_dynamics.constraints import stack
from ucm_dynamics.fundamental import MassMatrix, uk_force, uk_force_gram

EPS = np.finfo(float).eps
R, OMEGA, C_GAIN, K_GAIN, ALPHA = 0.05, 200.0, 160.0, 6400.0, 40.0


@pytest.fixture(scope='module')
def examples():
    return {name: load_example(name) for name in EXAMPLES}


@pytest.fixture(scope='module')
def bent(examples):
    """A realistic state: 10 ms of free fall from rest (``beam_30_sri``: 30 elements, Verlet
    2.6e-6 s), for the controlled examples' beam (the same 30-element layout)."""
    model = examples[EXAMPLES[0]].model
    free_fall = run('beam_30_sri', {'run.duration': 0.01, 'run.record_period': 0.01})
    assert free_fall.model.params == model.params
    return model, free_fall.q[-1], free_fall.v[-1]


@pytest.fixture(scope='module')
def dense_mass(bent):
    model = bent[0]
    return MassMatrix.from_dense(model.mass_solver.dense())


@pytest.mark.parametrize('name', EXAMPLES)
def test_force_is_the_general_uk_force(examples, bent, dense_mass, name):
    model, q, v = bent
    law = examples[name].law
    t = 0.0173
    A, b = stack(law.reduced, t, q, v)  # the library's rows, independently of the law
    a = model.accel(t, q, v)
    u = law(t, q, v)
    # Round-off of two backward-stable computations: the law's is ~cond(G) eps, the dense
    # references' (eigh of M_f, cond(M_f) = 6e6) up to cond(M_f) eps, relative to the force,
    # amplified by the cancellation in y = b - A a (|A a| / |y|).
    cond = np.linalg.cond(law.gram) + np.linalg.cond(dense_mass.to_dense())
    y = b - A @ a
    tol = cond * EPS * (1 + np.linalg.norm(A @ a) / np.linalg.norm(y))
    for solver in (uk_force, uk_force_gram):
        reference = solver(A, b, a, dense_mass)
        assert reference.rank == law.rank == law.m
        assert np.linalg.norm(u - reference.force) <= tol * np.linalg.norm(reference.force)
    assert np.linalg.norm(u) > 0


@pytest.mark.parametrize('name', EXAMPLES)
def test_constrained_acceleration_satisfies_the_rows(examples, bent, name):
    model, q, v = bent
    law = examples[name].law
    t = 0.0311
    u, accel = law.force_and_accel(t, q, v)
    A, b = law.rows(t, q, v)
    a_free = model.accel(t, q, v)
    residual = np.abs(A @ accel - b)
    cond = np.linalg.cond(law.gram)
    assert np.max(residual) <= 30 * cond * EPS * np.max(np.abs(A @ a_free) + np.abs(b))
    generic = model.accel(t, q, v, law(t, q, v))
    assert np.allclose(accel, generic, rtol=0, atol=1e3 * EPS * np.max(np.abs(generic)))
    assert np.allclose(u, law(t, q, v), rtol=0, atol=1e3 * EPS * np.max(np.abs(u)))
    assert np.allclose(law.closed_loop_accel(t, q, v), accel, rtol=0, atol=0)
    others = np.setdiff1d(np.arange(model.n_free), law.actuated)
    assert not np.any(u[others])  # Q_c = A_f^T lambda lives on the constrained columns


def test_gram_is_constant_and_the_tip_block_is_a_scalar(examples):
    law = examples[EXAMPLES[2]].law
    model = law.model
    inverse = np.linalg.inv(model.mass_solver.dense())  # test only: the law never forms it
    assert np.allclose(law.gram, law.A_f @ inverse @ law.A_f.T, rtol=1e-12, atol=0)
    tip = model.free_index(30, '1', 0) // 3  # scalar row of the tip position in m_f
    m_inverse = np.linalg.inv(model.mass_solver.matrix)[tip, tip]
    assert np.allclose(law.gram, m_inverse * np.eye(3), rtol=1e-12, atol=0)
    full = examples[EXAMPLES[0]].law
    assert np.allclose(full.gram, full.A_f @ inverse @ full.A_f.T, rtol=1e-10, atol=0)
    assert 1e6 < np.linalg.cond(full.gram) < 3e6  # spec §15: cond(A M_f^-1 A^T) ~ 1.7e6


def test_ex3_rhs_is_eq_6_25(examples, bent):
    model, q, v = bent
    law = examples[EXAMPLES[2]].law
    tip = model.free_index(30, '1', 0)
    for t in (0.0, 0.0123, 0.3):
        y, z, ydot, zdot = q[tip + 1], q[tip + 2], v[tip + 1], v[tip + 2]
        s, c = np.sin(OMEGA * t), np.cos(OMEGA * t)
        expected = [
            -C_GAIN * v[tip] - K_GAIN * (q[tip] - 0.35),  # x row: 0 on the manifold
            -R * OMEGA**2 * s - C_GAIN * (ydot - R * OMEGA * c) - K_GAIN * (y - R * s),
            -R * OMEGA**2 * c - C_GAIN * (zdot + R * OMEGA * s) - K_GAIN * (z - R * c),
        ]
        assert np.allclose(law.rhs(t, q, v), expected, rtol=1e-13, atol=1e-10)


def test_ex4_rhs_is_eq_6_32(examples, bent):
    _, q, v = bent
    law = examples[EXAMPLES[3]].law
    for t in (0.0, 0.0123, 0.3):
        e = np.exp(-ALPHA * t)
        beta = -R * (ALPHA**2 * e + OMEGA**2 * (1 - e))
        gamma = 2 * R * ALPHA * OMEGA * e
        s, c = np.sin(OMEGA * t), np.cos(OMEGA * t)
        expected = [0.0, beta * s + gamma * c, beta * c - gamma * s]
        assert np.allclose(law.rhs(t, q, v), expected, rtol=1e-14, atol=1e-12)


def test_the_law_is_pure(examples, bent):
    _, q, v = bent
    law = examples[EXAMPLES[1]].law
    q_copy, v_copy = q.copy(), v.copy()
    first = law(0.01, q, v)
    assert np.array_equal(law(0.01, q, v), first)
    assert np.array_equal(q, q_copy) and np.array_equal(v, v_copy)
    names, phi, phi_dot = law.constraint_error(0.01, q, v)
    assert len(names) == phi.size == phi_dot.size == 15
    with pytest.raises(ValueError):
        law.W[0, 0] = 1.0  # the precomputed factors are read-only


def test_no_constraints_give_no_force(examples, bent):
    model, q, v = bent
    law = BeamTrackingLaw(model, ())
    assert law.m == 0 and not np.any(law(0.0, q, v))
    assert np.array_equal(law.closed_loop_accel(0.0, q, v), model.accel(0.0, q, v))


def test_node_forces_are_the_position_entries(examples, bent):
    model, q, v = bent
    law = examples[EXAMPLES[1]].law
    u = law(0.02, q, v)
    nodes, forces = law.node_forces(u)
    assert nodes == (21, 31) == law.actuated_nodes()
    for node, force in zip(nodes, forces, strict=True):
        index = model.free_index(node - 1, '1', 0)
        assert np.array_equal(force, u[index : index + 3])

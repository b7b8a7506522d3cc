"""Controlled beam runs: the thesis's four examples on short horizons (spec beam.md §12-§13).

Oracles: the constraint errors the thesis reports (~1e-10 Ex. 1, ~1e-8 Ex. 2); the control
force only in x and z by the xz-symmetry of the problem (Figs. 6.2, 6.5); the exact
stabilised error of Ex. 3, phi(t) = (phi0 + (phi0' + 80 phi0) t) e^(-80 t) (spec §12); Ex. 4
on the manifold from its consistent start; first-order convergence of sample-and-hold in the
control period; unstable steps stopped with the time and the step. The full 0.5 s numbers
are in docs/beam.md (``benchmarks/beam_control_examples.py``).
"""

from __future__ import annotations

import numpy as np
import pytest

from ucm_dynamics.beam.constraints import coordinate_names
from ucm_dynamics.beam.control import (
    BeamInstabilityError,
    BeamTrackingLaw,
    InstabilityGuard,
    run_continuous,
    run_sampled,
)
from ucm_dynamics.beam.control_scenario import EXAMPLES, load_example

R, OMEGA = 0.05, 200.0


def _out_of_plane(model):
    """f indices that the xz-symmetry keeps at zero: r.y, rx.y, rz.y, ry.x, ry.z."""
    names = coordinate_names(model)
    odd = {'r.y', 'rx.y', 'rz.y', 'ry.x', 'ry.z'}
    return np.array([i for i, name in enumerate(names) if name.split('.', 1)[1] in odd])


@pytest.mark.parametrize(('name', 'bound'), [(EXAMPLES[0], 1e-10), (EXAMPLES[1], 1e-8)])
def test_clamped_and_pinned_nodes_stay_put_with_forces_in_x_and_z(name, bound):
    example = load_example(name)
    law, model = example.law, example.model
    run = run_continuous(law, example.q0, example.v0, 0.01, 'verlet', example.dt, 1e-3)
    assert example.dt == 2.6e-6 and example.method == 'verlet'
    assert np.max(np.abs(run.phi)) <= bound  # thesis Fig. 6.3 / 6.6 orders
    assert np.max(np.abs(run.phi_dot)) <= bound / 1e-3
    nodes, forces = zip(*(law.node_forces(u) for u in run.u[1:]), strict=True)
    forces = np.array(forces)  # (records, actuated nodes, 3)
    assert nodes[0] == ((31,) if name == EXAMPLES[0] else (21, 31))
    peak = np.max(np.abs(forces))
    assert peak > 1e-3  # the clamp carries part of the weight (0.26 N in all)
    assert np.max(np.abs(forces[:, :, 1])) <= 1e-12 * peak  # F_y ~ 0 (symmetry)
    for node in range(forces.shape[1]):
        assert np.max(np.abs(forces[:, node, 2])) > 1e-2 * peak  # F_z
        assert np.max(np.abs(forces[:, node, 0])) > 1e-6 * peak  # F_x (axial, small early on)
    odd = _out_of_plane(model)
    assert np.max(np.abs(run.u[:, odd])) <= 1e-12 * np.max(np.abs(run.u))
    assert np.max(np.abs(run.q[:, odd])) <= 1e-13  # round-off seeds only (~1e-15 by 0.01 s)


def test_ex3_error_is_the_exact_stabilised_solution():
    example = load_example(EXAMPLES[2])
    run = run_continuous(example.law, example.q0, example.v0, 0.005, 'rk4', 2.5e-6, 2.5e-4)
    t = run.t
    exact_y = (0.0 + (-R * OMEGA + 80 * 0.0) * t) * np.exp(-80 * t)  # phi0 = 0, phi0' = -R w
    exact_z = (-R + (0.0 + 80 * -R) * t) * np.exp(-80 * t)  # phi0 = -R, phi0' = 0
    assert np.max(np.abs(run.phi[:, 1] - exact_y)) <= 1e-13  # spec §15: ~2e-15
    assert np.max(np.abs(run.phi[:, 2] - exact_z)) <= 1e-13
    assert np.max(np.abs(run.phi[:, 0])) <= 1e-13  # x stays at L
    assert np.abs(run.phi[-1, 1]) > 0.03  # the large transient (peak 0.046 m near 1/80 s)


def test_ex4_starts_and_stays_on_the_manifold():
    example = load_example(EXAMPLES[3])
    run = run_continuous(example.law, example.q0, example.v0, 0.005, 'rk4', 2.5e-6, 2.5e-4)
    assert np.max(np.abs(run.phi)) <= 1e-13  # thesis Fig. 6.14: ~1e-14
    assert np.max(np.abs(run.phi_dot)) <= 1e-10
    tip = example.model.free_index(30, '1', 0)
    radius = np.hypot(run.q[:, tip + 1], run.q[:, tip + 2])
    assert np.allclose(radius, R * (1 - np.exp(-40 * run.t)), rtol=0, atol=1e-13)
    # so the tip is within 1 % of R from ln(100)/alpha = 0.115 s on (thesis: "reaches the
    # circle at about 0.15 s"; the full 0.5 s run is in docs/beam.md)
    path = example.law.constraints[0].trajectory
    grid = np.arange(0.0, 0.2, 1e-4)
    near = [abs(np.hypot(*path.position(t)[1:]) - R) <= 0.01 * R for t in grid]
    assert grid[np.argmax(near)] == pytest.approx(np.log(100) / 40, abs=1e-4)


def test_sample_and_hold_converges_at_first_order_in_the_period():
    example = load_example(EXAMPLES[3], n_elements=6, control={'track': {'nodes': [7]}})
    errors = []
    for period in (2e-5, 1e-5):
        run = run_sampled(example.law, example.q0, example.v0, 0.005, period, 'rk4', 2.5e-6)
        errors.append(np.max(np.abs(run.phi)))
        assert not np.any(run.u[0])  # nothing applied before the first tick
        assert np.array_equal(run.u[1], example.law(0.0, example.q0, example.v0))
    assert 1.7 < errors[0] / errors[1] < 2.3  # held force: error ~ P
    assert errors[1] < 1e-4


def test_unstable_step_stops_with_time_step_and_limit():
    example = load_example(EXAMPLES[0])
    free = BeamTrackingLaw(example.model, ())
    with pytest.raises(BeamInstabilityError) as error:  # 2.9e-6 > 2/omega_max = 2.736e-6
        run_continuous(free, example.q0, example.v0, 0.01, 'verlet', 2.9e-6, 1e-4)
    message = str(error.value)
    assert message.startswith('beam run unstable at t = 0.000')
    assert 'dt = 2.9e-06 s, verlet' in message and '(step ' in message
    assert 'estimated stable step at the last good state' in message and '2.73' in message
    assert '\n' not in message


def test_guard_checks():
    example = load_example(EXAMPLES[0])
    model, q0, v0 = example.model, example.q0, example.v0
    guard = InstabilityGuard(model, 2.6e-6, 'verlet', record_period=1e-3)
    guard(0.0, q0, v0)
    guard(1e-3, q0, v0 + 1e-3)  # a small change passes
    with pytest.raises(
        BeamInstabilityError, match=r'at t = 0.002 s \(step 770 of .*energy jumped'
    ):
        guard(2e-3, q0, v0 + 100.0)  # T = 0.5 * 0.026 kg * (100 m/s)^2 ~ 130 J
    bad = q0.copy()
    bad[5] = np.nan
    with pytest.raises(BeamInstabilityError, match='non-finite state'):
        InstabilityGuard(model, None)(0.0, bad, v0)
    far = q0.copy()
    far[model.free_index(30, '1', 0)] = 10.0
    with pytest.raises(BeamInstabilityError, match='a node is 10 m from the clamp'):
        InstabilityGuard(model, None)(0.0, far, v0)
    limit = InstabilityGuard(model, 3e-6, 'verlet', limit_period=0.01)
    with pytest.raises(
        BeamInstabilityError, match=r'above the verlet stability limit 2.736e-06 s'
    ):
        limit(0.0, q0, v0)

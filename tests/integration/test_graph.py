"""The ROS graph end to end: real clock, plant, controller and recorder processes.

Physics asserted: lockstep runs are deterministic and equal the in-process sample-and-hold
simulation; sim time is respected; the energy reaches H*. Spec: issue 3 "Invariants";
lattice_and_gyros.md §2.5.
"""

from __future__ import annotations

from graph_helpers import DURATION, PERIOD, recorded_states, small_scenario
import numpy as np
import pytest

from ucm_bringup.launch import run_graph
from ucm_dynamics.simulate import simulate_sampled

pytestmark = pytest.mark.ros


@pytest.fixture(scope='module')
def runs(tmp_path_factory):
    """Two multi-process lockstep runs and one single-process run of the small scenario."""
    tmp = tmp_path_factory.mktemp('graph')
    scenario = small_scenario()
    out = {}
    for name, single in (('a', False), ('b', False), ('single', True)):
        summary = run_graph(
            scenario,
            mode='lockstep',
            out=tmp / f'{name}.mcap',
            duration=DURATION,
            control_period=PERIOD,
            single_process=single,
            participant_timeout=10.0,
            show_progress=False,
        )
        assert summary.ok, (summary.failed, summary.reason, summary.logs)
        out[name] = (summary, recorded_states(summary.out))
    return scenario, out


@pytest.fixture(scope='module')
def embedded(runs):
    """`simulate_sampled` of the same scenario: (t_k, q_k, v_k, u_{k-1}) per tick."""
    scenario = runs[0]
    rows = []
    simulate_sampled(
        scenario.model,
        scenario.law,
        scenario.q0,
        scenario.v0,
        DURATION,
        PERIOD,
        scenario.integrator,
        recorder=lambda t, q, v, u: rows.append((t, q.copy(), v.copy(), u.copy())),
    )
    return {
        't': np.array([r[0] for r in rows]),
        'q': np.array([r[1] for r in rows]),
        'v': np.array([r[2] for r in rows]),
        'u': np.array([r[3] for r in rows]),
    }


def test_two_lockstep_runs_are_bit_identical(runs):
    a, b = runs[1]['a'][1], runs[1]['b'][1]
    for key in ('stamp', 'q', 'v', 'effort', 'control_stamp', 'control'):
        assert a[key].shape == b[key].shape, key
        assert np.array_equal(a[key], b[key]), key


@pytest.mark.parametrize('name', ['a', 'single'])
def test_lockstep_equals_in_process_sample_and_hold(runs, embedded, name):
    rec = runs[1][name][1]
    ticks = round(DURATION / PERIOD)
    assert rec['stamp'].size == ticks + 1
    assert np.allclose(rec['stamp'] * 1e-9, embedded['t'], rtol=0, atol=1e-15)
    scale = np.max(np.abs(embedded['q'])) + np.max(np.abs(embedded['v']))
    assert np.max(np.abs(rec['q'] - embedded['q'])) <= 1e-12 * scale
    assert np.max(np.abs(rec['v'] - embedded['v'])) <= 1e-12 * scale
    u_scale = np.max(np.abs(embedded['u']))
    assert u_scale > 1.0  # the control did act
    assert np.max(np.abs(rec['effort'] - embedded['u'])) <= 1e-12 * u_scale


def test_one_state_and_one_control_per_tick(runs):
    rec = runs[1]['a'][1]
    ticks = np.arange(round(DURATION / PERIOD) + 1) * round(PERIOD * 1e9)
    assert np.array_equal(rec['stamp'], ticks)
    # the controller answers every state, the last one included, stamped like the state
    assert np.array_equal(rec['control_stamp'], ticks)


def test_sim_time_nothing_before_first_clock_and_strictly_increasing(runs):
    rec = runs[1]['a'][1]
    first_clock = rec['clock'][0]
    assert first_clock == 0
    for key in ('stamp', 'control_stamp', 'clock'):
        stamps = rec[key]
        assert stamps[0] >= first_clock
        assert np.all(np.diff(stamps) > 0), key
    # every state answers a tick the clock published
    assert set(rec['stamp']).issubset(set(rec['clock']))


def test_energy_reaches_target(runs):
    scenario = runs[0]
    rec = runs[1]['a'][1]
    h_star = scenario.data['control']['h_star']
    h = np.array([scenario.model.energy(q, v) for q, v in zip(rec['q'], rec['v'], strict=True)])
    assert abs(h[0] - 36.27065) < 1e-4  # spec §5.1: u(3) + u(-3) of the Toda 2/1 spring
    assert abs(h[-1] - h_star) <= 1e-6 * h_star
    # the plant's own energy topic says the same
    stamp, values = rec['energy'][-1]
    assert stamp == rec['stamp'][-1]
    assert values['total'] == pytest.approx(h[-1], rel=1e-14)
    assert values['target'] == h_star


def test_state_effort_is_the_control_of_the_previous_tick(runs):
    rec = runs[1]['a'][1]
    actuated = runs[0].actuated
    assert np.all(rec['effort'][0] == 0.0)
    assert np.array_equal(rec['effort'][1:, actuated], rec['control'][:-1])


def test_uk_solver_node_equals_closed_form(runs, tmp_path):
    """The controller's general UK solver (pinv of A M^-1/2, eq. 3.15) and the closed form
    (eq. 3.18) are two formulations of one force, so the lockstep runs agree. Not to
    round-off: in the first ticks the actuated velocities are ~1e-11 m/s, A is nearly rank
    deficient and the pinv cut-off changes the (tiny, ~1e-6 N) force in its 3rd digit; measured
    max difference 3.6e-8 N against a peak force of 13.6 N."""
    summary = run_graph(
        small_scenario(**{'control.solver': 'uk'}),
        mode='lockstep',
        out=tmp_path / 'uk.mcap',
        duration=DURATION,
        control_period=PERIOD,
        single_process=True,
        show_progress=False,
    )
    assert summary.ok, (summary.failed, summary.reason)
    uk, closed = recorded_states(summary.out), runs[1]['single'][1]
    assert np.array_equal(uk['stamp'], closed['stamp'])
    scale = np.max(np.abs(closed['control']))
    assert np.max(np.abs(uk['control'] - closed['control'])) <= 1e-8 * scale
    assert np.max(np.abs(uk['q'] - closed['q'])) <= 1e-8 * np.max(np.abs(closed['q']))

"""The generic controller of a written objective in a ROS graph: lockstep equals the
embedded sample-and-hold run bit for bit, on the lattice and on the gyros.

``python -m ucm_controllers.constraints`` learns its plant from the ``plant`` parameter; its
``/objective/constraint_error`` carries each row's phi and phi' named by label.
"""

from __future__ import annotations

from graph_helpers import PERIOD
import numpy as np
import pytest
from test_citizen import assert_same_run, embedded_states, states_of

from ucm_bringup.launch import run_graph
from ucm_bringup.mcap_reader import read_run
from ucm_dynamics import scenarios
from ucm_msgs_py import codecs, topics

pytestmark = pytest.mark.ros

DURATION = 0.5


SMALL_FOLLOW = {
    'lattice.n': 11,
    'initial.q': {6: 3.0},
    'control.actuators': [6],  # the energy law's field, checked whatever the law
    'control.actuated': ['m6'],
    'control.constraints': [
        {'holonomic': 'q[m6] - A*sin(w*t)', 'c': 4.0, 'k': 4.0, 'label': 'follow'}
    ],
}


@pytest.mark.parametrize(
    ('name', 'overrides'), [('lattice_follow_sine', SMALL_FOLLOW), ('gyro_sync_written', {})]
)
def test_lockstep_equals_embedded_sample_and_hold(tmp_path, name, overrides):
    scenario = scenarios.load(name, overrides)
    summary = run_graph(
        scenario,
        mode='lockstep',
        out=tmp_path / 'graph.mcap',
        duration=DURATION,
        control_period=PERIOD,
        participant_timeout=20.0,
        show_progress=False,
    )
    assert summary.ok, (summary.failed, summary.reason, summary.logs)
    state = topics.state_topic(scenario.plant)
    expected = embedded_states(scenario, tmp_path, 'embedded', DURATION)
    got = states_of(summary.out, state)
    assert_same_run(got, expected)
    assert np.abs(got[3]).max() > 0.1  # the control did act
    run = read_run(summary.out)
    errors = [codecs.state_from_msg(m) for _, m in run.topics['/objective/constraint_error']]
    assert len(errors) == round(DURATION / PERIOD) + 1
    labels = [*(row.source.label for row in scenario.law.objective.derived), 'uk_residual']
    message = run.topics['/objective/constraint_error'][0][1]
    assert list(message.name) == labels

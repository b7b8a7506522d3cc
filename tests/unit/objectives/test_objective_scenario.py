"""A written objective as scenario data: the schema kinds, overrides, YAML and ROS parameters.

The ``control.params`` mapping and the ``control.constraints`` list of mappings survive the
round trips the nodes and ``ucm show`` depend on; a key of ``control.params`` is set by
``--set control.params.A=...``; wrong shapes are refused in one line.
"""

from __future__ import annotations

import numpy as np
import pytest

from ucm_dynamics import scenarios
from ucm_dynamics.scenarios import ScenarioError


def test_every_plant_offers_the_constraints_law():
    for name in ('lattice_follow_sine', 'gyro_sync_written', 'beam_clamp_written'):
        scenario = scenarios.load(name)
        assert scenario.data['control']['law'] == 'constraints'
        assert scenario.controller.module == 'ucm_controllers.constraints'
        assert scenario.controller.diagnostics == ('constraint_error',)


def test_ros_parameters_and_yaml_rebuild_the_same_objective(tmp_path):
    scenario = scenarios.load('gyro_sync_written', {'control.params': {'A': 0.25}})
    params = scenario.to_ros_params()
    assert isinstance(params['control.constraints'], str)  # YAML flow text: ROS has no maps
    again = scenarios.from_ros_params(params)
    assert again.data == scenario.data
    path = tmp_path / 'shown.yaml'
    path.write_text(scenario.to_yaml())
    assert scenarios.load(str(path)).data == scenario.data
    t, q, v = 0.3, scenario.q0 + 0.1, scenario.v0 - 0.2
    np.testing.assert_array_equal(again.law(t, q, v), scenario.law(t, q, v))


def test_set_reaches_a_key_of_the_params_mapping():
    scenario = scenarios.load('lattice_follow_sine', ['control.params.A=0.8'])
    assert scenario.data['control']['params'] == {'A': 0.8, 'w': 2.0}
    _, _, value, _ = scenario.law.objective.evaluate(np.pi / 4, scenario.q0, scenario.v0)
    assert value[0] == pytest.approx(3.0 - 0.8)
    with pytest.raises(ScenarioError, match=r'`control\.nope\.A` is not a scenario field'):
        scenarios.load('lattice_follow_sine', ['control.nope.A=1'])


@pytest.mark.parametrize(
    ('override', 'message'),
    [
        ({'control.params': 3}, '`control.params` must be a mapping'),
        ({'control.constraints': {'holonomic': 'q[m1]'}}, 'must be a list of mappings'),
        ({'control.constraints': ['q[m1]']}, 'must be a list of mappings'),
        ({'control.actuated': 'm51'}, '`control.actuated` must be a list of strings'),
    ],
)
def test_wrong_shapes_are_refused(override, message):
    with pytest.raises(ScenarioError) as caught:
        scenarios.load('lattice_follow_sine', override)
    assert message in str(caught.value) and '\n' not in str(caught.value)

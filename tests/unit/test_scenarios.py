"""Scenario loading, overrides, YAML round trips and the ROS-parameter round trip."""

import numpy as np
import pytest
import yaml

from ucm_dynamics import scenarios


@pytest.mark.parametrize('name', scenarios.builtin_names())
def test_every_builtin_loads_and_round_trips(name, tmp_path):
    sc = scenarios.load(name)
    assert sc.name == name
    path = tmp_path / 'copy.yaml'
    path.write_text(sc.to_yaml())
    again = scenarios.load(str(path))
    assert again.data == sc.data
    assert np.array_equal(again.q0, sc.q0) and np.array_equal(again.v0, sc.v0)
    assert len(sc.coordinate_names) == sc.q0.size
    # every plant's scenario survives the generic ROS-parameter flattening exactly
    ros = scenarios.from_ros_params(sc.to_ros_params())
    assert ros.data == scenarios.from_ros_params(ros.to_ros_params()).data
    assert ros.to_ros_params() == sc.to_ros_params()
    assert np.array_equal(ros.q0, sc.q0) and np.array_equal(ros.v0, sc.v0)
    assert np.array_equal(ros.actuated, sc.actuated)
    assert ros.control_period == sc.control_period and ros.integrator == sc.integrator


def test_seeded_draws_are_reproducible_and_the_seed_matters():
    a = scenarios.load('ex1_inhomogeneous')
    b = scenarios.load('ex1_inhomogeneous')
    c = scenarios.load('ex1_inhomogeneous', {'lattice.random.seed': 1})
    assert np.array_equal(a.model.masses, b.model.masses)
    assert not np.array_equal(a.model.masses, c.model.masses)
    assert a.seed == 17711 and c.seed == 1


def test_overrides_from_command_line_strings():
    sc = scenarios.load('ex1_homogeneous', ['control.h_star=120', 'control.actuators=[1, 2]'])
    assert sc.data['control']['h_star'] == 120.0
    assert list(sc.actuated) == [0, 1]


def test_user_file_sets_per_mass_values(tmp_path):
    path = tmp_path / 'mine.yaml'
    path.write_text(
        yaml.safe_dump(
            {
                'name': 'mine',
                'plant': 'lattice',
                'lattice': {
                    'n': 4,
                    'boundary': 'fixed-free',
                    'masses': [1, 2, 3, 4],
                    'kinds': 1,
                    'a': [1, 1, 2, 2],
                    'b': 0.5,
                },
                'initial': {'q': [0.1, 0, 0, 0], 'v': {4: -0.2}},
                'control': {'actuators': [4], 'h_star': 1.0},
            }
        )
    )
    sc = scenarios.load(str(path))
    assert list(sc.model.masses) == [1, 2, 3, 4]
    assert sc.v0[3] == -0.2 and sc.q0[0] == 0.1


@pytest.mark.parametrize('text', ['a: [1, 2', '- just\n- a list'])
def test_bad_yaml_is_a_one_line_error(tmp_path, text):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(scenarios.ScenarioError) as info:
        scenarios.load(str(path))
    assert '\n' not in str(info.value)


def test_unknown_scenario_name():
    with pytest.raises(scenarios.ScenarioError, match='`SCENARIO`'):
        scenarios.load('no_such_scenario')


@pytest.mark.parametrize(
    ('overrides', 'field'),
    [
        ({'integrator.dt': 1e-5}, '`integrator.dt`'),
        ({'beam.n_elements': 0}, '`beam.n_elements`'),
        ({'beam.mu': -1.0}, '`beam.mu`'),
        ({'beam.element': 'quadratic'}, '`beam.element`'),
        ({'beam.kappa': 0.0}, '`beam.kappa`'),
    ],
)
def test_bad_beam_input_names_the_parameter(overrides, field):
    with pytest.raises(scenarios.ScenarioError, match=field) as info:
        scenarios.load('beam_8_verlet', overrides)
    assert '\n' not in str(info.value)


def test_a_scenario_without_plant_names_the_choices(tmp_path):
    path = tmp_path / 'noplant.yaml'
    path.write_text('name: x\nlattice: {n: 3}\n')
    with pytest.raises(scenarios.ScenarioError, match='`plant` must be given: one of lattice'):
        scenarios.load(str(path))


@pytest.mark.parametrize(
    ('text', 'value'),
    [('1e-12', 1e-12), ('1e3', 1000.0), ('-2.5E+2', -250.0), ('.5', 0.5), ('010', 10)],
)
def test_yaml_1_2_numbers_in_files_and_overrides(tmp_path, text, value):
    """PyYAML's YAML 1.1 reads 1e-12 as a string; ucm reads YAML 1.2 scalars everywhere."""
    assert scenarios.parse_overrides([f'x={text}']) == {'x': value}
    assert scenarios.parse_yaml(f'x: {text}') == {'x': value}
    if 0 < value < 1:
        assert (
            scenarios.load('ex1_homogeneous', [f'integrator.rtol={text}']).integrator.rtol == value
        )


@pytest.mark.parametrize('text', ['yes', 'no', 'on', 'off', 'y', 'n'])
def test_yaml_1_1_booleans_stay_strings(text):
    assert scenarios.parse_overrides([f'x={text}']) == {'x': text}
    with pytest.raises(scenarios.ScenarioError, match=r'`control\.insist` must be true or false'):
        scenarios.load('ex1_homogeneous', [f'control.insist={text}'])

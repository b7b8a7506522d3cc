"""BeamModel: parameter validation, rest state, equations of motion (spec §1, §8–§10)."""

import numpy as np
import pytest

from ucm_dynamics.beam import BeamModel, BeamParams, diagnostics


@pytest.mark.parametrize(
    ('overrides', 'name'),
    [
        ({'n_elements': 0}, '`n_elements`'),
        ({'n_elements': 1001}, '`n_elements`'),
        ({'n_elements': 2.5}, '`n_elements`'),
        ({'n_elements': True}, '`n_elements`'),
        ({'element': 'shell'}, '`element`'),
        ({'integration': 'exact'}, '`integration`'),
        ({'backend': 'cuda'}, '`backend`'),
        ({'length': -0.35}, '`length`'),
        ({'density': float('inf')}, '`density`'),
        ({'gravity': -9.81}, '`gravity`'),
        ({'kappa': -1.0}, '`kappa`'),
        ({'material': 'mooney_rivlin', 'mu10': -1.0}, '`mu10`'),
        ({'material': 'ogden'}, '`material`'),
        ({'colour': 'red'}, 'colour'),
    ],
)
def test_bad_parameters_are_one_line_value_errors(overrides, name):
    with pytest.raises(ValueError, match=name) as info:
        BeamModel.from_params(**overrides)
    assert '\n' not in str(info.value)


def test_thesis_defaults():
    p = BeamParams()
    assert (p.element, p.clamp, p.integration, p.n_elements) == ('classical', 'full', 'sri', 8)
    assert p.density * p.width * p.height * p.length == pytest.approx(0.0263375)
    assert p.material.mu10 == pytest.approx(1.906036e6 / 2)


def test_rest_state_is_horizontal_stress_free_and_has_zero_energy():
    model = BeamModel.from_params(n_elements=6)
    f0, v0 = model.initial_state()
    np.testing.assert_allclose(diagnostics.tip_position(model, f0), [0.35, 0, 0], atol=1e-16)
    # U_el cancels I1 - 3 at every quadrature point: its round-off is a few ulps of the
    # energy scale mu10 * 3 * volume (7.8e-15 J here), and it differs by CPU (libm, FMA)
    p = model.params
    roundoff = p.material.mu10 * 3 * p.width * p.height * p.length * np.finfo(float).eps
    assert model.energy(f0, v0) == pytest.approx(0.0, abs=8 * roundoff)
    a = model.accel(0.0, f0, v0)
    # at rest M_f a = Q_ext,f exactly (no elastic force); the beam starts to fall along −z
    np.testing.assert_allclose(model.mass_solver.dense() @ a, model.gravity_force_f, atol=1e-9)
    tip_z = model.free_index(6, '1', 2)
    assert a[tip_z] < 0 and a[model.free_index(6, '1', 1)] == 0.0


def test_control_force_enters_linearly():
    model = BeamModel.from_params(n_elements=3, clamp='partial')
    f0, v0 = model.initial_state()
    rng = np.random.default_rng(40)
    u = rng.standard_normal(model.n_free)
    difference = model.accel(0.0, f0, v0, u) - model.accel(0.0, f0, v0)
    np.testing.assert_allclose(model.mass_solver.dense() @ difference, u, atol=1e-9)


def test_energy_pieces_match_their_definitions():
    model = BeamModel.from_params(n_elements=4, clamp='partial')
    rng = np.random.default_rng(41)
    f = model.initial_state()[0] + 1e-3 * rng.standard_normal(model.n_free)
    v = rng.standard_normal(model.n_free)
    e = model.energies(f, v)
    assert e['kinetic'] == pytest.approx(0.5 * v @ model.mass_solver.dense() @ v, rel=1e-13)
    # V_grav = ρ g ∫ r_z dV: for a rigid lift by dz it is m g dz
    lifted = model.initial_state()[0].copy()
    for node in range(1, 5):
        lifted[model.free_index(node, '1', 2)] += 0.01
    partial_mass = model.params.density * model.params.width * model.params.height * 0.35
    assert model.gravitational_energy(lifted) > 0
    assert model.gravitational_energy(lifted) < partial_mass * 9.81 * 0.01
    assert e['total'] == pytest.approx(e['kinetic'] + e['elastic'] + e['gravitational'])


def test_importing_the_beam_pulls_in_neither_rclpy_nor_numba():
    import subprocess
    import sys

    code = (
        'import sys; from ucm_dynamics.beam import BeamModel; '
        'BeamModel.from_params(n_elements=2).accel(0.0, *BeamModel.from_params(n_elements=2)'
        '.initial_state()); print("rclpy" in sys.modules, "numba" in sys.modules)'
    )
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ['False', 'False']

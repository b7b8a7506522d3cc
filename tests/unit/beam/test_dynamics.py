"""Free fall of the cantilever: locking under full integration (thesis §5.8.1), SRI,
energy conservation, incompressibility, Verlet vs RK4 and the tip CSV (spec §13, §15)."""

import numpy as np
import pytest

from ucm_dynamics.beam import BeamModel, diagnostics
from ucm_dynamics.beam.simulation import simulate


def _tip_z(model, trajectory):
    return np.array([diagnostics.tip_position(model, q)[2] for q in trajectory.q])


@pytest.fixture(scope='module')
def sri_run():
    model = BeamModel.from_params(n_elements=5, integration='sri')
    return model, simulate(model, 0.12, 3.3e-6, record_period=1e-3)


@pytest.mark.slow
def test_full_integration_locks_five_elements():
    # spec §15: tip lowest ≈ −0.039 m at t ≈ 0.113 s (thesis Fig. 5.3: 0.04 m at 0.115 s)
    model = BeamModel.from_params(n_elements=5, integration='full', clamp='full')
    run = simulate(model, 0.125, 3.3e-6, record_period=5e-4)
    z = _tip_z(model, run)
    lowest = np.argmin(z)
    assert z[lowest] == pytest.approx(-0.039, abs=5e-4)
    assert run.t[lowest] == pytest.approx(0.113, abs=2e-3)
    assert z[-1] > z[lowest] + 1e-3  # springs back: the locked beam oscillates


@pytest.mark.slow
def test_sri_removes_the_locking(sri_run):
    model, run = sri_run
    z = _tip_z(model, run)
    at_locked_minimum = z[np.searchsorted(run.t, 0.113)]
    assert at_locked_minimum < -0.05  # far below the locked −0.039 m
    assert np.all(np.diff(z[10:]) < 0)  # still falling, no spring-back


@pytest.mark.slow
def test_sri_verlet_conserves_energy_and_volume(sri_run):
    model, run = sri_run
    e = diagnostics.energy_history(model, run.q, run.v)
    scale = np.abs(e['gravitational']).max()
    assert scale > 1e-3
    assert np.abs(e['total'] - e['total'][0]).max() < 1e-8 * scale
    points = diagnostics.element_midpoints(model, [1, 2, 3, 4, 5])
    J = np.array([diagnostics.jacobians(model, q, points) for q in run.q])
    assert np.abs(J - 1.0).max() < 1e-4
    tip_y = np.array([diagnostics.tip_position(model, q)[1] for q in run.q])
    assert np.abs(tip_y).max() < 1e-12  # planar motion (before the 5-element instability)


def test_verlet_and_rk4_agree_at_small_steps():
    model = BeamModel.from_params(n_elements=8)
    verlet = simulate(model, 0.005, 2e-6, record_period=1e-3)
    rk4 = simulate(model, 0.005, 2e-6, method='rk4', record_period=1e-3)
    tips = [np.array([diagnostics.tip_position(model, q) for q in r.q]) for r in (verlet, rk4)]
    assert np.abs(tips[1][-1, 2]) > 5e-5  # it has moved
    assert np.abs(tips[0] - tips[1]).max() < 1e-9


def test_tip_history_csv_round_trip(tmp_path):
    model = BeamModel.from_params(n_elements=2)
    run = simulate(model, 2e-3, 3e-6, record_period=5e-4)
    path = tmp_path / 'tip.csv'
    text = diagnostics.tip_history_csv(model, run.t, run.q, path)
    assert text.splitlines()[0] == ','.join(diagnostics.TIP_CSV_COLUMNS)
    table = np.loadtxt(path, delimiter=',', skiprows=1)
    assert table.shape == (run.t.size, 7)
    np.testing.assert_array_equal(table[:, 0], run.t)
    np.testing.assert_allclose(
        table[:, 1:4], [diagnostics.tip_position(model, q) for q in run.q], rtol=0, atol=1e-16
    )
    np.testing.assert_allclose(
        table[:, 4:7], [diagnostics.mid_position(model, q) for q in run.q], rtol=0, atol=1e-16
    )
    with pytest.raises(ValueError, match='`q`'):
        diagnostics.tip_history_csv(model, run.t, run.q[:, :-1])

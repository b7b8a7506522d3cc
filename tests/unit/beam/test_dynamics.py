"""Free fall of the cantilever: locking under full integration (thesis §5.8.1), SRI,
energy conservation, incompressibility, Verlet vs RK4 and the tip CSV (spec §13, §15).

Every run is a built-in scenario with ``--set`` overrides, run as ``ucm run`` runs it
(`scenario_runs`): ``beam_5_locking`` for the locking study, ``beam_8_verlet`` for the
solvers."""

import numpy as np
import pytest
from scenario_runs import run

from ucm_dynamics.beam import diagnostics

THESIS_DT = 3.3e-6  # [s] the thesis's Verlet step of the locking study (Fig. 5.3)


def _tip_z(model, trajectory):
    return np.array([diagnostics.tip_position(model, q)[2] for q in trajectory.q])


@pytest.fixture(scope='module')
def sri_run():
    locking = {'integrator.dt': THESIS_DT, 'run.duration': 0.12, 'run.record_period': 1e-3}
    r = run('beam_5_locking', {**locking, 'beam.integration': 'sri'})
    return r.model, r


@pytest.mark.slow
@pytest.mark.parametrize('clamp', ['full', 'partial'])
def test_full_integration_locks_five_elements(clamp):
    # spec §15: tip lowest ≈ −0.039 m at t ≈ 0.113 s (thesis Fig. 5.3: 0.04 m at 0.115 s,
    # the partial clamp's curve coincides); ±5e-4 m is the spec's last digit, ±2e-3 s
    # the spread of the minimum between the clamps (docs/beam.md: 0.1128 and 0.1138 s).
    # The shipped scenario as it is (its Verlet 3e-6 s and the thesis's 3.3e-6 s give the
    # same minimum to 1e-10 m), up to the minimum and a little after
    locking = {'run.duration': 0.125, 'run.record_period': 5e-4}
    r = run('beam_5_locking', {**locking, 'beam.clamp': clamp})
    model = r.model
    assert (model.params.integration, model.params.clamp) == ('full', clamp)
    z = _tip_z(model, r)
    lowest = np.argmin(z)
    assert z[lowest] == pytest.approx(-0.039, abs=5e-4)
    assert r.t[lowest] == pytest.approx(0.113, abs=2e-3)
    assert z[-1] > z[lowest] + 1e-3  # springs back: the locked beam oscillates


@pytest.mark.slow
def test_sri_removes_the_locking(sri_run):
    model, r = sri_run
    z = _tip_z(model, r)
    at_locked_minimum = z[np.searchsorted(r.t, 0.113)]
    assert at_locked_minimum < -0.05  # far below the locked −0.039 m
    assert np.all(np.diff(z[10:]) < 0)  # still falling, no spring-back


@pytest.mark.slow
def test_sri_verlet_conserves_energy_and_volume(sri_run):
    model, r = sri_run
    e = diagnostics.energy_history(model, r.q, r.v)
    scale = np.abs(e['gravitational']).max()
    assert scale > 1e-3
    assert np.abs(e['total'] - e['total'][0]).max() < 1e-8 * scale
    points = diagnostics.element_midpoints(model, [1, 2, 3, 4, 5])
    J = np.array([diagnostics.jacobians(model, q, points) for q in r.q])
    assert np.abs(J - 1.0).max() < 1e-4
    tip_y = np.array([diagnostics.tip_position(model, q)[1] for q in r.q])
    assert np.abs(tip_y).max() < 1e-12  # planar motion (before the 5-element instability)


def test_verlet_and_rk4_agree_at_small_steps():
    short = {'integrator.dt': 2e-6, 'run.duration': 0.005}
    verlet = run('beam_8_verlet', short)
    rk4 = run('beam_8_verlet', {**short, 'integrator.method': 'rk4'})
    model = verlet.model
    tips = [np.array([diagnostics.tip_position(model, q) for q in r.q]) for r in (verlet, rk4)]
    assert np.abs(tips[1][-1, 2]) > 5e-5  # it has moved
    assert np.abs(tips[0] - tips[1]).max() < 1e-9


def test_tip_history_csv_round_trip(tmp_path):
    short = {'integrator.dt': 3e-6, 'run.duration': 2e-3, 'run.record_period': 5e-4}
    r = run('beam_8_verlet', {**short, 'beam.n_elements': 2})
    model = r.model
    path = tmp_path / 'tip.csv'
    text = diagnostics.tip_history_csv(model, r.t, r.q, path)
    assert text.splitlines()[0] == ','.join(diagnostics.TIP_CSV_COLUMNS)
    table = np.loadtxt(path, delimiter=',', skiprows=1)
    assert table.shape == (r.t.size, 7)
    np.testing.assert_array_equal(table[:, 0], r.t)
    np.testing.assert_allclose(
        table[:, 1:4], [diagnostics.tip_position(model, q) for q in r.q], rtol=0, atol=1e-16
    )
    np.testing.assert_allclose(
        table[:, 4:7], [diagnostics.mid_position(model, q) for q in r.q], rtol=0, atol=1e-16
    )
    with pytest.raises(ValueError, match='`q`'):
        diagnostics.tip_history_csv(model, r.t, r.q[:, :-1])


@pytest.mark.slow
def test_halving_the_verlet_step_moves_the_beam_by_nanometres():
    # thesis §5.8.6.1 (60 elements, 1.6e-6 vs 0.8e-6 s): ~1e-9 m; spec §15: ~2e-9 m. The
    # 30-element scenario at 2.5e-6 vs 1.25e-6 s over its first 50 ms, sampled every 5 ms
    short = {'run.duration': 0.05, 'run.record_period': 5e-3}
    coarse, fine = (run('beam_30_sri', {**short, 'integrator.dt': dt}) for dt in (2.5e-6, 1.25e-6))
    model = coarse.model
    points = diagnostics.axis_points([model.params.length / 2, model.params.length])
    a, b = (diagnostics.position_history(model, r.q, points) for r in (coarse, fine))
    assert np.abs(a[-1, 1] - a[0, 1]).max() > 1e-3  # the tip has fallen
    assert np.abs(a - b).max() < 2e-9

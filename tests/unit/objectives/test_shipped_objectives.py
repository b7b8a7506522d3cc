"""The shipped written-objective scenarios, run embedded and read back, check physics.

- ``lattice_follow_sine``: phi = q51 - A sin(w t) obeys phi'' + 4 phi' + 4 phi = 0, so
  ``phi(t) = (phi0 + (phi0' + 2 phi0) t) e^(-2t)``, then stays at round-off; no control
  reaches the unactuated masses.
- ``gyro_sync_written``: the recorded control equals the built-in ``sync`` law at every
  recorded state, to round-off.

And the scenario-level refusals through the CLI: one line naming the field, exit 2, no file.
"""

from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest

from ucm_bringup.analysis import load_recording, make_plots
from ucm_bringup.embedded import run_embedded
from ucm_dynamics import scenarios

REPO = Path(__file__).resolve().parents[3]


def test_lattice_follow_sine_error_decays_as_its_ode_then_stays_at_round_off(tmp_path):
    scenario = scenarios.load('lattice_follow_sine')
    rec = load_recording(run_embedded(scenario, tmp_path / 'follow.mcap'))
    error = rec.diagnostics['constraint_error']
    assert error.names == ['follow', 'uk_residual']
    assert np.abs(error.position[:, 1]).max() < 1e-12  # the fundamental equation's residual
    t, phi, rate = error.t, error.position[:, 0], error.velocity[:, 0]
    phi0, rate0 = 3.0, -1.0  # q51(0) = 3; phi'(0) = -A w
    assert (phi[0], rate[0]) == (phi0, rate0)
    exact = (phi0 + (rate0 + 2 * phi0) * t) * np.exp(-2 * t)
    np.testing.assert_allclose(phi, exact, rtol=0, atol=1e-11)
    late = t > 20.0  # exact < 1e-15 there
    assert np.abs(phi[late]).max() < 1e-12
    assert rec.control_names == ['m51']
    others = np.arange(101) != 50
    assert np.all(rec.effort[:, others] == 0.0)
    plots = make_plots(rec, tmp_path / 'plots')  # ucm analyze --plots
    assert tmp_path / 'plots' / 'constraint_error.png' in plots


def test_gyro_sync_written_force_equals_the_builtin_sync_law(tmp_path):
    scenario = scenarios.load('gyro_sync_written')
    rec = load_recording(run_embedded(scenario, tmp_path / 'sync.mcap', duration=10.0))
    builtin = scenarios.load('gyro_ex1_sine_chain').law
    expected = np.array([builtin(t, q, v) for t, q, v in zip(rec.t, rec.q, rec.v, strict=True)])
    assert rec.control_names == ['slave1', 'slave2', 'slave3', 'slave4']
    np.testing.assert_allclose(rec.control, expected[:, 1:], rtol=0, atol=1e-11)
    error = rec.diagnostics['constraint_error']
    np.testing.assert_array_equal(error.position[:, :4], rec.q[:, :1] - rec.q[:, 1:])


def ucm(*args):
    env = dict(os.environ, OPENBLAS_NUM_THREADS='1')
    return subprocess.run(
        [sys.executable, '-m', 'ucm_bringup.cli', *args],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
        cwd=REPO,
    )


@pytest.mark.parametrize(
    ('override', 'message'),
    [
        ("control.constraints=[{holonomic: 'q[m510] - 1'}]", "unknown coordinate 'm510'"),
        ("control.constraints=[{holonomic: 'q[m51] - v[m40]'}]", 'v[m40] in a holonomic row'),
        ("control.constraints=[{nonholonomic: 'q[m51]'}]", 'does not involve any velocity'),
        ("control.constraints=[{holonomic: 'B*q[m51]'}]", "unknown name 'B'"),
        ("control.constraints=[{holonomic: 'foo(q[m51])'}]", "unknown function 'foo'"),
        ("control.constraints=[{holonomic: 'log(q[m50])'}]", 'not finite at the initial state'),
        ("control.constraints=[{holonomic: '1e308**1e308 * q[m1]'}]", 'is not a finite'),
        ('control.constraints=[]', '`control.constraints` is empty'),
        ('control.actuated=[m510]', "`control.actuated`: 'm510' is not a coordinate"),
    ],
)
def test_bad_objectives_are_refused_in_one_line_with_exit_2(tmp_path, override, message):
    out = tmp_path / 'never.mcap'
    proc = ucm('run', 'lattice_follow_sine', '--mode', 'embedded', '--out', str(out),
               '--set', override)  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count('\n') == 1 and message in proc.stderr, proc.stderr
    assert 'Traceback' not in proc.stderr
    assert not list(tmp_path.iterdir())


def test_beam_clamp_written_force_equals_the_builtin_tracking_law(tmp_path):
    scenario = scenarios.load('beam_clamp_written')
    builtin = scenarios.load('beam_ctrl_ex1_clamp_tip').law
    rec = load_recording(run_embedded(scenario, tmp_path / 'clamp.mcap', duration=0.003))
    expected = np.array([builtin(t, q, v) for t, q, v in zip(rec.t, rec.q, rec.v, strict=True)])
    assert rec.control.shape == expected.shape  # every coordinate may be pushed (default)
    scale = np.abs(expected).max()
    assert scale > 1e-3  # the clamped tip holds against gravity from rest: the control acts
    np.testing.assert_allclose(rec.control, expected, rtol=0, atol=1e-12 * scale)
    error = rec.diagnostics['constraint_error']
    assert error.names[:3] == ['node31.r.x', 'node31.r.y', 'node31.r.z']
    assert np.abs(error.position[:, :12]).max() < 1e-10


def test_lattice_rigid_link_energy_changes_only_by_the_control_work(tmp_path):
    from scipy.integrate import cumulative_simpson

    scenario = scenarios.load('lattice_rigid_link')
    rec = load_recording(run_embedded(scenario, tmp_path / 'link.mcap'))
    np.testing.assert_array_equal(rec.energy_t, rec.t)
    power = np.einsum('ij,ij->i', rec.v[:, [39, 59]], rec.control)  # v . F_C [W]
    work = cumulative_simpson(power, x=rec.t, initial=0.0)
    change = rec.energy['total'] - rec.energy['total'][0]
    assert np.abs(change).max() > 0.1  # the link starts off its length: work is done
    np.testing.assert_allclose(change, work, rtol=0, atol=1e-6 * np.abs(change).max())
    error = rec.diagnostics['constraint_error']
    phi0 = -0.5  # q60 - q40 - D at t = 0, phi0' = 0
    exact = phi0 * (1 + 2 * rec.t) * np.exp(-2 * rec.t)
    np.testing.assert_allclose(error.position[:, 0], exact, rtol=0, atol=1e-11)
    others = np.ones(101, dtype=bool)
    others[[39, 59]] = False
    assert np.all(rec.effort[:, others] == 0.0)


def test_a_nonholonomic_row_decays_as_exp_minus_gamma_t(tmp_path):
    overrides = {
        'control.actuated': ['m40', 'm60'],
        'control.constraints': [
            {'nonholonomic': 'v[m60] - v[m40] - 0.3', 'gamma': 1.5, 'label': 'drift'}
        ],
        'run.duration': 5.0,
    }
    scenario = scenarios.load('lattice_follow_sine', overrides)
    rec = load_recording(run_embedded(scenario, tmp_path / 'psi.mcap'))
    error = rec.diagnostics['constraint_error']
    assert error.names == ['drift', 'uk_residual']
    np.testing.assert_allclose(error.position[:, 0], -0.3 * np.exp(-1.5 * error.t), atol=1e-11)
    assert np.all(error.velocity[:, 0] == 0.0)  # a nonholonomic row has no rate


def test_contradictory_rows_record_their_residual(tmp_path, capsys):
    overrides = {
        'run.duration': 0.5,
        'control.actuated': ['m51'],
        'control.constraints': [
            {'holonomic': 'q[m51] - 1', 'k': 1.0, 'label': 'one'},
            {'holonomic': 'q[m51] - 2', 'k': 1.0, 'label': 'two'},
        ],
    }
    scenario = scenarios.load('lattice_follow_sine', overrides)
    rec = load_recording(run_embedded(scenario, tmp_path / 'both.mcap'))
    warned = [line for line in capsys.readouterr().err.splitlines() if 'contradict' in line]
    assert len(warned) == 1 and warned[0].startswith('[ucm] warning: the objective rows')
    error = rec.diagnostics['constraint_error']
    assert error.names == ['one', 'two', 'uk_residual']
    # q51'' = -(q51 - 1) and = -(q51 - 2): the least-squares acceleration misses each by 1/2
    np.testing.assert_allclose(error.position[:, 2], np.sqrt(0.5), rtol=1e-9)
    assert np.all(error.velocity[:, 2] == 1.0)  # rank 1

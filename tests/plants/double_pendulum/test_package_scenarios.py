"""A plant package's scenarios (``<package>/scenarios/*.yaml`` beside its ``SPEC`` module)
are served by name like the built-ins: ``ucm list`` and ``ucm show`` list and resolve them,
``ucm run`` runs them embedded and lockstep, ``ucm analyze`` reads the recording, and a
user's objective (``--set control.constraints=...``) runs on the package's plant. All through
the CLI, with the package's ``site/`` on the path the entry-point machinery reads."""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_double_pendulum import registered, ucm  # noqa: F401 (the fixture)

from ucm_dynamics import scenarios

pytestmark = pytest.mark.ros

NAMES = ['double_pendulum_follow', 'double_pendulum_swing']


def test_list_and_show_serve_the_package_scenarios(registered):  # noqa: F811
    assert list(scenarios.catalogue())[-2:] == NAMES
    rows = [line.split()[0] for line in ucm(registered, 'list').stdout.splitlines()]
    assert rows == [*scenarios.builtin_names(), *NAMES]  # built-ins first
    shown = ucm(registered, 'show', 'double_pendulum_swing').stdout
    assert 'plant: double_pendulum' in shown and 'name: double_pendulum_swing' in shown


def test_run_by_name_embedded_and_lockstep_then_analyze(registered, tmp_path):  # noqa: F811
    from ucm_bringup.analysis import load_recording

    args = ['--duration', '1', '--control-period', '0.01']
    for mode in ('embedded', 'lockstep'):
        out = str(tmp_path / f'{mode}.mcap')
        ucm(registered, 'run', 'double_pendulum_swing', '--mode', mode, '--out', out, *args)
    embedded, lockstep = (load_recording(tmp_path / f'{m}.mcap') for m in ('embedded', 'lockstep'))
    assert lockstep.t.size == embedded.t.size == 101
    np.testing.assert_array_equal(lockstep.q, embedded.q)
    summary = json.loads(
        ucm(registered, 'analyze', str(tmp_path / 'lockstep.mcap'), '--json').stdout
    )
    assert summary['energy_drift_J'] < 1e-6


def test_a_users_objective_on_the_package_plant(registered, tmp_path):  # noqa: F811
    """The user's own row: the shoulder held at 0.4 rad by the shoulder motor alone; from
    0.5 rad at rest phi = 0.1 (1 + 2t) e^(-2t) (c = k = 4: phi'' + 4 phi' + 4 phi = 0)."""
    from ucm_bringup.analysis import load_recording

    out = tmp_path / 'mine.mcap'
    ucm(registered, 'run', 'double_pendulum_follow', '--mode', 'embedded', '--out', str(out),
        '--duration', '4', '--set', 'control.actuated=[shoulder]',
        '--set', "control.constraints=[{holonomic: 'q[shoulder] - 0.4', c: 4.0, k: 4.0, "
        "label: hold}]")  # fmt: skip
    rec = load_recording(out)
    error = rec.diagnostics['constraint_error']
    exact = 0.1 * (1 + 2 * error.t) * np.exp(-2 * error.t)
    np.testing.assert_allclose(error.position[:, 0], exact, rtol=0, atol=1e-8)
    assert rec.control_names == ['shoulder'] and np.abs(rec.effort[:, 0]).max() > 1.0

"""The fourth plant: a planar double pendulum that lives only in this folder and registers
itself through the ``ucm.plants`` entry point (``site/`` on the import path, as an installed
package would be). It has what none of the three built-in plants has, a dense mass matrix
that depends on the configuration, and it runs embedded, lockstep, recorded and analysed
like them.

Checked against what it cannot be tuned to: M and F against a symbolic Lagrangian from the
masses' Cartesian positions (an independent formulation), energy conservation to the
integrator's tolerance (tighter as the tolerance tightens), and lockstep == embedded
sample-and-hold bit for bit (one code path)."""

from __future__ import annotations

import json
import os
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
SITE = HERE / 'site'
SCENARIOS = SITE / 'ucm_double_pendulum' / 'scenarios'  # shipped with the package
SCENARIO = SCENARIOS / 'double_pendulum_swing.yaml'


@pytest.fixture
def registered(monkeypatch):
    """The plant installed for this test: its site on sys.path (in-process) and on
    PYTHONPATH (the run's processes)."""
    monkeypatch.syspath_prepend(str(SITE))
    path = os.pathsep.join(p for p in (str(SITE), os.environ.get('PYTHONPATH', '')) if p)
    monkeypatch.setenv('PYTHONPATH', path)
    return {**os.environ, 'PYTHONPATH': path}


def ucm(env, *args, timeout=600):
    proc = subprocess.run(
        [sys.executable, '-m', 'ucm_bringup.cli', *args],
        capture_output=True, text=True, env=env, timeout=timeout,
    )  # fmt: skip
    assert proc.returncode == 0, f'ucm {args}: {proc.stderr}'
    return proc


def test_mass_and_force_equal_a_symbolic_lagrangian(registered):
    import sympy
    from ucm_double_pendulum.model import DoublePendulum

    m1, m2, l1, l2, g = 1.3, 0.7, 0.9, 1.1, 9.81
    q1, q2, w1, w2 = sympy.symbols('q1 q2 w1 w2')
    x1, z1 = l1 * sympy.sin(q1), -l1 * sympy.cos(q1)
    x2, z2 = x1 + l2 * sympy.sin(q1 + q2), z1 - l2 * sympy.cos(q1 + q2)
    q, w = sympy.Matrix([q1, q2]), sympy.Matrix([w1, w2])
    velocity = [sympy.Matrix([x, z]).jacobian(q) * w for x, z in ((x1, z1), (x2, z2))]
    kinetic = sympy.Rational(1, 2) * (
        m1 * velocity[0].dot(velocity[0]) + m2 * velocity[1].dot(velocity[1])
    )
    potential = g * (m1 * z1 + m2 * z2)
    mass = sympy.hessian(kinetic, w)
    # Lagrange: M q'' = -(d/dt dT/dw - M q'') + dT/dq - dV/dq
    dT_dw = sympy.Matrix([kinetic]).jacobian(w).T
    force = -(dT_dw.jacobian(q) * w) + sympy.Matrix([kinetic - potential]).jacobian(q).T
    mass_f = sympy.lambdify((q1, q2), mass)
    force_f = sympy.lambdify((q1, q2, w1, w2), force)
    system = DoublePendulum(m1, m2, l1, l2, g)
    rng = np.random.default_rng(7)
    for qs, ws in zip(rng.uniform(-3, 3, (20, 2)), rng.uniform(-4, 4, (20, 2)), strict=True):
        np.testing.assert_allclose(
            system.mass(qs).matrix(), np.array(mass_f(*qs), float), rtol=1e-13, atol=1e-13
        )
        np.testing.assert_allclose(
            system.applied_force(0.0, qs, ws),
            np.array(force_f(*qs, *ws), float).ravel(),
            rtol=1e-12,
            atol=1e-12,
        )
        energies = system.energies(qs, ws)
        subs = {q1: qs[0], q2: qs[1], w1: ws[0], w2: ws[1]}
        assert energies['kinetic'] == pytest.approx(float(kinetic.subs(subs)), rel=1e-13)
        assert energies['potential'] == pytest.approx(
            float(potential.subs(subs)), rel=1e-13, abs=1e-13
        )


def test_the_plant_is_registered_by_its_entry_point(registered):
    from ucm_dynamics import plants

    assert 'double_pendulum' in plants.names()
    spec = plants.get('double_pendulum')
    assert spec.name == 'double_pendulum'


def _drift(env, out: Path, rtol: float) -> float:
    ucm(env, 'run', str(SCENARIO), '--mode', 'embedded', '--out', str(out),
        '--set', f'integrator.rtol={rtol}', '--set', 'integrator.atol=1e-14')  # fmt: skip
    summary = json.loads(ucm(env, 'analyze', str(out), '--json').stdout)
    return summary['energy_drift_J']


def test_embedded_run_conserves_energy_to_the_integrator_tolerance(registered, tmp_path):
    """DOP853 keeps each step's local error below rtol |y|; over a 10 s swing (H0 ≈ -12 J,
    |V| ≤ (m1 + m2) g l1 + m2 g l2 = 29.4 J) the energy error stays within 1e3 rtol |V|max
    and shrinks with rtol (it is the integrator's, not the model's)."""
    v_max = 29.43
    loose = _drift(registered, tmp_path / 'loose.mcap', 1e-8)
    tight = _drift(registered, tmp_path / 'tight.mcap', 1e-11)
    assert loose < 1e3 * 1e-8 * v_max
    assert tight < 1e3 * 1e-11 * v_max
    assert tight < loose / 10


def test_lockstep_equals_embedded_sample_and_hold_and_is_analysed(registered, tmp_path):
    from ucm_bringup.analysis import load_recording

    args = ['--duration', '2', '--control-period', '0.01']
    ucm(
        registered,
        'run',
        str(SCENARIO),
        '--mode',
        'embedded',
        '--out',
        str(tmp_path / 'e.mcap'),
        *args,
    )
    ucm(
        registered,
        'run',
        str(SCENARIO),
        '--mode',
        'lockstep',
        '--out',
        str(tmp_path / 'l.mcap'),
        *args,
    )
    embedded = load_recording(tmp_path / 'e.mcap')
    lockstep = load_recording(tmp_path / 'l.mcap')
    assert lockstep.t.size == embedded.t.size == 201
    np.testing.assert_array_equal(lockstep.q, embedded.q)
    np.testing.assert_array_equal(lockstep.v, embedded.v)
    for label in ('kinetic', 'potential', 'total'):
        np.testing.assert_array_equal(lockstep.energy[label], embedded.energy[label])
    summary = json.loads(ucm(registered, 'analyze', str(tmp_path / 'l.mcap'), '--json').stdout)
    total = lockstep.energy['total']
    assert summary['energy_drift_J'] == pytest.approx(float(np.max(np.abs(total - total[0]))))
    assert summary['energy_drift_J'] < 1e-6  # held zero control: free motion, DOP853 per tick


def test_a_written_objective_holds_the_elbow_on_a_sinusoid(registered, tmp_path):
    """The elbow follows A sin(w t) with an elbow motor alone on the dense, configuration-
    dependent M: the error obeys its stabilisation ODE, then stays at round-off, and the
    shoulder gets no control."""
    from ucm_bringup.analysis import load_recording

    out = tmp_path / 'follow.mcap'
    ucm(
        registered,
        'run',
        str(SCENARIOS / 'double_pendulum_follow.yaml'),
        '--mode',
        'embedded',
        '--out',
        str(out),
    )
    rec = load_recording(out)
    error = rec.diagnostics['constraint_error']
    t, phi = error.t, error.position[:, 0]
    phi0, rate0 = 0.2, -0.3 * 2.0  # elbow(0) = 0.2; phi'(0) = -A w
    exact = (phi0 + (rate0 + 2 * phi0) * t) * np.exp(-2 * t)
    np.testing.assert_allclose(phi, exact, rtol=0, atol=1e-9)  # DOP853, rtol 1e-11
    late = t > 18.0  # exact < 1e-14 there
    assert np.abs(phi[late]).max() < 1e-11
    assert rec.control_names == ['elbow']
    assert np.all(rec.effort[:, 0] == 0.0)
    assert np.abs(rec.effort[:, 1]).max() > 1.0  # the motor works

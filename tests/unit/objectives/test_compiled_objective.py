"""Written objectives in compiled code (`ucm_dynamics.objectives.compiled`), their summary
and their warning.

- The tape (the rows as register operations) equals the Python rows (lambdify) to
  round-off for every function and operator of the grammar, at random states.
- The compiled force, residual and rows at samples equal the Python law's (gyros, lattice).
- The continuous run of a plant with a compiled right-hand side is the compiled one
  (``ObjectiveLaw.continuous_run``), and a row that is not defined during it is one
  ObjectiveError naming the row.
- The summary of an objective run is its rows' errors and the control effort, not the
  plant's energy or synchronisation lines; through the CLI too.
- Contradictory rows: one ``[ucm] warning:`` line on stderr, with the residual, per run.
"""

from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys

import numpy as np
import pytest

from ucm_bringup.analysis import format_summary, load_recording, summarize
from ucm_bringup.embedded import run_embedded
from ucm_dynamics import objectives, scenarios
from ucm_dynamics.integrators import IntegratorConfig
from ucm_dynamics.objectives import ObjectiveError
from ucm_dynamics.objectives.compiled import build_tape, check_tape, evaluate_tape

REPO = Path(__file__).resolve().parents[3]

#: every function and operator of the grammar, with params and t
GRAMMAR_ROWS = [
    {'holonomic': 'A*sin(w*t)*cos(q[x]) - tan(q[y]/3) + exp(-q[x]**2)', 'c': 2.0, 'k': 1.0},
    {'holonomic': 'log(2 + q[x]**2) * sqrt(1 + q[y]**2) - sinh(q[x]/2)', 'c': 1.0},
    {'holonomic': 'cosh(q[y]/2) + tanh(q[x]) * atan2(q[y], 1.5 + q[x]) - 1/(3 + q[x])'},
    {'holonomic': '(1 + q[x]**2)**1.5 - q[y]**(-2) + pi*q[x]/q[y]', 'k': 3.0},
    {'nonholonomic': 'v[x]*cos(q[y]) - A*v[y]**3 + exp(-t)*q[x]', 'gamma': 0.5},
]


def test_the_tape_equals_the_python_rows_for_the_whole_grammar():
    names = ('x', 'y')
    built = objectives.objective(GRAMMAR_ROWS, names, {'A': 0.7, 'w': 1.3})
    tape = build_tape(built)
    assert tape is not None
    rng = np.random.default_rng(3)
    for _ in range(200):
        t = rng.uniform(0.0, 10.0)
        q = rng.uniform(0.5, 2.0, 2)
        v = rng.normal(size=2)
        for got, want in zip(evaluate_tape(tape, t, q, v), built.evaluate(t, q, v), strict=True):
            np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-13)


def test_a_tape_that_disagrees_with_the_rows_is_reported_as_a_bug():
    names = ('x', 'y')
    built = objectives.objective(GRAMMAR_ROWS, names, {'A': 0.7, 'w': 1.3})
    tape = build_tape(built)
    q, v = np.array([1.0, 1.5]), np.array([0.3, -0.2])
    check_tape(tape, built, 0.0, q, v)  # as built: agrees
    tape.registers[1 + 2 * len(names)] *= 1.0 + 1e-6  # corrupt the first constant
    with pytest.raises(ObjectiveError, match=r'disagrees with the derived one.*a bug'):
        check_tape(tape, built, 0.0, q, v)


@pytest.mark.parametrize(
    'name', ['gyro_sync_written', 'lattice_follow_sine', 'lattice_rigid_link']
)
def test_compiled_samples_equal_the_python_law(name):
    scenario = scenarios.load(name)
    law = scenario.law
    config = IntegratorConfig('DOP853', rtol=1e-9, atol=1e-12)
    run = law.continuous_run(scenario.q0, scenario.v0, 1.0, config, 0.1)
    assert run is not None  # the plant gives its compiled rhs: the loop is compiled
    rng = np.random.default_rng(5)
    k, n = 40, scenario.q0.size
    t = rng.uniform(0.0, 10.0, k)
    q = scenario.q0 + 0.05 * rng.normal(size=(k, n))
    v = scenario.v0 + rng.normal(size=(k, n))
    force, residual, rank, value, rate = law.solve_samples(t, q, v)
    for i in range(k):
        result = law.solve(t[i], q[i], v[i])
        scale = 1.0 + np.abs(result.force).max()
        np.testing.assert_allclose(force[i], result.force, rtol=0, atol=1e-12 * scale)
        assert residual[i] < 1e-10 * scale and rank[i] == result.rank
        _, _, value_i, rate_i = law.objective.evaluate(t[i], q[i], v[i])
        np.testing.assert_allclose(value[i], value_i, rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(rate[i], rate_i, rtol=1e-14, atol=1e-14)


def test_the_compiled_run_follows_the_python_run():
    """The compiled closed loop takes scipy's steps on the same equations: the same
    trajectory to the integrator's tolerance."""
    from ucm_dynamics.solvers import segments

    scenario = scenarios.load('gyro_sync_written')
    law, config = scenario.law, IntegratorConfig('DOP853', rtol=1e-10, atol=1e-12)
    compiled = list(law.continuous_run(scenario.q0, scenario.v0, 2.0, config, 0.5))
    python = list(
        segments(law.closed_loop_accel, (0.0, 2.0), scenario.q0, scenario.v0,
                 method='DOP853', rtol=1e-10, atol=1e-12, record_period=0.5)
    )  # fmt: skip
    q_c = np.concatenate([s.q for s in compiled])
    q_p = np.concatenate([s.q for s in python])
    np.testing.assert_allclose(q_c, q_p, rtol=0, atol=1e-7)


def test_a_row_undefined_during_a_compiled_run_is_named(tmp_path):
    overrides = {
        'control.constraints': [
            {'holonomic': 'q[master] - q[slave1]', 'c': 1.0, 'k': 2.0, 'label': 'e1'},
            {'holonomic': 'q[slave2] - q[master] + exp(-1/(0.5 - t))', 'label': 'late'},
        ],
        'control.actuated': ['slave1', 'slave2'],
    }
    scenario = scenarios.load('gyro_sync_written', overrides)
    with pytest.raises(ObjectiveError, match=r'`control.constraints\[1\].holonomic`: not defined'):
        run_embedded(scenario, tmp_path / 'late.mcap', duration=1.0)


def test_the_summary_of_an_objective_run_is_its_rows(tmp_path):
    scenario = scenarios.load('lattice_follow_sine')
    rec = load_recording(run_embedded(scenario, tmp_path / 'follow.mcap', duration=12.0))
    summary = summarize(rec)
    assert 'H_star' not in summary and 'time_to_1pct' not in summary
    assert summary['constraint_rows'] == 'follow'
    error = rec.diagnostics['constraint_error']
    settled = summary['settled[follow]']
    assert settled is not None and 5.0 < settled < 12.0
    after = np.abs(error.position[error.t >= settled, 0])
    assert summary['max_error_after_settling[follow]'] == after.max() <= 1e-6
    assert summary['final_error[follow]'] == abs(error.position[-1, 0]) < 1e-8
    assert summary['max_uk_residual'] < 1e-12
    assert summary['control_effort'] > 0.0
    text = format_summary(summary)
    assert 'H*' not in text and 'never' not in text
    assert 'follow: final |error|' in text and 'control effort' in text


def ucm(*args):
    env = dict(os.environ, OPENBLAS_NUM_THREADS='1')
    return subprocess.run(
        [sys.executable, '-m', 'ucm_bringup.cli', *args],
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
        cwd=REPO,
    )


def test_the_cli_summary_and_the_contradiction_warning_of_an_objective_run(tmp_path):
    rows = (
        "[{holonomic: 'q[m51] - 1', k: 1.0, label: one}, "
        "{holonomic: 'q[m51] - 2', k: 1.0, label: two}]"
    )
    proc = ucm('run', 'lattice_follow_sine', '--mode', 'embedded', '--out',
               str(tmp_path / 'both.mcap'), '--duration', '1', '--set',
               f'control.constraints={rows}')  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    warned = [line for line in proc.stderr.splitlines() if 'contradict' in line]
    assert len(warned) == 1, proc.stderr
    assert warned[0].startswith('[ucm] warning: the objective rows contradict each other')
    assert "||A q'' - b|| = 0.707" in warned[0]
    assert 'Warning' not in proc.stderr and 'Traceback' not in proc.stderr
    summary = proc.stdout + proc.stderr
    assert 'one: final |error|' in summary and 'two: final |error|' in summary
    assert 'H* [J]' not in summary

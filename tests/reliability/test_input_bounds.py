"""Issue 23, items 12 and 13 (input): bad input and inputs too large for the machine are
refused in one line before anything is allocated or started.

The issue's probes: ``beam.n_elements=1000`` passed 2 GB RSS in 4 s with no output, 300
elements took 14 s and 780 MB to refuse the step, a 50 MB ``initial.q`` list ran past 120 s
and 2.2 GB, θ0 = π − 3e-15 ran without progress or warning, deeply nested YAML gave a
RecursionError traceback, a key given twice was silently the last one, errors named
``gyros.gyros....``, α = 1e200 blamed θ0, κ = 1e308 ran to exit 0 with torques of 1.7e308,
a lockstep start of 10^5 masses failed "within 60 s" with no flag to give it longer, and a
lockstep ``beam_ctrl_ex1`` at the 1 ms hold drifted to |phi| = 0.055 without a word.
"""

from __future__ import annotations

import subprocess
import sys

import pytest
from reliability_helpers import REPO, SMALL_SET, cli_env, ucm

pytestmark = [pytest.mark.reliability]

#: the CLI under a parent that reports the CLI's peak resident memory [kB] on its last line
_PEAK = (
    'import resource, subprocess, sys\n'
    'code = subprocess.run(sys.argv[1:]).returncode\n'
    'print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss, file=sys.stderr)\n'
    'sys.exit(code)\n'
)


def ucm_peak(*args, env=None) -> tuple[subprocess.CompletedProcess, int]:
    """``ucm ARGS`` and the CLI process's peak RSS [MB] (its stderr without that line)."""
    proc = subprocess.run(
        [sys.executable, '-c', _PEAK, sys.executable, '-m', 'ucm_bringup.cli', *map(str, args)],
        capture_output=True,
        text=True,
        timeout=300,
        env=cli_env() if env is None else env,
        cwd=REPO,
    )
    *lines, peak = proc.stderr.rstrip('\n').split('\n')
    proc.stderr = '\n'.join(lines) + '\n'
    return proc, int(peak) // 1024


def one_line_error(proc, needle: str, code: int = 2) -> str:
    """The single ``ucm: error:`` line (exit `code`, no traceback, no graph started)."""
    assert proc.returncode == code, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('ucm: error:'), proc.stderr
    assert needle in lines[0], lines[0]
    assert 'Traceback' not in proc.stderr and 'ROS_DOMAIN_ID=' not in proc.stderr
    return lines[0]


def _run_refused(tmp_path, *args, needle: str, mode: str = 'lockstep') -> str:
    """``ucm run ARGS`` in `mode` is refused with `needle`; nothing was written."""
    out = tmp_path / 'never.mcap'
    proc = ucm('run', *args, '--mode', mode, '--out', out)
    line = one_line_error(proc, needle)
    assert not out.exists() and not list(tmp_path.glob('never*'))
    return line


# --- YAML ---------------------------------------------------------------------------------


def test_a_key_given_twice_is_refused_naming_the_key_and_both_lines(tmp_path):
    path = tmp_path / 'twice.yaml'
    path.write_text('plant: lattice\nrun:\n  duration: 2\n  duration: 20\n')
    line = _run_refused(tmp_path, path, needle="the key 'duration' appears twice")
    assert f'`SCENARIO` {path} is not accepted (line 4)' in line
    assert '(lines 3 and 4)' in line
    flow = ucm('show', 'ex1_homogeneous', '--set', 'initial.q={3: 1.0, 3: 2.0}')
    one_line_error(flow, 'the key 3 appears twice in one mapping (lines 1 and 1)')


def test_deeply_nested_yaml_is_one_line_not_a_recursion_error(tmp_path):
    path = tmp_path / 'deep.yaml'
    path.write_text('plant: lattice\nnotes: ' + '[' * 5000 + ']' * 5000 + '\n')
    _run_refused(tmp_path, path, needle='is not accepted (line 2): nested deeper than 64 levels')
    proc = ucm('show', 'ex1_homogeneous', '--set', 'initial.q=' + '[' * 3000 + ']' * 3000)
    one_line_error(proc, 'nested deeper than 64 levels')


def test_a_huge_scenario_file_is_refused_from_its_size_before_parsing(tmp_path):
    """50 MB of `initial.q`: refused with the parse estimate, without reading the file."""
    path = tmp_path / 'huge.yaml'
    with path.open('w') as stream:
        stream.write('plant: lattice\nlattice: {n: 100000}\ninitial:\n  q: [')
        chunk = '0.123456789012345, ' * 50_000
        while stream.tell() < 50e6:
            stream.write(chunk)
        stream.write('0.0]\n')
    proc, peak_mb = ucm_peak('run', path, '--out', tmp_path / 'never.mcap')
    size = path.stat().st_size
    line = one_line_error(
        proc, f'`SCENARIO` {path} is {size / 1e6:.3g} MB: parsing it would take ~2.3 GB'
    )
    assert 'at most 33.6 MB' in line
    assert peak_mb < 400, peak_mb  # the file was never read (before: 2.2 GB)
    assert not (tmp_path / 'never.mcap').exists()


# --- field paths and magnitudes ---------------------------------------------------------


def test_a_coupling_error_names_the_field_once():
    proc = ucm('show', 'gyro_ex1_sine_chain', '--set', 'gyros.coupling.params=[[1.0, 2.0]]')
    line = one_line_error(proc, '`gyros.coupling.params[0]` parameters of a sine coupling')
    assert 'gyros.gyros' not in line


@pytest.mark.parametrize(
    ('setting', 'needle'),
    [
        (
            'gyros.master.params=[1e200, 1.0, 0.5, 0.02, 38.7, 2.2, 1.0]',
            '`gyros.master.params` must lie in (-1e+09, 1e+09] [SI (see docs/gyros.md)]; '
            'got 1e+200',
        ),
        (
            'gyros.coupling.params=[[1e308], [1.5], [2.5]]',
            '`gyros.coupling.params` must lie in (-1e+09, 1e+09] [N m (b: 1/rad)]; got 1e+308',
        ),
    ],
    ids=['alpha', 'kappa'],
)
def test_a_non_physical_magnitude_names_its_own_field(tmp_path, setting, needle):
    """α = 1e200 was blamed on θ0 (α² overflowed the gyroscopic term); κ = 1e308 ran to
    exit 0 with overflow warnings and a torque of 1.7e308."""
    for mode in ('embedded', 'lockstep'):
        line = _run_refused(tmp_path, 'gyro_ex1_sine_chain', '--set', setting, needle=needle,
                            mode=mode)  # fmt: skip
        assert 'initial' not in line


def test_a_start_next_to_the_singularity_is_refused_with_the_step_estimate(tmp_path):
    """θ0 = π − 3e-15: the sleeping term is ~1e59 there; the run made no progress."""
    for mode in ('embedded', 'lockstep'):
        line = _run_refused(
            tmp_path, 'gyro_ex1_sine_chain', '--duration', '30',
            '--set', 'gyros.master.initial=[3.14159265358979, 0.5, 0.0]',
            needle='`gyros.master.initial` of gyro `master`: θ0 = 3.14159265358979 rad is '
            '3.1e-15 rad from a singularity of the sleeping equations (θ = ±π)',
            mode=mode,
        )  # fmt: skip
        assert 'steps for the 30 s run (at most 1e+09); start farther' in line
    proc = ucm('show', 'gyro_ex1_sine_chain', '--set', 'gyros.master.initial=[3.1, 0.5, 0.0]')
    assert proc.returncode == 0, proc.stderr  # 0.04 rad away is an ordinary start


# --- the beam's sizes ---------------------------------------------------------------------


@pytest.mark.parametrize(('n_elements', 'limit_mb'), [(300, 450), (1000, 800)])
def test_a_large_beam_is_refused_on_its_step_without_dense_matrices(
    tmp_path, n_elements, limit_mb
):
    """The stable step comes from the sparse K_f and M_f: 1000 elements passed 2 GB in 4 s
    with no output; 300 took 780 MB to refuse the step."""
    out = tmp_path / 'never.mcap'
    proc, peak_mb = ucm_peak('run', 'beam_8_verlet', '--set', f'beam.n_elements={n_elements}',
                             '--out', out)  # fmt: skip
    line = one_line_error(proc, '`integrator.dt` = 3.3e-06 s is above the verlet stability')
    assert f'of this {n_elements}-element beam; use dt <=' in line
    assert peak_mb < limit_mb, peak_mb  # measured 255 and 556 MB (the dense mass of 1000)
    assert not out.exists()


def test_a_beam_that_cannot_fit_in_memory_is_refused_from_its_estimate(tmp_path):
    """A partial clamp factorises the 12 012-row M_f itself: ~3.6 GB, refused before
    anything is allocated when a run may take 1 GB (UCM_MEMORY_LIMIT)."""
    env = dict(cli_env(), UCM_MEMORY_LIMIT='1G')
    out = tmp_path / 'never.mcap'
    proc, peak_mb = ucm_peak('run', 'beam_8_verlet', '--set', 'beam.n_elements=1000',
                             '--set', 'beam.clamp=partial', '--out', out, env=env)  # fmt: skip
    one_line_error(
        proc,
        '`beam.n_elements` = 1000: this beam would take ~3.59 GB of memory (dense mass '
        'matrices of 12012 rows), 1.07 GB available (UCM_MEMORY_LIMIT); make '
        '`beam.n_elements` smaller',
    )
    assert peak_mb < 400, peak_mb
    bad = ucm('show', 'beam_8_verlet', env=dict(cli_env(), UCM_MEMORY_LIMIT='lots'))
    one_line_error(bad, '`UCM_MEMORY_LIMIT` must be a positive size in bytes')


# --- the launcher's ready timeout ---------------------------------------------------------


def test_ready_timeout_is_a_flag_that_the_not_ready_verdict_names(tmp_path):
    """No node builds in 0.5 s: the verdict names the nodes and the flag."""
    out = tmp_path / 'never.mcap'
    proc = ucm('run', 'ex1_homogeneous', *SMALL_SET, '--duration', '1', '--ready-timeout',
               '0.5', '--out', out)  # fmt: skip
    assert proc.returncode == 1, proc.stderr
    assert 'ucm: run failed (' in proc.stderr and 'Traceback' not in proc.stderr
    assert 'the graph did not become ready within 0.5 s: ' in proc.stderr
    assert '; `--ready-timeout S` gives it longer (now 0.5 s)' in proc.stderr
    assert not out.exists()
    bad = ucm('run', 'ex1_homogeneous', '--ready-timeout', '0', '--out', out)
    one_line_error(bad, '`--ready-timeout` must be a positive number, got 0.0')
    helped = ucm('run', '--help')
    assert '--ready-timeout S' in helped.stdout


# --- a held control that lets the constraints drift -------------------------------------


@pytest.mark.parametrize('mode', ['lockstep', 'embedded'])
def test_a_held_control_that_lets_the_constraints_drift_is_warned_about(tmp_path, mode):
    """beam_ctrl_ex1 at the 1 ms hold: max |phi| 0.055 against 8e-15 continuous, unsaid."""
    out = tmp_path / 'held.mcap'
    held = ['--control-period', '0.001'] if mode == 'embedded' else []
    proc = ucm('run', 'beam_ctrl_ex1_clamp_tip', '--mode', mode, '--duration', '0.05', *held,
               '--out', out)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    warnings = [line for line in proc.stderr.splitlines() if 'constraint error' in line]
    assert len(warnings) == 1, proc.stderr[-2000:]
    assert warnings[0].startswith('[ucm] warning: the constraint error reached ')
    assert '(row node31.' in warnings[0] and '; > 1e-06) at t = ' in warnings[0]
    assert 'the control period 0.001 s is too coarse for this law' in warnings[0]
    assert 'try `--control-period 0.0001` or smaller, or `--mode embedded`' in warnings[0]


def test_the_continuous_law_gives_no_constraint_warning(tmp_path):
    out = tmp_path / 'continuous.mcap'
    proc = ucm('run', 'beam_ctrl_ex1_clamp_tip', '--mode', 'embedded', '--duration', '0.05',
               '--out', out)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert 'constraint error' not in proc.stderr

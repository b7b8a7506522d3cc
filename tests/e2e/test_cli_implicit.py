"""End-to-end: `ucm run` with `integrator.method=generalized_alpha` (issue 13)."""

import numpy as np
from test_cli import ucm as cli_ucm

ALPHA = ['--set', 'integrator.method=generalized_alpha']


def ucm(*args, timeout=300):
    """`test_cli.ucm` without its check: these tests assert on the exit code themselves."""
    return cli_ucm(*args, check=False, timeout=timeout)


def test_embedded_run_reports_the_newton_work_and_lockstep_equals_sampled(tmp_path):
    """Continuous: the summary has the Newton line. Sample-and-hold: the ROS plant node
    (lockstep) and the embedded run integrate the same intervals, bit for bit."""
    out = tmp_path / 'cont.mcap'
    common = ['--duration', '0.01', *ALPHA, '--set', 'integrator.dt=1e-4']
    proc = ucm('run', 'beam_8_verlet', '--mode', 'embedded', '--out', str(out), *common)
    assert proc.returncode == 0, proc.stderr
    note = [line for line in proc.stderr.splitlines() if line.startswith('[ucm] generalized')]
    assert len(note) == 1 and ' 100 steps, ' in note[0] and 'Newton corrections/step' in note[0]
    ros_out, emb_out = tmp_path / 'ros.mcap', tmp_path / 'emb.mcap'
    sampled = [*common, '--control-period', '1e-3']
    for mode, path in (('lockstep', ros_out), ('embedded', emb_out)):
        proc = ucm('run', 'beam_8_verlet', '--mode', mode, '--out', str(path), *sampled)
        assert proc.returncode == 0, proc.stderr
    from ucm_bringup import analysis

    ros, emb, cont = (analysis.load_recording(p) for p in (ros_out, emb_out, out))
    assert ros.t.size == emb.t.size == 11
    assert np.array_equal(ros.q, emb.q) and np.array_equal(ros.v, emb.v)
    # the held zero force: the same motion as the continuous run up to the restarts of
    # the method at every interval (a_0 = q̈), far below the motion itself
    tip = cont.names.index('node9.r.z')
    assert cont.q[-1, tip] < -1e-4
    assert abs(emb.q[-1, tip] - cont.q[-1, tip]) < 1e-3 * abs(cont.q[-1, tip])


def test_newton_failure_stops_the_run_in_one_line_and_keeps_the_recording(tmp_path):
    out = tmp_path / 'fail.mcap'
    proc = ucm(
        'run', 'beam_30_sri', '--mode', 'embedded', '--out', str(out), '--duration', '0.1',
        *ALPHA, '--set', 'integrator.dt=1e-3', '--set', 'integrator.max_iterations=1',
    )  # fmt: skip
    assert proc.returncode == 1
    errors = [line for line in proc.stderr.splitlines() if line.startswith('ucm:')]
    assert len(errors) == 1 and 'Traceback' not in proc.stderr
    assert errors[0].startswith('ucm: error: generalized-alpha: Newton did not converge')
    for part in ('(step ', 'residual', 'use a smaller dt', f'the recording {out} holds t = 0'):
        assert part in errors[0]
    from ucm_bringup import analysis

    rec = analysis.load_recording(out)  # finalised, readable
    failed_at = float(errors[0].split('at t = ')[1].split(' s')[0])
    assert rec.t.size >= 2 and rec.t[-1] < failed_at


def test_a_plant_without_the_method_refuses_it_in_one_line(tmp_path):
    proc = ucm('run', 'ex1_homogeneous', '--mode', 'embedded', '--out', str(tmp_path / 'x.mcap'),
               *ALPHA)  # fmt: skip
    assert proc.returncode == 2
    assert proc.stderr.strip().startswith('ucm: error: `integrator.method` must be one of')
    assert len(proc.stderr.strip().splitlines()) == 1
    assert not (tmp_path / 'x.mcap').exists()

"""End-to-end: a beam control run that goes unstable stops at once, says why in one line
(the time, the step, the control period and the estimated limit) and leaves a finalised
MCAP, embedded and over ROS (issue 9, "Bad input and faults")."""

import os
from pathlib import Path
import subprocess
import sys

import pytest

from ucm_bringup import analysis, mcap_recovery

REPO = Path(__file__).resolve().parents[2]
# Ex. 3 with (s + 1e4)^2 and the force held over 2e-4 s: k R P^2 = 200 m of tip travel in
# one period, so the first period diverges; RK4 2.5e-6 s is below the beam's 3.87e-6 s.
ARGS = ['beam_ctrl_ex3_circle_stabilised', '--duration', '0.01', '--control-period', '2e-4',
        '--set', 'control.track.c=20000', '--set', 'control.track.k=1e8']  # fmt: skip


@pytest.mark.parametrize('mode', ['embedded', 'lockstep'])
def test_unstable_run_stops_with_one_line_and_a_finalised_recording(tmp_path, mode):
    out = tmp_path / 'run.mcap'
    proc = subprocess.run(
        [sys.executable, '-m', 'ucm_bringup.cli', 'run', *ARGS, '--mode', mode, '--out', str(out)],
        capture_output=True,
        text=True,
        timeout=300,
        env=dict(os.environ, OPENBLAS_NUM_THREADS='1'),
        cwd=REPO,
    )
    assert proc.returncode == 1, proc.stderr
    line = next(x for x in proc.stderr.splitlines() if x.startswith('ucm: '))
    assert 'beam run unstable at t = 0.0' in line
    assert 'dt = 2.5e-06 s, rk4; sample-and-hold, control period 0.0002 s' in line
    assert 'estimated stable step at the last good state (t = 0 s) 3.869e-06 s' in line
    assert 'the control period 0.0002 s is the cause' in line
    assert 'Traceback' not in proc.stderr.split('ucm: ')[-1]
    assert mcap_recovery.is_finalised(out)
    rec = analysis.load_recording(out)
    assert rec.t[0] == 0.0 and rec.t[-1] < 0.002  # stopped at once, not at 0.01 s

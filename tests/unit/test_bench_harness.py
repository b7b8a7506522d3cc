"""The closed-loop bench harness on the lattice: the three formulations (plain numpy, our
model, our compiled kernel) agree, so the ratios the bench prints compare like with like."""

import json
from pathlib import Path
import sys

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / 'benchmarks'))

import bench_lattice


def test_lattice_bench_runs_agree_and_reports_ratios(capsys):
    assert bench_lattice.main(['--quick', '--json']) == 0
    result = json.loads(capsys.readouterr().out)
    assert result['agree'] is True
    assert set(result['runs']) == {'baseline', 'model', 'compiled'}
    assert result['runs']['baseline']['speedup_vs_baseline_cpu'] == pytest.approx(1.0)
    # the same record instants and the same energy history to the tolerance level
    for run in result['runs'].values():
        assert run['max_abs_h_diff_vs_baseline'] < 1e-6
    assert all(rate > 0 for rate in result['rhs_evals_per_s'].values())


def test_ros_bench_refuses_a_cpu_run_too_short_to_sample(capsys):
    """`scripts/bench ros --only cpu --cpu-duration 1`: one line naming the flag and its
    minimum, exit 2, before any ROS process starts."""
    import bench_ros

    with pytest.raises(SystemExit) as exc:
        bench_ros.main(['--only', 'cpu', '--cpu-duration', '1'])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()[-1]
    assert '--cpu-duration' in err and 'at least 5 s' in err and 'got 1' in err, err

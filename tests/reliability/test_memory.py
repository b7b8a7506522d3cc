"""Issue 11, item 7: memory bounded independently of the run length; start-up failures that
name the node.

The issue's probes: embedded n = 10^5 grew ~1.4 GB per second of sim time (the compiled run
kept every sample until the end) and nothing refused it up front; a lockstep plant's RSS grew
~4 kB per tick (118 -> 156 MB over 10 000 ticks: its transient-local writers kept 10 000
states); a lockstep start that never became ready said "the graph did not become ready within
60 s" and named no node.
"""

from __future__ import annotations

import subprocess
import sys

import pytest
from reliability_helpers import (
    REPO,
    SMALL,
    child_pids,
    cli_env,
    finish,
    rss_kb,
    start_ucm,
)
from run_watch import ClockWatch

from ucm_bringup.launch import EXIT_NODE_FAILED, run_graph
from ucm_dynamics import scenarios

pytestmark = [pytest.mark.reliability]

_PEAK = """
import resource
from ucm_bringup.embedded import run_embedded
from ucm_dynamics import scenarios
sc = scenarios.load('ex1_homogeneous', {{'lattice.n': 5000, 'run.record_period': 0.0005,
                                         'run.duration': {duration}}})
run_embedded(sc, {out!r})
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


def _peak_kb(duration: float, out) -> int:
    proc = subprocess.run(
        [sys.executable, '-c', _PEAK.format(duration=duration, out=str(out))],
        capture_output=True, text=True, timeout=600, env=cli_env(), cwd=REPO, check=True,
    )  # fmt: skip
    return int(proc.stdout.split()[-1])


def test_embedded_peak_memory_does_not_grow_with_the_duration(tmp_path):
    """5 000 masses, 600 vs 1 800 samples: the old path kept 2 x 16 n bytes per sample
    (190 MB more for the longer run); streaming keeps one buffer of <= 32 MiB (419 samples
    here, so both runs fill it)."""
    _peak_kb(0.001, tmp_path / 'warm.mcap')  # the compiled kernel is cached (compiling costs)
    short = _peak_kb(0.3, tmp_path / 'short.mcap')
    long = _peak_kb(0.9, tmp_path / 'long.mcap')
    assert long - short < 20_000, (short, long)


@pytest.mark.ros
def test_lockstep_plant_memory_stops_growing(tmp_path):
    """101 masses, 2 500 ticks: RSS held at tick 500 and at tick 2 400 (the clock paused
    there: `--start-paused`, then run-until) differs by less than 1.5 MB (it grew ~3.5 kB
    per tick, 6.6 MB over the same ticks, until 10 000 states were held)."""
    out = tmp_path / 'long.mcap'
    proc = start_ucm('run', 'ex1_homogeneous', '--duration', '25', '--control-period', '0.01',
                     '--start-paused', '--out', out)  # fmt: skip
    try:
        with ClockWatch(0.01, proc=proc) as watch:
            watch.run_until(500)
            (plant,) = child_pids(proc.pid, 'ucm_plants.lattice')
            start = rss_kb(plant)
            watch.run_until(2400)
            end = rss_kb(plant)
            watch.resume()
        err = finish(proc, 300, [])
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err[-2000:]
    assert end - start < 1_500, (start, end)


@pytest.mark.ros
def test_a_start_that_never_becomes_ready_names_the_nodes(tmp_path):
    """No node can start Python, import rclpy and build itself in 0.05 s (the interpreter's
    start alone takes about that): the verdict names them, and the nodes stopped while
    starting print no KeyboardInterrupt traceback."""
    summary = run_graph(
        scenarios.load('ex1_homogeneous', SMALL),
        out=tmp_path / 'never.mcap',
        duration=1.0,
        control_period=0.01,
        startup_timeout=0.05,
        show_progress=False,
    )
    assert summary.exit_code == EXIT_NODE_FAILED
    assert summary.reason.startswith('the graph did not become ready within 0.05 s: ')
    assert 'plant (ucm_plants.lattice)' in summary.reason and 'still starting' in summary.reason
    assert summary.failed in {'recorder', 'plant', 'controller', 'clock'}
    for label, lines in summary.logs.items():
        assert not any('Traceback' in line or 'KeyboardInterrupt' in line for line in lines), (
            label,
            lines,
        )
    assert not any(tmp_path.iterdir())

"""Issue 11, item 4 and the exit codes: every run stops on Ctrl-C and says where it was.

The issue's probe: n = 5, ``initial.q: {3: 30.0}`` (a typo for 3.0: e^30 spring forces),
actuators [1]. DOP853 crawled with no progress line, SIGINT and SIGTERM were ignored, only
SIGKILL stopped it and a 0-byte ``.part`` was left. And a lockstep run's exit codes were 1
where docs/ros_graph.md says 3 (watchdog) and 130 (SIGINT), its "interrupted at sim time"
line was stale (6.13 s reported, the recording went on to 6.9 s).
"""

from __future__ import annotations

import os
import re
import signal

import pytest
from reliability_helpers import (
    PERIOD,
    child_pids,
    finish,
    read_until,
    small_run_args,
    start_ucm,
    wait_for_tick,
)

from ucm_bringup import analysis

pytestmark = [pytest.mark.reliability]

STIFF = ['--set', 'lattice.n=5', '--set', 'initial.q={3: 30.0}',
         '--set', 'control.actuators=[1]']  # fmt: skip


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_a_stiff_embedded_run_stops_on_a_signal_and_keeps_what_it_recorded(tmp_path, sig):
    out = tmp_path / 'stiff.mcap'
    proc = start_ucm('run', 'ex1_homogeneous', '--mode', 'embedded', '--duration', '10',
                     '--out', out, *STIFF)  # fmt: skip
    seen: list[str] = []
    try:
        warning = read_until(proc, r'step size fell to ([0-9.e+-]+) s at t = ', 120, seen)
        # the integrator crawls from here on (10 s of sim time at ~1e-12 s steps: it never
        # ends by itself); the signal must stop it (the limit is a safety net, not a speed)
        proc.send_signal(sig)
        err = finish(proc, 60, seen)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err[-2000:]
    assert 'Traceback' not in err
    assert float(warning.group(1)) < 1e-6 * 0.01  # far below the record period
    text = err
    assert 'integrator.method=Radau' in text and 'smaller state' in text
    verdict = [line for line in err.splitlines() if line.startswith('ucm: interrupted')]
    assert verdict and signal.Signals(sig).name in verdict[0], err[-2000:]
    assert f'the recording {out} holds t = 0' in verdict[0]
    rec = analysis.load_recording(out)  # finalised, with the initial state at least
    assert rec.t[0] == 0.0 and not os.path.exists(f'{out}.part')
    assert sorted(p.name for p in tmp_path.iterdir()) == ['stiff.mcap']


@pytest.mark.ros
def test_lockstep_exit_codes_are_those_the_docs_give(tmp_path):
    """Watchdog: 3, naming the node that died; SIGINT: 130, with the sim time of the last
    recorded tick (not the last progress line)."""
    proc = start_ucm(*small_run_args(tmp_path / 'dog.mcap', 300.0, '--timeout', '10'))
    seen: list[str] = []
    wait_for_tick(proc, 20, 120, seen)
    (controller,) = child_pids(proc.pid, 'ucm_controllers.energy')
    os.kill(controller, signal.SIGKILL)
    err = finish(proc, 60, seen)
    assert proc.returncode == 3, err[-2000:]
    verdict = [line for line in err.splitlines() if line.startswith('ucm: run failed')]
    # the dead node first (the clock may see its silence through the plant: a control the
    # plant never received names the plant as the one that owes the tick)
    assert verdict and verdict[0].startswith(
        'ucm: run failed (controller): controller (ucm_controllers.energy) was killed by SIGKILL'
    )
    assert 'then the clock: participant' in verdict[0] and 'silent for' in verdict[0]

    out = tmp_path / 'int.mcap'
    proc = start_ucm(*small_run_args(out, 300.0))
    seen = []
    # the clock keeps the recorder within 50 ticks (docs/reliability.md, "Memory"): at tick
    # 100 of /clock the recorder holds tick 50 at least
    wait_for_tick(proc, 100, 120, seen)
    proc.send_signal(signal.SIGINT)
    err = finish(proc, 60, seen)
    assert proc.returncode == 130, err[-2000:]
    found = re.search(r'interrupted \(SIGINT\), last recorded tick at sim time t = (\S+) s', err)
    assert found, err[-2000:]
    rec = analysis.load_recording(out)
    assert float(found.group(1)) == pytest.approx(rec.t[-1], abs=PERIOD / 2)
    assert rec.t[-1] >= 0.5 - 1e-9

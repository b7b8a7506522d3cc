"""Shared pieces of the ROS graph integration tests: a small fast scenario, recordings as
arrays, the launcher as a subprocess and its children."""

from __future__ import annotations

import os
from pathlib import Path
import re
import signal
import subprocess
import sys

import numpy as np
from run_watch import ClockWatch, finish, lines_of

from ucm_bringup.mcap_reader import read_run
from ucm_dynamics import scenarios
from ucm_msgs_py import codecs

# 11 Toda masses, q6(0) = 3 (H0 = 36.27 J), actuators m8, m9, raise to H* = 50 J with
# α0 = 0.5: H is within 1e-6 of H* after ~3 s (sample-and-hold, P = 0.01 s).
SMALL = {
    'lattice.n': 11,
    'initial.q': {6: 3.0},
    'control.actuators': [8, 9],
    'control.h_star': 50.0,
    'control.alpha0': 0.5,
}
SMALL_SET = ['lattice.n=11', 'initial.q={6: 3.0}', 'control.actuators=[8, 9]',
             'control.h_star=50.0', 'control.alpha0=0.5']  # fmt: skip
PERIOD = 0.01
DURATION = 4.0
REPO = Path(__file__).resolve().parents[2]
PYTHON = str(REPO / '.venv' / 'bin' / 'python')


def small_scenario(**extra):
    return scenarios.load('ex1_homogeneous', {**SMALL, **extra})


def recorded_states(path) -> dict[str, np.ndarray]:
    """Stamps [ns], q, v, effort of every recorded state; stamps of clock and controls."""
    run = read_run(path)
    states = [codecs.state_from_msg(m) for _, m in run.topics.get('/lattice/state', [])]
    controls = [codecs.control_from_msg(m) for _, m in run.topics.get('/lattice/control', [])]
    clock = [codecs.clock_from_msg(m) for _, m in run.topics.get('/clock', [])]
    return {
        'stamp': np.array([s[0] for s in states], dtype=np.int64),
        'q': np.array([s[1] for s in states]),
        'v': np.array([s[2] for s in states]),
        'effort': np.array([s[3] for s in states]),
        'control_stamp': np.array([c[0] for c in controls], dtype=np.int64),
        'control': np.array([c[2] for c in controls]),
        'clock': np.array(clock, dtype=np.int64),
        'energy': [codecs.energy_from_msg(m) for _, m in run.topics.get('/lattice/energy', [])],
    }


def start_launcher(out: Path, duration: float, timeout: float = 2.0, extra=()) -> subprocess.Popen:
    """``python -m ucm_bringup.launch`` on the small scenario, stderr drained from the start
    (`run_watch.lines_of`; `finish` waits and returns it)."""
    cmd = [PYTHON, '-m', 'ucm_bringup.launch', 'ex1_homogeneous', '--out', str(out),
           '--duration', str(duration), '--control-period', str(PERIOD),
           '--timeout', str(timeout), *extra]  # fmt: skip
    for item in SMALL_SET:
        cmd += ['--set', item]
    env = dict(os.environ, PYTHONUNBUFFERED='1')
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True,
                            env=env)  # fmt: skip
    lines_of(proc)
    return proc


def wait_for_line(proc: subprocess.Popen, needle: str, limit: float, seen: list[str]) -> None:
    """Wait for a stderr line of the launcher containing `needle` (an event line, never a
    progress line); the lines read are appended to `seen`."""
    lines = lines_of(proc)
    start = getattr(proc, 'ucm_cursor', 0)
    _, proc.ucm_cursor = lines.wait_for(re.escape(needle), limit, start)
    seen.extend(lines.lines[start : proc.ucm_cursor])


def wait_for_tick(proc: subprocess.Popen, tick: int, limit: float = 300.0) -> int:
    """Wait until the run's ``/clock`` (a real subscription on the session's domain)
    reached `tick` (past tick 0: the graph is up and the barrier is cycling)."""
    with ClockWatch(PERIOD, proc=proc) as watch:
        return watch.wait_for_tick(tick, proc, limit)


def children_of(pid: int) -> dict[int, str]:
    """pid -> command line of the direct children of `pid` (from /proc)."""
    out = {}
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / 'stat').read_text()
            ppid = int(stat.rsplit(')', 1)[1].split()[1])
            if ppid == pid:
                out[int(entry.name)] = (
                    (entry / 'cmdline').read_bytes().replace(b'\0', b' ').decode()
                )
        except (OSError, IndexError, ValueError):
            continue
    return out


def alive(pid: int) -> bool:
    try:
        stat = Path(f'/proc/{pid}/stat').read_text()
    except OSError:
        return False
    return stat.rsplit(')', 1)[1].split()[0] != 'Z'


def run_python(args: list[str], timeout: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run([PYTHON, *args], capture_output=True, text=True, timeout=timeout,
                          env=dict(os.environ))  # fmt: skip


__all__ = ['DURATION', 'PERIOD', 'SMALL', 'finish', 'sys']


def stop_nodes(procs: list[subprocess.Popen]) -> None:
    """SIGINT every node started by hand but the last (the clock, which ends the run), then
    wait for all of them; kill what does not stop within 30 s."""
    for proc in procs[:-1]:
        proc.send_signal(signal.SIGINT)
    for proc in procs:
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            proc.kill()

"""Shared pieces of the ROS graph integration tests: a small fast scenario, recordings as
arrays, the launcher as a subprocess and its children."""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import numpy as np

from ucm_bringup.mcap_io import read_run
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
    """``python -m ucm_bringup.launch`` on the small scenario, stderr piped (text)."""
    cmd = [PYTHON, '-m', 'ucm_bringup.launch', 'ex1_homogeneous', '--out', str(out),
           '--duration', str(duration), '--control-period', str(PERIOD),
           '--timeout', str(timeout), *extra]  # fmt: skip
    for item in SMALL_SET:
        cmd += ['--set', item]
    env = dict(os.environ, PYTHONUNBUFFERED='1')
    return subprocess.Popen(cmd, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True,
                            env=env)  # fmt: skip


def wait_for_line(proc: subprocess.Popen, needle: str, limit: float, seen: list[str]) -> None:
    """Read the launcher's stderr into `seen` until a line contains `needle`."""
    deadline = time.monotonic() + limit
    while time.monotonic() < deadline:
        line = proc.stderr.readline()
        if not line:
            break
        seen.append(line.rstrip('\n'))
        if needle in line:
            return
    raise AssertionError(f'no line with {needle!r} within {limit} s; last: {seen[-5:]}')


def wait_for_progress(proc: subprocess.Popen, min_tick: int, limit: float, seen: list[str]):
    """Read the launcher's stderr until its progress display shows tick >= `min_tick`
    (past tick 0: the graph is up and the barrier is cycling)."""
    deadline = time.monotonic() + limit
    while time.monotonic() < deadline:
        wait_for_line(proc, '[ucm] t = ', deadline - time.monotonic(), seen)
        tick = int(seen[-1].rsplit('tick ', 1)[1].split(',')[0])
        if tick >= min_tick:
            return
    raise AssertionError(f'no progress past tick {min_tick} within {limit} s: {seen[-5:]}')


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


__all__ = ['DURATION', 'PERIOD', 'SMALL', 'sys']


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

"""Shared pieces of the ROS graph integration tests: a small fast scenario, recordings as
arrays, nodes started by hand. A graph started for one test, stepped and torn down, is the
`ucm_graph` fixture's (`ucm_bringup.testing`, docs/testing.md)."""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess

import numpy as np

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


def run_python(args: list[str], timeout: float = 60.0, env=None) -> subprocess.CompletedProcess:
    """The venv's python with `args` (environment `env`, default this one's)."""
    return subprocess.run([PYTHON, *args], capture_output=True, text=True, timeout=timeout,
                          env=dict(os.environ if env is None else env))  # fmt: skip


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

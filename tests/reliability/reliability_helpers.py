"""Shared pieces of the issue-11 probes: the CLI as a user runs it, a reference run, a rogue
node on the test session's ROS domain, recordings compared bit for bit."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

import numpy as np
import run_watch
from run_watch import ClockWatch, lines_of

from ucm_dynamics import scenarios

REPO = Path(__file__).resolve().parents[2]
PERIOD = 0.01
# 11 Toda masses, q6(0) = 3, actuators m8, m9, H* = 50 J: the energy rises within 3 s.
SMALL = {
    'lattice.n': 11,
    'initial.q': {6: 3.0},
    'control.actuators': [8, 9],
    'control.h_star': 50.0,
    'control.alpha0': 0.5,
}
SMALL_SET = [
    '--set', 'lattice.n=11', '--set', 'initial.q={6: 3.0}', '--set', 'control.actuators=[8, 9]',
    '--set', 'control.h_star=50.0', '--set', 'control.alpha0=0.5',
]  # fmt: skip


def cli_env(domain: bool = True) -> dict[str, str]:
    """The environment of a user's shell: the session's ROS_DOMAIN_ID, or none at all."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS='1', PYTHONUNBUFFERED='1')
    if not domain:
        env.pop('ROS_DOMAIN_ID', None)
    return env


def ucm(*args, env=None, timeout=300, cwd=REPO, preexec_fn=None) -> subprocess.CompletedProcess:
    """``scripts/ucm ARGS`` (the CLI module under the venv's python) in `cwd`, output
    captured; `preexec_fn` runs in the child before it starts (e.g. a resource limit)."""
    return subprocess.run(
        [sys.executable, '-m', 'ucm_bringup.cli', *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=cli_env() if env is None else env,
        cwd=cwd,
        preexec_fn=preexec_fn,
    )


def start_ucm(*args, env=None) -> subprocess.Popen:
    """``scripts/ucm ARGS`` in the background; stdout and stderr drained from the start
    (`run_watch.lines_of`), so a long run never blocks on a full pipe."""
    proc = subprocess.Popen(
        [sys.executable, '-m', 'ucm_bringup.cli', *map(str, args)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=cli_env() if env is None else env,
        cwd=REPO,
    )
    lines_of(proc, 'stdout')
    lines_of(proc)
    return proc


def one_line_error(proc, needle: str) -> None:
    """`proc` was refused as bad input: exit 2, one line ``ucm: error: ...`` holding
    `needle` on stderr, and no ROS graph started."""
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('ucm: error:'), proc.stderr
    assert needle in lines[0], lines[0]
    assert 'ROS_DOMAIN_ID=' not in proc.stderr  # no graph was started


def good_recording(directory: Path) -> tuple[Path, bytes]:
    """A finalised recording the user wants to keep, ``directory/p.mcap``, and its bytes."""
    from ucm_bringup.embedded import run_embedded

    sc = scenarios.load('ex1_homogeneous', {**SMALL, 'run.duration': 0.5})
    path = run_embedded(sc, directory / 'p.mcap')
    return path, path.read_bytes()


def small_run_args(out, duration: float, *extra) -> list[str]:
    return ['run', 'ex1_homogeneous', '--out', str(out), '--duration', str(duration),
            '--control-period', str(PERIOD), *SMALL_SET, *extra]  # fmt: skip


def read_until(proc: subprocess.Popen, pattern: str, limit: float, seen: list[str]):
    """Wait for a stderr line of `proc` matching the regex `pattern` (an event line: the
    domain, the run id, a warning; never a progress line); its match. The lines read are
    appended to `seen`."""
    lines = lines_of(proc)
    start = getattr(proc, 'ucm_cursor', 0)
    found, proc.ucm_cursor = lines.wait_for(pattern, limit, start)
    seen.extend(lines.lines[start : proc.ucm_cursor])
    return found


def wait_for_tick(proc: subprocess.Popen, tick: int, limit: float, seen: list[str]) -> int:
    """Wait until the run's ``/clock`` (a real subscription on the session's domain)
    reached `tick` of the small scenario's period; the tick seen. Never reads progress."""
    with ClockWatch(PERIOD, proc=proc) as watch:
        return watch.wait_for_tick(tick, proc, limit)


def finish(proc: subprocess.Popen, timeout: float, seen: list[str]) -> str:
    """Wait for `proc` (killed after `timeout` [s]); everything it wrote on stderr."""
    return run_watch.finish(proc, timeout)


def reference(duration: float, tmp: Path, **extra):
    """The embedded sample-and-hold run of the small scenario (what lockstep must equal)."""
    from ucm_bringup import analysis
    from ucm_bringup.embedded import run_embedded

    sc = scenarios.load(
        'ex1_homogeneous',
        {**SMALL, **extra, 'run.duration': duration, 'run.control_period': PERIOD},
    )
    out = run_embedded(sc, tmp / f'reference_{duration:g}.mcap')
    return analysis.load_recording(out)


def assert_same_run(rec, ref, prefix: bool = False) -> None:
    """t, q, v, control and every energy label equal bit for bit (a prefix of `ref`)."""
    k = rec.t.size if prefix else ref.t.size
    assert rec.t.size == k and k > 0, (rec.t.size, ref.t.size)
    assert np.array_equal(rec.t, ref.t[:k])
    assert np.array_equal(rec.q, ref.q[:k]) and np.array_equal(rec.v, ref.v[:k])
    assert np.array_equal(rec.effort, ref.effort[:k])
    kc = rec.control.shape[0]
    assert np.array_equal(rec.control, ref.control[:kc])
    for label, values in rec.energy.items():
        assert np.array_equal(values, ref.energy[label][: values.size]), label


def every_tick(rec, interrupted: bool = False) -> None:
    """Every recorded topic holds every tick: states, energies and controls on one grid. An
    interrupted run may lack the last tick's energy and control (the signal can land between
    the state and them)."""
    grid = np.round(rec.t / PERIOD)
    assert np.array_equal(grid, np.arange(rec.t.size)), 'states: a tick missing or repeated'
    for name, stamps in (('energy', rec.energy_t), ('control', rec.control_t)):
        whole = np.array_equal(stamps, rec.t)
        cut = interrupted and np.array_equal(stamps, rec.t[:-1])
        assert whole or cut, f'{name}: a tick missing'


def child_pids(pid: int, needle: str) -> list[int]:
    """Pids of the descendants of `pid` whose command line contains `needle`."""
    found, frontier = [], [pid]
    while frontier:
        parent = frontier.pop()
        for entry in Path('/proc').iterdir():
            if not entry.name.isdigit():
                continue
            try:
                stat = (entry / 'stat').read_text()
                if int(stat.rsplit(')', 1)[1].split()[1]) != parent:
                    continue
                cmd = (entry / 'cmdline').read_bytes().replace(b'\0', b' ').decode()
            except (OSError, IndexError, ValueError):
                continue
            frontier.append(int(entry.name))
            if needle in cmd:
                found.append(int(entry.name))
    return found


def rss_kb(pid: int) -> int:
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1])
    raise AssertionError(f'no VmRSS for {pid}')


@contextlib.contextmanager
def rogue_node(name: str = 'rogue'):
    """An rclpy node of its own context on the session's domain: a stranger to any run."""
    import rclpy
    from rclpy.node import Node

    context = rclpy.Context()
    rclpy.init(context=context, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = Node(name, context=context)
    try:
        yield node
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def wait_matched(publisher, count: int = 1, limit: float = 20.0, over=None) -> None:
    """Wait until `publisher` has `count` matched readers; ``over()`` true ends the wait
    early (the run those readers belong to has ended)."""
    deadline = time.monotonic() + limit
    while publisher.get_subscription_count() < count:
        if over is not None and over():
            return
        assert time.monotonic() < deadline, f'{publisher.topic_name}: no reader matched'
        time.sleep(0.05)


def stop(proc: subprocess.Popen, sig=signal.SIGINT) -> None:
    if proc.poll() is None:
        proc.send_signal(sig)

"""pytest plugin for your own tests against a ucm plant: the ``ucm_graph`` fixture.

``ucm_graph(SCENARIO, ...)`` starts one plant graph for the test (sim clock, plant,
recorder and, unless ``controller='external'``, ucm's controller: ``python -m
ucm_bringup.launch``, the door of ``ucm run``) on a ROS domain of its own, and hands back a
`UcmGraph`: its domain id, namespace, run id and topic names, ``step(n)`` and ``state()``
(over a real rclpy subscription on that domain), ``popen(cmd)`` to start your node with the
graph's environment, ``wait()`` for the end of the run and ``recording``, the MCAP. Every
process it started (the graph's nodes, yours) is stopped when the test ends, passed or
failed: SIGINT (the recorder finalises its file), then SIGKILL what is left.

Load it with ``pytest -p ucm_bringup.testing``, ``pytest_plugins = ["ucm_bringup.testing"]``
in your root conftest.py, or nothing: an installed ucm_bringup registers it under the
``pytest11`` entry point. docs/testing.md has a complete example.

The domain: a free ROS_DOMAIN_ID in 1..101, reserved for the test as ``ucm run`` and the
test sessions reserve theirs (`ucm_bringup.launch.reserve_domain`), so concurrent tests and
runs never share one. ``step`` and ``state`` need a paused start (``start_paused=True``, the
default): the clock publishes tick 0 and the n ticks asked for, then waits again.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
import contextlib
from dataclasses import dataclass
import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

#: wall time [s] ``step``, ``state`` and ``wait`` allow by default (a safety net: the first
#: run of a plant compiles its kernels, and a loaded host is slow)
WAIT_LIMIT = 600.0
#: grace [s] between SIGINT and SIGKILL at teardown
STOP_GRACE = 30.0


@dataclass(frozen=True)
class State:
    """One ``/<plant>/state``: stamp [ns], joint names, q, v, effort (the force held over
    the interval that ended at the stamp)."""

    stamp_ns: int
    names: tuple[str, ...]
    q: np.ndarray
    v: np.ndarray
    effort: np.ndarray

    @property
    def t(self) -> float:
        """Sim time [s]."""
        return self.stamp_ns * 1e-9


class _Lines:
    """A child's stderr, drained in a thread (a long run never blocks on a full pipe)."""

    def __init__(self, stream) -> None:
        self.lines: list[str] = []
        self._thread = threading.Thread(target=self._drain, args=(stream,), daemon=True)
        self._thread.start()

    def _drain(self, stream) -> None:
        for line in iter(stream.readline, ''):
            self.lines.extend(line.rstrip('\n').split('\r'))

    def text(self, limit: float = 10.0) -> str:
        self._thread.join(limit)
        return '\n'.join(self.lines)


def _children(pid: int) -> list[int]:
    """Every descendant of `pid` (from /proc), deepest last."""
    parents: dict[int, list[int]] = {}
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            ppid = int((entry / 'stat').read_text().rsplit(')', 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        parents.setdefault(ppid, []).append(int(entry.name))
    out, todo = [], [pid]
    while todo:
        kids = parents.get(todo.pop(), [])
        out += kids
        todo += kids
    return out


def alive(pid: int) -> bool:
    """True while process `pid` exists and is not a zombie."""
    try:
        stat = Path(f'/proc/{pid}/stat').read_text()
    except OSError:
        return False
    return stat.rsplit(')', 1)[1].split()[0] != 'Z'


class UcmGraph:
    """One plant graph started for a test (`ucm_graph`). Attributes:

    - ``domain_id``: its ROS_DOMAIN_ID; ``env``: the environment to start a node on it
      (`popen` uses it); ``namespace`` (``''``: the root); ``run_id`` (``header.frame_id``
      of every message of the run; a control must carry it, copy the state's header);
    - ``topics``: ``state``, ``control``, ``wrench``, ``energy``, ``clock`` -> the names;
    - ``period``: the tick period [s]; ``recording``: the MCAP (finalised once the run
      ended: `wait`, or the test's end).
    """

    def __init__(self, scenario, config: dict, directory: Path) -> None:
        from ucm_bringup.launch import reserve_domain
        from ucm_bringup.run_metadata import new_run_id
        from ucm_msgs_py import topics

        self.scenario = scenario
        self.namespace = topics.normalise_namespace(config['namespace'])
        self.run_id = new_run_id()
        self.recording = directory / 'run.mcap'
        self.period = config['control_period']
        self._lease = reserve_domain(f'pytest pid {os.getpid()}, ucm_graph {self.run_id}')
        self.domain_id = self._lease.domain_id
        plant = scenario.plant
        self.topics = {
            'state': topics.state_topic(plant, self.namespace),
            'control': topics.control_topic(plant, self.namespace),
            'wrench': topics.wrench_topic(plant, self.namespace),
            'energy': topics.energy_topic(plant, self.namespace),
            'clock': topics.CLOCK,
        }
        self.env = {
            **os.environ,
            'ROS_DOMAIN_ID': str(self.domain_id),
            'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
            'PYTHONUNBUFFERED': '1',
        }
        self.directory = directory
        self._procs: list[subprocess.Popen] = []
        self._logs: list = []  # the node logs `popen` opened
        self._states: list[State] = []
        self._node = self._context = self._executor = None
        cmd = self._command(config)
        self.launcher = self.popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        self._log = _Lines(self.launcher.stderr)

    def _command(self, config: dict) -> list[str]:
        cmd = [sys.executable, '-m', 'ucm_bringup.launch', config['scenario'],
               '--out', str(self.recording), '--run-id', self.run_id,
               '--controller', config['controller'], '--namespace', self.namespace,
               '--timeout', str(config['timeout']),
               '--ready-timeout', str(config['ready_timeout']),
               '--control-period', repr(self.period)]  # fmt: skip
        if config['duration'] is not None:
            cmd += ['--duration', repr(config['duration'])]
        if config['start_paused']:
            cmd.append('--start-paused')
        for item in config['set']:
            cmd += ['--set', item]
        return cmd

    # -- your nodes -------------------------------------------------------------------------
    def popen(self, cmd: list[str], **kwargs) -> subprocess.Popen:
        """Start `cmd` (``subprocess.Popen`` arguments) with the graph's environment
        (``env`` added to it, if given); stopped with the graph. Its output goes to
        ``<directory>/node_<k>.log`` unless `stdout`/`stderr` are given."""
        kwargs['env'] = {**self.env, **kwargs.get('env', {})}
        kwargs.setdefault('text', True)
        if 'stdout' not in kwargs or 'stderr' not in kwargs:
            log = open(self.directory / f'node_{len(self._procs)}.log', 'w')  # noqa: SIM115
            self._logs.append(log)
            kwargs.setdefault('stdout', log)
            kwargs.setdefault('stderr', subprocess.STDOUT)
        proc = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, **kwargs)
        self._procs.append(proc)
        return proc

    def pids(self) -> list[int]:
        """Every process of the test's graph now: its launcher, the nodes, yours."""
        own = [p.pid for p in self._procs if p.poll() is None]
        return own + [c for pid in own for c in _children(pid)]

    def processes(self) -> dict[int, str]:
        """pid -> command line of every process of `pids`."""
        out = {}
        for pid in self.pids():
            with contextlib.suppress(OSError):
                out[pid] = Path(f'/proc/{pid}/cmdline').read_bytes().replace(b'\0', b' ').decode()
        return out

    @property
    def log(self) -> str:
        """What the launcher wrote so far (its stderr)."""
        return '\n'.join(self._log.lines)

    # -- the state --------------------------------------------------------------------------
    def _probe(self):
        """This process's rclpy node on the graph's domain, subscribed to the state."""
        if self._node is None:
            import rclpy
            from rclpy.executors import SingleThreadedExecutor
            from rclpy.qos import DurabilityPolicy, QoSProfile
            from sensor_msgs.msg import JointState

            self._context = rclpy.Context()
            rclpy.init(context=self._context, domain_id=self.domain_id)
            self._node = rclpy.create_node('ucm_graph_probe', context=self._context)
            self._executor = SingleThreadedExecutor(context=self._context)
            self._executor.add_node(self._node)
            qos = QoSProfile(depth=1000, durability=DurabilityPolicy.TRANSIENT_LOCAL)
            self._node.create_subscription(JointState, self.topics['state'], self._keep, qos)
        return self._node

    def _keep(self, msg) -> None:
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        self._states.append(
            State(
                stamp,
                tuple(msg.name),
                np.array(msg.position),
                np.array(msg.velocity),
                np.array(msg.effort),
            )
        )

    def _spin_until(self, done, limit: float, what: str) -> None:
        self._probe()
        deadline = time.monotonic() + limit
        while not done():
            if self.launcher.poll() is not None:
                raise AssertionError(f'the run ended while {what}:\n{self._log.text()[-3000:]}')
            if time.monotonic() > deadline:
                raise AssertionError(f'{what}: not within {limit:g} s\n{self.log[-3000:]}')
            self._executor.spin_once(timeout_sec=0.1)

    def state(self, limit: float = WAIT_LIMIT) -> State:
        """The latest state received (waits for the first)."""
        self._spin_until(lambda: bool(self._states), limit, 'waiting for the first state')
        self._executor.spin_once(timeout_sec=0)
        return self._states[-1]

    def states(self) -> list[State]:
        """Every state received so far, in order."""
        return list(self._states)

    def _call(self, srv_type, name: str, request, limit: float):
        """Call the service `name` of the graph (waits for it) and return the answer."""
        node = self._probe()
        client = node.create_client(srv_type, name)
        try:
            self._spin_until(client.service_is_ready, limit, f'waiting for {name}')
            future = client.call_async(request)
            self._spin_until(future.done, limit, f'calling {name}')
            return future.result()
        finally:
            node.destroy_client(client)

    def clock_state(self, limit: float = WAIT_LIMIT) -> dict:
        """The sim clock's ``~/get_state`` (``state``: 0 stopped, 1 playing, 2 paused,
        3 quitting; ``tick``: the last tick granted; ``t`` [s])."""
        import json

        from std_srvs.srv import Trigger

        name = f'{self.namespace}/sim_clock/get_state'
        return json.loads(self._call(Trigger, name, Trigger.Request(), limit).message)

    def step(self, n: int = 1, limit: float = WAIT_LIMIT) -> State:
        """Advance a paused run `n` ticks (from before tick 0: tick 0, then `n`) and return
        the state of the last one (the clock's live parameter ``step_ticks``)."""
        from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
        from rcl_interfaces.srv import SetParameters

        if not (isinstance(n, int) and n >= 1):
            raise ValueError(f'`n` must be a positive integer, got {n!r}')
        clock = self.clock_state(limit)
        target = (n if clock['state'] == 0 else clock['tick'] + n) * round(self.period * 1e9)
        name = f'{self.namespace}/sim_clock/set_parameters'
        value = ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=n)
        request = SetParameters.Request(parameters=[Parameter(name='step_ticks', value=value)])
        result = self._call(SetParameters, name, request, limit).results[0]
        if not result.successful:
            raise AssertionError(f'{name}: step_ticks {n} refused: {result.reason}')
        self._spin_until(
            lambda: bool(self._states) and self._states[-1].stamp_ns >= target,
            limit,
            f'waiting for the state at {target} ns',
        )
        return next(s for s in self._states if s.stamp_ns == target)

    # -- the end ----------------------------------------------------------------------------
    def wait(self, limit: float = WAIT_LIMIT) -> int:
        """Wait for the run to end (its duration reached, or a failure); its exit code.
        The recording is then final."""
        try:
            return self.launcher.wait(limit)
        except subprocess.TimeoutExpired:
            raise AssertionError(f'the run did not end within {limit:g} s') from None

    def stop(self) -> int:
        """End the run now (SIGINT: the recorder finalises); its exit code."""
        if self.launcher.poll() is None:
            self.launcher.send_signal(signal.SIGINT)
        return self.wait(STOP_GRACE * 4)

    def output(self) -> str:
        """Everything the launcher wrote, once it has ended."""
        return self._log.text()

    def close(self) -> None:
        """Stop every process (SIGINT, then SIGKILL after `STOP_GRACE`), the probe node
        and the domain's reservation. Idempotent."""
        pids = self.pids()
        for proc in reversed(self._procs):  # your nodes first, then the launcher
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        deadline = time.monotonic() + STOP_GRACE
        while any(alive(pid) for pid in pids) and time.monotonic() < deadline:
            for proc in self._procs:
                proc.poll()  # reap
            time.sleep(0.05)
        for pid in pids:
            if alive(pid):
                with contextlib.suppress(ProcessLookupError):
                    os.kill(pid, signal.SIGKILL)
        for proc in self._procs:
            with contextlib.suppress(subprocess.TimeoutExpired):
                proc.wait(5.0)
        for log in self._logs:
            log.close()
        if self._node is not None:
            self._executor.shutdown()
            self._node.destroy_node()
            self._context.try_shutdown()
            self._node = None
        self._lease.release()


def start_graph(
    directory: Path,
    scenario: str,
    *,
    set: Iterable[str] = (),
    controller: str = 'ucm',
    duration: float | None = None,
    control_period: float | None = None,
    namespace: str = '',
    timeout: float = 30.0,
    ready_timeout: float = 600.0,
    start_paused: bool = True,
) -> UcmGraph:
    """Start the graph of `scenario` (a built-in name or a YAML file) with the scenario
    fields `set` (``'key=value'``), ``controller`` ``'ucm'`` or ``'external'``, sim time
    `duration` and tick period `control_period` [s] (default the scenario's), watchdog
    `timeout` [s], and, with `start_paused`, stopped before tick 0. Raises ValueError (one
    line) for a scenario that does not load. The caller closes it (`UcmGraph.close`)."""
    from ucm_dynamics import scenarios

    overrides = scenarios.parse_overrides(set)
    if duration is not None:
        overrides['run.duration'] = duration
    if control_period is not None:
        overrides['run.control_period'] = control_period
    loaded = scenarios.load(scenario, overrides)
    period = loaded.control_period or loaded.record_period
    config = {
        'scenario': scenario, 'set': list(set), 'controller': controller,
        'duration': duration, 'control_period': period, 'namespace': namespace,
        'timeout': timeout, 'ready_timeout': ready_timeout, 'start_paused': start_paused,
    }  # fmt: skip
    return UcmGraph(loaded, config, directory)


@pytest.fixture
def ucm_graph(tmp_path_factory) -> Iterator:
    """``ucm_graph(SCENARIO, **options) -> UcmGraph`` (options: `start_graph`); every graph
    started is torn down when the test ends, whatever its outcome."""
    graphs: list[UcmGraph] = []

    def start(scenario: str, **options) -> UcmGraph:
        graph = start_graph(tmp_path_factory.mktemp('ucm_graph'), scenario, **options)
        graphs.append(graph)
        return graph

    yield start
    for graph in graphs:
        graph.close()

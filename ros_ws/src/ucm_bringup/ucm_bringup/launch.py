"""Run a scenario as a ROS 2 graph: sim clock, plant, controller, recorder.

`run_graph` is what ``scripts/ucm run SCENARIO --mode lockstep|realtime`` calls. It writes
one params file (every node reads its own section), then either

- starts each node as its own ``python -m`` process (the venv's python; loopback discovery;
  the caller's ``ROS_DOMAIN_ID``), prefixes their output (``[plant] ...``), shows progress
  (sim time, ticks/s) on stderr, and stops them cleanly, or
- with ``single_process=True`` builds the same node classes on one executor in this process.

Failures propagate: a node that exits on its own, a watchdog verdict of the clock, a graph
that never becomes ready, or Ctrl-C end the run with a non-zero `RunSummary.exit_code` and a
one-line `RunSummary.reason` that names the node; the recorder is always stopped with
SIGINT first, so the MCAP is finalised with everything received up to that point.
"""

from __future__ import annotations

from collections import deque
import contextlib
import copy
from dataclasses import dataclass, field, replace
from importlib import resources
import os
from pathlib import Path
import shlex
import signal
import subprocess
import sys
import tempfile
import threading
import time
from typing import Any, TextIO

import yaml

from ucm_msgs_py import topics

EXIT_OK = 0
EXIT_NODE_FAILED = 1
EXIT_WATCHDOG = 3
EXIT_INTERRUPTED = 130
MODES = ('lockstep', 'realtime')

#: the Fast DDS discovery profile of every node (ucm_nodes/dds_profile.xml says why)
DDS_PROFILE = str(resources.files('ucm_nodes') / 'dds_profile.xml')

# Time allowed for the graph to become ready (processes start, import, discover) [s].
STARTUP_TIMEOUT = 60.0
# Grace per child on stop (SIGINT, then SIGTERM, then SIGKILL) [s]; the recorder gets more
# because it drains and finalises the MCAP.
STOP_GRACE = 5.0
RECORDER_GRACE = 20.0


@dataclass
class RunSummary:
    """Outcome of `run_graph`. ``exit_code`` 0 = the run reached its duration."""

    exit_code: int
    mode: str
    out: Path | None
    ticks: int = 0
    sim_time: float = 0.0
    wall_s: float = 0.0
    ticks_per_s: float = 0.0
    failed: str | None = None
    reason: str = ''
    logs: dict[str, list[str]] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.exit_code == EXIT_OK


def _nest(flat: dict[str, Any]) -> dict:
    """``{'a.b': 1}`` -> ``{'a': {'b': 1}}`` (the params-file form of dotted names)."""
    tree: dict = {}
    for key, value in flat.items():
        node = tree
        parts = key.split('.')
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = value
    return tree


@dataclass(frozen=True)
class NodeSpec:
    """One node of a run: how to start it and what it publishes and subscribes.

    The launcher derives from these, for any number of plants and controllers, the
    subscriber counts every publisher waits for before tick 0 and the recorder's topics.
    ``factory`` is ``(module, callable, args)`` building the node in this process
    (``--single-process``).
    """

    label: str
    name: str
    module: str
    factory: tuple[str, str, tuple]
    publishes: tuple[str, ...] = ()
    subscribes: tuple[str, ...] = ()


CLOCK_NODE = 'sim_clock'
RECORDER_NODE = 'ucm_recorder'


def graph_nodes(scenario, record: bool) -> list[NodeSpec]:
    """The nodes of a run of `scenario`, in start order: recorder, plant, controller, clock."""
    plant = scenario.plant
    state, control = topics.state_topic(plant), topics.control_topic(plant)
    controller = scenario.controller
    plant_node = NodeSpec(
        'plant',
        plant,
        scenario.spec.node_module,
        ('ucm_plants.plant_node', 'PlantNode', (plant,)),
        publishes=(state, topics.energy_topic(plant), *_markers(scenario)),
        subscribes=(topics.CLOCK, *([control] if controller else [])),
    )
    nodes = [plant_node]
    if controller is not None:
        law = scenario.data['control']['law']
        diagnostics = tuple(
            topics.diagnostic_topic(controller.node, d) for d in controller.diagnostics
        )
        nodes.append(
            NodeSpec(
                'controller',
                controller.node,
                controller.module,
                ('ucm_controllers.controller_node', 'ControllerNode', (plant, law)),
                publishes=(control, topics.wrench_topic(plant), *diagnostics),
                subscribes=(state,),
            )
        )
    barrier = tuple(n.publishes[0] for n in nodes)  # each participant's tick report
    nodes.append(
        NodeSpec(
            'clock',
            CLOCK_NODE,
            'ucm_plants.sim_clock',
            ('ucm_plants.sim_clock', 'SimClock', ()),
            publishes=(topics.CLOCK,),
            subscribes=barrier,
        )
    )
    if record:
        # the recorder writes /clock from the state's stamps instead of reading it
        recorded = tuple(t for n in nodes for t in n.publishes if t != topics.CLOCK)
        nodes.insert(
            0,
            NodeSpec(
                'recorder',
                RECORDER_NODE,
                'ucm_bringup.record',
                ('ucm_bringup.record', 'Recorder', ()),
                subscribes=recorded,
            ),
        )
    return nodes


def _markers(scenario) -> tuple[str, ...]:
    """The plant's markers topic, if it draws itself and the rate is not 0."""
    shown = scenario.spec.markers is not None and scenario.data['run']['marker_rate'] > 0
    return (topics.markers_topic(scenario.plant),) if shown else ()


def subscriber_counts(nodes: list[NodeSpec]) -> dict[str, int]:
    """Published topic -> how many subscriptions the run's nodes make to it: what each
    publisher must see matched before tick 0.

    No node runs rclpy's time source (``use_sim_time: false``): the plant reads /clock for
    its ticks anyway and the others follow sim time from the stamps they receive
    (`ucm_nodes.simtime`), which saves one /clock delivery per node and tick.
    """
    published = dict.fromkeys(t for n in nodes for t in n.publishes)
    return {t: sum(t in n.subscribes for n in nodes) for t in published}


@dataclass(frozen=True)
class RunConfig:
    """How to run a scenario as a graph (`run_graph`).

    Attributes
    ----------
    mode : {'lockstep', 'realtime'}
    out : path or None
        The MCAP to record (None: no recorder).
    duration : float, optional
        Sim time [s]; default the scenario's ``run.duration``.
    control_period : float, optional
        Sample-and-hold period = tick period [s]; default the scenario's
        ``run.control_period``, else its ``run.record_period``.
    single_process : bool
        Every node on one executor in this process instead of one process per node.
    real_time_factor : float
        Realtime mode: sim seconds per wall second.
    participant_timeout : float
        The clock's watchdog [s] (wall time a participant may stay silent).
    record_period : float, optional
        Keep one message per record period [s] (by header stamp) of every recorded topic
        but /clock (a plant that ticks faster than it is recorded).
    node_overrides : dict node name -> {dotted parameter: value}, optional
        Parameters of one node on top of the generated ones (tests start a plant with an
        invalid parameter this way).
    show_progress, log, env, workdir, command
        Progress lines on `log` (default stderr); the children's environment; where the
        params file goes; the command line recorded in the ``ucm_run`` metadata.
    """

    mode: str = 'lockstep'
    out: str | os.PathLike | None = 'run.mcap'
    duration: float | None = None
    control_period: float | None = None
    single_process: bool = False
    real_time_factor: float = 1.0
    participant_timeout: float = 5.0
    record_period: float | None = None
    node_overrides: dict[str, dict[str, Any]] | None = None
    show_progress: bool = True
    log: TextIO | None = None
    env: dict[str, str] | None = None
    workdir: str | os.PathLike | None = None
    command: str = ''


def graph_parameters(
    scenario,
    nodes: list[NodeSpec],
    config: RunConfig,
    *,
    duration: float,
    control_period: float,
    out: Path | None,
    recorder_window: int = 50,
) -> dict[str, dict]:
    """Node name -> parameters of one run (the content of the params file)."""
    if config.mode not in MODES:
        raise ValueError(f'`mode` must be one of {MODES}, got {config.mode!r}')
    flat = scenario.to_ros_params()
    flat['run.duration'] = float(duration)
    flat['run.control_period'] = float(control_period)
    scenario_params = _nest(flat)
    wait = subscriber_counts(nodes)
    by_label = {n.label: n for n in nodes}
    participants = [f'{n.name}={n.publishes[0]}' for n in nodes if n.label == 'plant']
    followers = [f'{n.name}={n.publishes[0]}' for n in nodes if n.label == 'controller']
    record = 'recorder' in by_label
    params: dict[str, dict] = {}
    for node in nodes:
        if node.label == 'clock':
            params[node.name] = {
                'mode': config.mode,
                'period': float(control_period),
                'duration': float(duration),
                'participants': participants,
                'followers': followers or [''],
                'wait_subscribers': [f'{t}={c}' for t, c in wait.items() if c > 0],
                'real_time_factor': float(config.real_time_factor),
                'participant_timeout': float(config.participant_timeout),
                'recorder_window': int(recorder_window)
                if record and config.mode == 'lockstep'
                else 0,
            }
            continue
        own: dict[str, Any] = {'use_sim_time': False}
        if node.label == 'recorder':
            state = topics.state_topic(scenario.plant)
            own.update(output=str(out), topics=[topics.CLOCK, *node.subscribes], clock_from=state)
            if config.record_period is not None:
                # markers come at their own visual rate and carry no top-level stamp
                own['record_periods'] = [
                    f'{t}:{config.record_period!r}'
                    for t in node.subscribes
                    if topics.type_for_topic(t) != topics.MARKERS_TYPE
                ]
        else:
            own['wait_matched'] = [f'{t}={wait[t]}' for t in node.publishes if wait[t] > 0]
            if node.label == 'plant':
                own.update(mode=config.mode, controlled='controller' in by_label)
            own.update(copy.deepcopy(scenario_params))
        params[node.name] = own
    for name, values in (config.node_overrides or {}).items():
        if name not in params:
            raise ValueError(f'`node_overrides` names a node not in this run: {name!r}')
        params[name].update(_nest(values))
    return params


def write_params_file(params: dict[str, dict], path: Path) -> Path:
    """Write node name -> parameters as a ROS 2 params file (``ros__parameters``)."""
    doc = {name: {'ros__parameters': values} for name, values in params.items()}
    # rcl's parser refuses YAML aliases, so shared lists are written out in full.
    dumper = type('NoAliasDumper', (yaml.SafeDumper,), {'ignore_aliases': lambda *a: True})
    path.write_text(
        yaml.dump(doc, Dumper=dumper, sort_keys=False, default_flow_style=None, width=99)
    )
    return path


def _node_env(env: dict[str, str] | None) -> dict[str, str]:
    out = dict(os.environ if env is None else env)
    out['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    out.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE', DDS_PROFILE)
    out.setdefault('AMENT_PREFIX_PATH', sys.prefix)
    out['PYTHONUNBUFFERED'] = '1'
    return out


def _die_with_parent() -> None:
    """In the child: get SIGTERM if the launcher dies (no orphaned nodes)."""
    try:
        import ctypes

        ctypes.CDLL('libc.so.6', use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except OSError:
        pass


class _Child:
    """One node process: its output is prefixed and kept (last lines) for the summary."""

    def __init__(self, label: str, module: str, params_file: Path, env, log: TextIO, sink):
        self.label = label
        self.lines: deque[str] = deque(maxlen=40)
        self.log = log
        self.sink = sink
        cmd = [sys.executable, '-m', module, '--ros-args', '--params-file', str(params_file)]
        self.proc = subprocess.Popen(
            cmd,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env=env,
            text=True,
            bufsize=1,
            process_group=0,  # Ctrl-C reaches the launcher only; it stops children in order
            preexec_fn=_die_with_parent,
        )
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self) -> None:
        for raw in self.proc.stdout:
            line = raw.rstrip('\n')
            self.lines.append(line)
            if not self.sink(self.label, line):
                print(f'[{self.label}] {line}', file=self.log, flush=True)

    def exited(self) -> int | None:
        return self.proc.poll()

    def last_error(self) -> str:
        for line in reversed(self.lines):
            if line.strip():
                return line.strip()
        return ''

    def stop(self, sig: int = signal.SIGINT) -> None:
        if self.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                self.proc.send_signal(sig)

    def wait_or_kill(self, grace: float) -> int:
        try:
            return self.proc.wait(grace)
        except subprocess.TimeoutExpired:
            self.proc.terminate()
        try:
            return self.proc.wait(grace / 2)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            return self.proc.wait()


class _Progress:
    """Parses the clock's lines: start, progress, done, failure."""

    def __init__(self, log: TextIO, last_tick_time: float, show: bool):
        self.log = log
        self.show = show
        self.total = last_tick_time
        self.started = False
        self.done: dict[str, str] | None = None
        self.failure = ''
        self.tick = 0
        self.t_ns = 0

    def __call__(self, label: str, line: str) -> bool:
        if label != 'clock':
            return False
        if line.startswith('ucm_clock started'):
            self.started = True
            return not self.show
        if line.startswith('ucm_clock progress') or line.startswith('ucm_clock done'):
            fields = dict(item.split('=', 1) for item in line.split()[2:] if '=' in item)
            self.tick = int(fields.get('tick', fields.get('ticks', self.tick)))
            self.t_ns = int(fields.get('t_ns', self.t_ns))
            if line.startswith('ucm_clock done'):
                self.done = fields
            if self.show:
                rate = float(fields.get('ticks_per_s', 0.0))
                print(
                    f'[ucm] t = {self.t_ns * 1e-9:.6g} / {self.total:g} s, tick {self.tick}, '
                    f'{rate:.0f} ticks/s',
                    file=self.log,
                    flush=True,
                )
            return True
        if line.startswith('ucm_clock: FAILED'):
            self.failure = line.split('FAILED', 1)[1].strip()
        return False


def _check_run_args(mode: str, duration: float, control_period: float) -> None:
    if mode not in MODES:
        raise ValueError(f'`mode` must be one of {MODES}, got {mode!r}')
    if not duration > 0:
        raise ValueError(f'`duration` must be positive [s], got {duration}')
    if not control_period > 0 or control_period > duration:
        raise ValueError(
            f'`control_period` must be in (0, duration] [s], got {control_period} '
            '(lockstep and realtime runs are sampled-data: pass --control-period)'
        )


def run_graph(scenario, config: RunConfig | None = None, **fields: Any) -> RunSummary:
    """Run `scenario` as a ROS graph and return its `RunSummary`.

    ``config`` (a `RunConfig`) says how; keyword arguments are `RunConfig` fields on top
    of it (``run_graph(sc, mode='realtime', out=None)``).
    """
    config = replace(config or RunConfig(), **fields)
    log = sys.stderr if config.log is None else config.log
    duration = float(scenario.duration if config.duration is None else config.duration)
    control_period = config.control_period
    if control_period is None:
        control_period = scenario.control_period or scenario.record_period
    control_period = float(control_period)
    _check_run_args(config.mode, duration, control_period)
    out_path = None if config.out is None else Path(config.out).resolve()
    nodes = graph_nodes(scenario, record=out_path is not None)
    params = graph_parameters(
        scenario, nodes, config, duration=duration, control_period=control_period, out=out_path
    )
    with tempfile.TemporaryDirectory(prefix='ucm_run_', dir=config.workdir) as tmp:
        if out_path is not None:
            # the records every ucm recording carries (ucm_run, ucm_scenario)
            from ucm_bringup.run_metadata import run_metadata

            command = config.command or shlex.join(sys.argv)
            meta = run_metadata(scenario, config.mode, control_period, command)
            meta_file = Path(tmp) / 'metadata.yaml'
            meta_file.write_text(yaml.safe_dump(meta, sort_keys=False))
            params[RECORDER_NODE]['metadata_file'] = str(meta_file)
        params_file = write_params_file(params, Path(tmp) / 'params.yaml')
        run = _run_single_process if config.single_process else _run_processes
        return run(nodes, params_file, config, out_path, duration, log)


def _run_processes(nodes, params_file, config, out, duration, log) -> RunSummary:
    progress = _Progress(log, duration, config.show_progress)
    node_env = _node_env(config.env)
    timeout = config.participant_timeout
    children: dict[str, _Child] = {}
    interrupted = []
    previous = signal.getsignal(signal.SIGINT)
    previous_term = signal.getsignal(signal.SIGTERM)

    def on_signal(signum, frame):
        interrupted.append(signal.Signals(signum).name)

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    wall0 = time.monotonic()
    code, failed, reason = EXIT_OK, None, ''
    try:
        for node in nodes:
            children[node.label] = _Child(
                node.label, node.module, params_file, node_env, log, progress
            )
        clock = children['clock']
        dead_since = None
        while True:
            time.sleep(0.05)
            if interrupted:
                code, failed = EXIT_INTERRUPTED, None
                reason = (
                    f'interrupted ({interrupted[0]}) at sim time t = {progress.t_ns * 1e-9:.9g} s'
                )
                break
            clock_code = clock.exited()
            if clock_code is not None:
                clock.reader.join(1.0)
                if clock_code == 0 and progress.done is not None:
                    break
                code = EXIT_WATCHDOG if clock_code == EXIT_WATCHDOG else EXIT_NODE_FAILED
                failed = 'clock'
                reason = progress.failure or f'clock exited with code {clock_code}: ' + (
                    clock.last_error()
                )
                if progress.failure:
                    failed = _silent_label(progress.failure, nodes) or 'clock'
                break
            for label, child in children.items():
                child_code = child.exited()
                if label == 'clock' or child_code is None:
                    continue
                child.reader.join(1.0)
                failed = failed or label
                reason = reason or (
                    f'{label} ({child.proc.args[2]}) exited with code {child_code}: '
                    f'{child.last_error()}'
                )
                dead_since = dead_since or time.monotonic()
            # Before tick 0 nobody is waiting for the watchdog; after, let the clock name the
            # silent participant and its sim time (the better message) before giving up.
            if dead_since is not None and (
                not progress.started or time.monotonic() - dead_since > timeout + 3.0
            ):
                code = EXIT_NODE_FAILED
                break
            if not progress.started and time.monotonic() - wall0 > STARTUP_TIMEOUT:
                code, failed = EXIT_NODE_FAILED, 'clock'
                reason = f'the graph did not become ready within {STARTUP_TIMEOUT:g} s'
                break
    finally:
        _stop_all(children)
        signal.signal(signal.SIGINT, previous)
        signal.signal(signal.SIGTERM, previous_term)
    wall = time.monotonic() - wall0
    done = progress.done or {}
    finalised = out if out is not None and out.exists() else None
    if out is not None and finalised is None and code == EXIT_OK:
        code, failed, reason = EXIT_NODE_FAILED, 'recorder', f'{out} was not finalised'
    return RunSummary(
        exit_code=code,
        mode=config.mode,
        out=finalised,
        ticks=int(done.get('ticks', progress.tick)),
        sim_time=int(done.get('t_ns', progress.t_ns)) * 1e-9,
        wall_s=wall,
        ticks_per_s=float(done.get('ticks_per_s', 0.0)),
        failed=failed,
        reason=reason,
        logs={label: list(child.lines) for label, child in children.items()},
    )


def _silent_label(failure: str, nodes: list[NodeSpec]) -> str | None:
    """Map the clock's "participant 'energy' ..." to the launcher label ('controller')."""
    for node in nodes:
        if f"'{node.name}'" in failure:
            return node.label
    return 'recorder' if "'recorder'" in failure else None


def _stop_all(children: dict[str, _Child]) -> None:
    """Clock first (no more ticks), then everyone with SIGINT; recorder last to be killed."""
    if 'clock' in children:
        children['clock'].stop(signal.SIGINT)
        children['clock'].wait_or_kill(STOP_GRACE)
    for child in children.values():
        child.stop(signal.SIGINT)
    for label, child in children.items():
        child.wait_or_kill(RECORDER_GRACE if label == 'recorder' else STOP_GRACE)
        child.reader.join(2.0)


def _run_single_process(specs, params_file, config, out, duration, log) -> RunSummary:
    """The same node classes on one executor in this process."""
    import importlib

    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from ucm_nodes.executors import make_executor

    rclpy.init(
        args=['--ros-args', '--params-file', str(params_file)],
        signal_handler_options=SignalHandlerOptions.NO,
    )
    interrupted = []
    previous = signal.signal(signal.SIGINT, lambda s, f: interrupted.append('SIGINT'))
    nodes: dict[str, Any] = {}
    wall0 = time.monotonic()
    code, failed, reason = EXIT_OK, None, ''
    executor = make_executor()
    try:
        for spec in specs:
            module, factory, args = spec.factory
            try:
                nodes[spec.label] = getattr(importlib.import_module(module), factory)(*args)
            except ValueError as exc:
                code, failed, reason = EXIT_NODE_FAILED, spec.label, f'{spec.label}: {exc}'
                break
            executor.add_node(nodes[spec.label])
        clock = nodes.get('clock')
        if clock is not None:
            progress = _Progress(log, duration, config.show_progress)

            def report(line: str) -> None:
                if not progress('clock', line):
                    print(f'[clock] {line}', file=log, flush=True)

            clock.report = report
        while code == EXIT_OK and clock.exit_code is None and not interrupted:
            executor.spin_once(timeout_sec=0.1)
        if interrupted:
            code, reason = EXIT_INTERRUPTED, 'interrupted (SIGINT)'
        elif clock is not None and clock.exit_code not in (None, 0):
            code, reason = EXIT_WATCHDOG, clock.failure
            failed = _silent_label(clock.failure, specs) or 'clock'
        recorder = nodes.get('recorder')
        if recorder is not None:
            from ucm_bringup.record import spin_until_stopped

            recorder.request_stop('run finished' if code == EXIT_OK else 'run failed')
            spin_until_stopped(recorder, executor)
            recorder.finish()
    finally:
        signal.signal(signal.SIGINT, previous)
        executor.shutdown()
        for node in nodes.values():
            node.destroy_node()
        rclpy.try_shutdown()
    wall = time.monotonic() - wall0
    clock = nodes.get('clock')
    ticks = clock.tick if clock is not None else 0
    period_ns = clock.period_ns if clock is not None else 0
    return RunSummary(
        exit_code=code,
        mode=config.mode,
        out=out if out is not None and out.exists() else None,
        ticks=max(ticks, 0),
        sim_time=max(ticks, 0) * period_ns * 1e-9,
        wall_s=wall,
        ticks_per_s=getattr(clock, 'ticks_per_s', 0.0),
        failed=failed,
        reason=reason,
    )


def main(argv: list[str] | None = None) -> int:
    """``python -m ucm_bringup.launch SCENARIO [--mode M] [--out F] ...``: run_graph from a
    shell (the user's door is ``scripts/ucm run``; this entry serves tests and debugging)."""
    import argparse

    from ucm_dynamics import scenarios

    parser = argparse.ArgumentParser(prog='python -m ucm_bringup.launch')
    parser.add_argument('scenario')
    parser.add_argument('--mode', default='lockstep', choices=MODES)
    parser.add_argument('--out', default='run.mcap')
    parser.add_argument('--duration', type=float)
    parser.add_argument('--control-period', type=float)
    parser.add_argument('--single-process', action='store_true')
    parser.add_argument('--timeout', type=float, default=5.0, help='watchdog [s]')
    parser.add_argument('--real-time-factor', type=float, default=1.0)
    parser.add_argument('--set', action='append', default=[], metavar='KEY=VALUE')
    args = parser.parse_args(argv)
    try:
        scenario = scenarios.load(args.scenario, args.set)
        summary = run_graph(
            scenario,
            mode=args.mode,
            out=args.out,
            duration=args.duration,
            control_period=args.control_period,
            single_process=args.single_process,
            participant_timeout=args.timeout,
            real_time_factor=args.real_time_factor,
        )
    except ValueError as exc:
        print(f'ucm run: {exc}', file=sys.stderr)
        return 2
    status = 'ok' if summary.ok else f'FAILED ({summary.failed}): {summary.reason}'
    print(
        f'ucm run: {status}; {summary.ticks} ticks, t = {summary.sim_time:.9g} s, '
        f'{summary.ticks_per_s:.0f} ticks/s, wall {summary.wall_s:.1f} s, out {summary.out}',
        file=sys.stderr,
    )
    return summary.exit_code


if __name__ == '__main__':
    sys.exit(main())

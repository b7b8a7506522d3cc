"""Run a scenario as a ROS 2 graph: sim clock, plant, controller, recorder.

`run_graph` is what ``scripts/ucm run SCENARIO --mode lockstep|realtime`` calls. It writes
one params file (every node reads its own section), then either

- starts each node as its own ``python -m`` process (the venv's python; localhost discovery
  unless ``discovery='subnet'``; ``-r __ns:=NS`` with a ``namespace``),
  prefixes their output (``[plant] ...``), shows progress (sim time, ticks/s) on stderr, and
  stops them cleanly, or
- with ``single_process=True`` builds the same node classes on one executor in this process.

Isolation (docs/reliability.md): a run takes a ROS domain of its own, `lease_domain` (the
caller's ``ROS_DOMAIN_ID`` if set, refused while another ucm run uses it; else a free id in
1..101, locked for the run as the test suite locks its own), and a fresh run id that every
node writes into and requires of the JointStates it acts on (docs/messages.md, "Run id").

Output (`ucm_bringup.output_path`): the run holds ``out`` for its whole length (a second
run onto it is refused before any node starts); the recorder writes ``<stem>.<run id>.mcap``
next to ``out``; that file replaces ``out`` only if it holds at least one state, so a run
that fails before it records leaves an existing ``out`` as it was, and only if the run ended
as asked: an earlier ``out`` is kept and a failed or interrupted run's recording goes
beside it (`RunSummary.aside`). A recorder that dies leaves ``<...>.mcap.part``, named in
the summary (`RunSummary.partial`; ``ucm recover`` reads it).

A foreign controller (``controller='external'``, `external_controller`): the run starts
clock, plant and recorder only, prints how to attach (`attach_text`) and waits for a node
of the user's to answer each state; none within ``participant_timeout`` of the graph being
ready ends the run with one line naming the topics (`_unanswered`).

Failures propagate: a node that exits on its own, a watchdog verdict of the clock, a clock
that printed nothing for the watchdog's timeout once started (stopped: the launcher is the
clock's watchdog), a graph that never becomes ready (naming the nodes that were not), or
Ctrl-C end the run with a non-zero `RunSummary.exit_code` (1 node failed, 3 watchdog, 130
interrupted) and a one-line `RunSummary.reason` that names the node; the recorder is
always stopped with SIGINT first, so the MCAP is finalised with everything received up to
that point.
"""

from __future__ import annotations

from collections import deque
import contextlib
from dataclasses import dataclass, field, replace
import functools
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

from ucm_bringup import frames, output_path
from ucm_msgs_py import topics
from ucm_nodes import dds

EXIT_OK = 0
EXIT_NODE_FAILED = 1
EXIT_WATCHDOG = 3
EXIT_INTERRUPTED = 130
MODES = ('lockstep', 'realtime')

#: the Fast DDS discovery profile of every node (`ucm_nodes.dds` says why)
DDS_PROFILE = dds.DDS_PROFILE

# Time allowed for the graph to become ready (processes start, import, discover) [s].
STARTUP_TIMEOUT = 60.0
# Grace per child on stop (SIGINT, then SIGTERM, then SIGKILL) [s]; the recorder gets more
# because it drains and finalises the MCAP.
STOP_GRACE = 5.0
RECORDER_GRACE = 20.0
# The recorder's niceness (docs/ros_graph.md "Cost per tick", with the measurements): it is
# off the lockstep loop's critical path (state -> controller -> control -> plant) but takes
# a large share of the CPU of a tick; at a lower priority it runs in the loop's idle gaps
# and takes several messages per wake-up, while the recorder window still bounds how far it
# trails. ``UCM_RECORDER_NICE=0`` turns it off (for
# comparison; under heavy load from other jobs a starved recorder blocks the window).
RECORDER_NICE = 10
# The launcher's loop looks at its children every LOOP_PERIOD [s]; a pass STALL [s] later
# than that means the launcher itself did not run (Ctrl-Z, starved): the clock's silence
# does not count that time (its lines waited in the pipe).
LOOP_PERIOD = 0.05
STALL = 0.25


def recorder_nice() -> int:
    """`RECORDER_NICE`, or ``UCM_RECORDER_NICE`` when set (an integer in 0..19)."""
    text = os.environ.get('UCM_RECORDER_NICE', '').strip()
    if not text:
        return RECORDER_NICE
    if not (text.isdigit() and int(text) <= 19):
        raise ValueError(f'`UCM_RECORDER_NICE` must be an integer in 0..19, got {text!r}')
    return int(text)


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
    #: wall seconds from the launch to every node built (``ucm_node ready``), to tick 0's
    #: publication (then also discovery and matching: the clock's start checks), and from
    #: there to tick 0 complete (``start_s`` of the clock's ``ucm_clock done`` line); None
    #: where the run did not get there
    ready_s: float | None = None
    first_tick_s: float | None = None
    start_s: float | None = None
    failed: str | None = None
    reason: str = ''
    logs: dict[str, list[str]] = field(default_factory=dict)
    #: the run's id (header.frame_id of its JointStates) and ROS domain
    run_id: str = ''
    domain_id: int | None = None
    #: the unfinalised recording a dead recorder left (``ucm recover`` reads it)
    partial: Path | None = None
    #: the recording of a run that did not end as asked, kept beside the earlier file at
    #: ``out`` (`ucm_bringup.output_path.aside_path`); ``out`` is then as it was
    aside: Path | None = None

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
    (``--single-process``). Topic names are absolute (namespace included); the params file
    gives each node its names relative to its `namespace` (`ucm_msgs_py.topics.relative`).
    ``role`` is ``plant``, ``controller``, ``clock`` or ``recorder`` (default: the label;
    labels are unique, e.g. ``robot1/plant`` in a shared graph); ``scenario`` the one a
    plant or controller runs. An ``external`` node is one the run does not start (a
    foreign controller, `EXTERNAL`): it counts in the barrier, the subscriber counts and
    the recorder's topics like the node it stands for.
    """

    label: str
    name: str
    module: str
    factory: tuple[str, str, tuple]
    publishes: tuple[str, ...] = ()
    subscribes: tuple[str, ...] = ()
    namespace: str = ''
    role: str = ''
    scenario: Any = field(default=None, compare=False, repr=False)
    external: bool = False

    @property
    def kind(self) -> str:
        return self.role or self.label

    @property
    def key(self) -> str:
        """The node's section in the params file: its fully qualified name when namespaced."""
        return f'{self.namespace}/{self.name}' if self.namespace else self.name

    @property
    def member(self) -> str:
        """The node's name in the clock's barrier lists and its verdicts."""
        return self.key.lstrip('/')


CLOCK_NODE = 'sim_clock'
RECORDER_NODE = 'ucm_recorder'
#: lockstep: ticks the loop may run ahead of what the recorder confirmed (the clock's
#: ``recorder_window``); also what a foreign controller may publish before the recorder
#: matched its writer, so its transient-local history must hold one more
RECORDER_WINDOW = 50
#: ``controller`` choices: ucm's own controller node, or a foreign one the run waits for
CONTROLLERS = ('ucm', 'external')
#: the barrier name of a foreign controller (`NodeSpec.external`)
EXTERNAL = 'external_controller'


def graph_nodes(
    scenario, record: bool, namespace: str = '', controller: str = 'ucm'
) -> list[NodeSpec]:
    """The nodes of a run of `scenario`, in start order: recorder, plant, controller, clock;
    every node in `namespace` (``''``: the root namespace). ``controller='external'``: the
    controller is a foreign node the run does not start (`external_controller`)."""
    ns = topics.normalise_namespace(namespace)
    return _assemble(_member_nodes(scenario, ns, '', controller == 'external'), record, ns)


def external_controller(scenario, ns: str, label: str) -> NodeSpec:
    """The foreign controller of `scenario`'s plant: it reads ``/<plant>/state`` and answers
    each with ``/<plant>/control`` (and, if it likes, ``/<plant>/wrench``); ValueError if
    the scenario actuates nothing (no control it could send)."""
    plant = scenario.plant
    if not scenario.actuated_names:
        raise ValueError(
            '`controller` external needs actuated coordinates, and scenario '
            f'{scenario.name!r} actuates none (set its control section)'
        )
    return NodeSpec(
        label,
        EXTERNAL,
        '',
        ('', '', ()),
        publishes=(topics.control_topic(plant, ns), topics.wrench_topic(plant, ns)),
        subscribes=(topics.state_topic(plant, ns),),
        namespace=ns,
        role='controller',
        scenario=scenario,
        external=True,
    )


def shared_graph_nodes(members, record: bool, namespace: str = '') -> list[NodeSpec]:
    """One graph of several plants: ``members`` is ``[(namespace, scenario), ...]`` (distinct
    namespaces); each plant and its controller run in their namespace, one sim clock (``/clock``
    is global: one sim time per graph) and one recorder in `namespace` serve them all."""
    nodes, seen = [], set()
    for member_ns, scenario in members:
        ns = topics.normalise_namespace(member_ns)
        if ns in seen:
            raise ValueError(f'`members` namespaces must be distinct, got {ns!r} twice')
        seen.add(ns)
        nodes += _member_nodes(scenario, ns, ns.strip('/') + '/' if ns else '')
    return _assemble(nodes, record, topics.normalise_namespace(namespace))


def _member_nodes(scenario, ns: str, prefix: str, external: bool = False) -> list[NodeSpec]:
    """Plant and (if any) controller of `scenario` in namespace `ns`; `external`: the
    controller is a foreign node (`external_controller`)."""
    plant = scenario.plant
    state, control = topics.state_topic(plant, ns), topics.control_topic(plant, ns)
    controller = None if external else scenario.controller
    # live parameter changes: each node's own; the plant's views follow the controller's
    law_changes = (topics.parameter_changes_topic(controller.node, ns),) if controller else ()
    plant_node = NodeSpec(
        f'{prefix}plant',
        plant,
        scenario.spec.node_module,
        ('ucm_plants.plant_node', 'PlantNode', (plant,)),
        publishes=(
            state,
            topics.energy_topic(plant, ns),
            *_markers(scenario, ns),
            topics.parameter_changes_topic(plant, ns),
        ),
        subscribes=(topics.CLOCK, *([control] if controller or external else []), *law_changes),
        namespace=ns,
        role='plant',
        scenario=scenario,
    )
    nodes = [plant_node]
    if external:
        nodes.append(external_controller(scenario, ns, f'{prefix}controller'))
    elif controller is not None:
        law = scenario.data['control']['law']
        diagnostics = tuple(
            topics.diagnostic_topic(controller.node, d, ns) for d in controller.diagnostics
        )
        nodes.append(
            NodeSpec(
                f'{prefix}controller',
                controller.node,
                controller.module,
                ('ucm_controllers.controller_node', 'ControllerNode', (plant, law)),
                publishes=(control, topics.wrench_topic(plant, ns), *diagnostics, *law_changes),
                subscribes=(state,),
                namespace=ns,
                role='controller',
                scenario=scenario,
            )
        )
    return nodes


def _assemble(nodes: list[NodeSpec], record: bool, ns: str) -> list[NodeSpec]:
    """`nodes` (plants, controllers) with the clock and, if `record`, the recorder."""
    barrier = tuple(n.publishes[0] for n in nodes)  # each participant's tick report
    nodes = [
        *nodes,
        NodeSpec(
            'clock',
            CLOCK_NODE,
            'ucm_plants.sim_clock',
            ('ucm_plants.sim_clock', 'SimClock', ()),
            publishes=(topics.CLOCK,),
            subscribes=barrier,
            namespace=ns,
        ),
    ]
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
                namespace=ns,
            ),
        )
    return nodes


def _markers(scenario, ns: str = '') -> tuple[str, ...]:
    """The plant's markers topic, if it draws itself and the rate is not 0."""
    shown = scenario.spec.outputs.markers is not None and scenario.data['run']['marker_rate'] > 0
    return (topics.markers_topic(scenario.plant, ns),) if shown else ()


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
    run_id : str, optional
        The run id (default: a fresh one, `ucm_bringup.run_metadata.new_run_id`).
    startup_timeout : float
        Wall time [s] the graph may take to become ready (tick 0 published).
    namespace : str
        ROS namespace of every node (``robot1`` or ``/robot1``; ``''``: the root): each
        node is started with ``-r __ns:=/robot1`` and its topics and services move with it,
        but ``/clock`` (docs/ros_graph.md, "Namespaces").
    start_paused : bool
        The clock waits for ``clock_ctl resume`` (or ``step``, ``until T``) before tick 0:
        attach a viewer, a controller or a test to the run before anything moves.
    controller : {'ucm', 'external'}
        ``external``: no ucm controller runs; a foreign node on the run's domain and
        namespace answers each ``/<plant>/state`` with a ``/<plant>/control`` of the same
        stamp and the run's id, and the clock waits for it as for ucm's own (lockstep only;
        docs/ros_graph.md, "Your own controller"). The run prints how to attach and fails
        with one line naming the topic when no controller answers within
        ``participant_timeout`` of the graph being ready.
    discovery : {'localhost', 'subnet'}
        ``ROS_AUTOMATIC_DISCOVERY_RANGE`` of every node: ``localhost`` (default) finds only
        this host's participants, ``subnet`` those on the attached networks as well
        (docs/ros_graph.md, "Across machines").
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
    run_id: str | None = None
    startup_timeout: float = STARTUP_TIMEOUT
    namespace: str = ''
    discovery: str = 'localhost'
    start_paused: bool = False
    controller: str = 'ucm'


#: ``--discovery`` choice -> ROS_AUTOMATIC_DISCOVERY_RANGE
DISCOVERY_RANGES = {'localhost': 'LOCALHOST', 'subnet': 'SUBNET'}


def graph_parameters(
    scenario,
    nodes: list[NodeSpec],
    config: RunConfig,
    *,
    duration: float,
    control_period: float,
    out: Path | None,
    recorder_window: int = RECORDER_WINDOW,
    run_id: str = '',
) -> dict[str, dict]:
    """Params-file section (`NodeSpec.key`) -> parameters of one run.

    Every node gets the run's `run_id` (docs/messages.md, "Run id"); plant, controller and
    clock a ``history_depth`` bounded by what can be in flight (`history_depth`), the
    recorder the same depth (it records it as the offered depth). Topic names are written
    relative to each node's namespace (``/clock`` stays absolute), so the file also serves
    the nodes moved with ``-r __ns:=...``. A plant or controller runs its `NodeSpec.scenario`
    (default `scenario`).
    """
    if config.mode not in MODES:
        raise ValueError(f'`mode` must be one of {MODES}, got {config.mode!r}')
    wait = subscriber_counts(nodes)
    kinds = {n.kind for n in nodes}
    # Lockstep: the recorder writes /clock from the state's stamps (the ticks the states
    # carry); realtime: ticks and states differ, so it reads /clock, one reader more.
    clock_read = 'recorder' in kinds and config.mode != 'lockstep'
    if clock_read:
        wait[topics.CLOCK] = wait.get(topics.CLOCK, 0) + 1
    plants = [n for n in nodes if n.kind == 'plant']
    window = int(recorder_window) if 'recorder' in kinds and config.mode == 'lockstep' else 0
    if window > 0:
        # the clock reads the states and controls' stamps from the recorder's per-topic
        # report, not the messages (`ucm_plants.sim_clock`, docs/ros_graph.md "Cost per tick")
        for n in nodes:
            if n.kind in ('plant', 'controller'):
                wait[n.publishes[0]] -= 1
    members = [n.scenario or scenario for n in plants] or [scenario]
    depth = min(history_depth(sc, config.mode, window) for sc in members)
    params: dict[str, dict] = {}
    for node in nodes:
        if node.external:
            continue  # not started by the run: it has no parameters

        def rel(topic: str, node: NodeSpec = node) -> str:
            return topics.relative(topic, node.namespace)

        if node.kind == 'clock':
            params[node.key] = {
                'mode': config.mode,
                'period': float(control_period),
                'duration': float(duration),
                'participants': [f'{n.member}={rel(n.publishes[0])}' for n in plants],
                'followers': [
                    f'{n.member}={rel(n.publishes[0])}' for n in nodes if n.kind == 'controller'
                ]
                or [''],
                'wait_subscribers': [f'{rel(t)}={c}' for t, c in wait.items() if c > 0],
                'real_time_factor': float(config.real_time_factor),
                'participant_timeout': float(config.participant_timeout),
                'start_paused': bool(config.start_paused),
                'recorder_window': window,
                'run_id': run_id,
                'history_depth': depth,
            }
            continue
        own: dict[str, Any] = {'use_sim_time': False, 'run_id': run_id}
        if node.kind == 'recorder':
            own.update(
                output=str(out),
                topics=[topics.CLOCK, *map(rel, node.subscribes)],
                clock_from='' if clock_read else rel(plants[0].publishes[0]),
                history_depth=depth,
                # a foreign control reaches the recorder however late the two match (the
                # optional wrench is read as any other topic: volatile matches every writer)
                durable_topics=[rel(n.publishes[0]) for n in nodes if n.external] or [''],
                # the plants' scenarios: the recorder writes their frames from each state
                tf_from=frames.tf_from_param(
                    [(rel(n.publishes[0]), n.scenario or scenario) for n in plants], run_id
                ),
            )
            if config.record_period is not None:
                # markers come at their own visual rate and carry no top-level stamp; every
                # parameter change is kept
                own['record_periods'] = [
                    f'{rel(t)}:{config.record_period!r}'
                    for t in node.subscribes
                    if topics.type_for_topic(t) != topics.MARKERS_TYPE
                    and not t.endswith('/parameter_changes')
                ]
        else:
            sc = node.scenario or scenario
            flat = sc.to_ros_params()
            flat['run.duration'] = float(duration)
            flat['run.control_period'] = float(control_period)
            own['wait_matched'] = [f'{rel(t)}={wait[t]}' for t in node.publishes if wait[t] > 0]
            own['history_depth'] = depth
            if node.kind == 'plant':
                controlled = any(
                    n.kind == 'controller' and n.namespace == node.namespace for n in nodes
                )
                own.update(mode=config.mode, controlled=controlled)
            own.update(_nest(flat))
        params[node.key] = own
    for name, values in (config.node_overrides or {}).items():
        keys = [n.key for n in nodes if name in (n.key, n.name)]
        if not keys:
            raise ValueError(f'`node_overrides` names a node not in this run: {name!r}')
        for key in keys:
            params[key].update(_nest(values))
    return params


#: memory a writer's history may hold [bytes] (docs/reliability.md, "Memory")
HISTORY_BUDGET = 64 * 1024 * 1024


def state_message_bytes(scenario) -> int:
    """Serialized size of one ``/<plant>/state`` [bytes]: names, three float64 arrays."""
    names = sum(len(name) + 5 for name in scenario.coordinate_names)
    return 64 + names + 3 * (4 + 8 * scenario.q0.size)


def history_depth(scenario, mode: str, recorder_window: int) -> int:
    """Samples each reliable writer of a run keeps (``history_depth`` of the nodes).

    Every reliable writer holds its last ``depth`` samples (transient-local ones whatever was
    acknowledged), so memory is depth x message size (measured: docs/messages.md, "Depth in
    a run"). Lockstep with a recorder needs only what the flow-control window lets be in
    flight (at most ``recorder_window`` + 1 ticks unconfirmed by the recorder): 4 windows,
    >= 64.
    Realtime has no flow control: as deep as `HISTORY_BUDGET` allows, in [64, 10000].
    """
    from ucm_msgs_py.qos import LOSSLESS_DEPTH

    fits = max(1, HISTORY_BUDGET // state_message_bytes(scenario))
    if mode == 'lockstep':
        wanted = max(64, 4 * recorder_window)
        return max(min(wanted, fits), 2 * recorder_window + 2)
    return max(64, min(LOSSLESS_DEPTH, fits))


def write_params_file(params: dict[str, dict], path: Path) -> Path:
    """Write node name -> parameters as a ROS 2 params file (``ros__parameters``)."""
    doc = {name: {'ros__parameters': values} for name, values in params.items()}
    # rcl's parser refuses YAML aliases, so shared lists are written out in full.
    dumper = type('NoAliasDumper', (yaml.SafeDumper,), {'ignore_aliases': lambda *a: True})
    path.write_text(
        yaml.dump(doc, Dumper=dumper, sort_keys=False, default_flow_style=None, width=99)
    )
    return path


def node_params_paths(scenario, directory: str | os.PathLike) -> list[Path]:
    """The files `write_node_params` writes into `directory`: one per node, then the
    run's metadata."""
    nodes = graph_nodes(scenario, record=True)
    return [_node_params_file(directory, node) for node in nodes] + [
        Path(directory) / 'metadata.yaml'
    ]


def _node_params_file(directory: str | os.PathLike, node: NodeSpec) -> Path:
    return Path(directory) / f'{node.name}.yaml'


def write_node_params(
    scenario, directory: str | os.PathLike, mode: str = 'lockstep', command: str = ''
) -> list[tuple[NodeSpec, Path]]:
    """One ROS params file per node of a run of `scenario`, to start the nodes by hand.

    Writes ``<directory>/<node name>.yaml`` (``/**/<name>: ros__parameters: {...}``: the
    section applies in any namespace, so ``-r __ns:=/robot1`` moves the node with its
    parameters) for recorder, plant, controller (if any) and clock, the same parameters
    `run_graph` gives them (run id ``''``: nodes started by hand talk to each other; the
    recorder writes ``run.mcap`` in the working directory, with the run's metadata from
    ``<directory>/metadata.yaml``). Returns ``[(node, file)]`` in start order; each node
    runs as `node_command` ``(node.module, file)``.
    """
    from ucm_bringup.run_metadata import run_metadata

    directory = Path(directory)
    duration = float(scenario.duration)
    period = float(scenario.control_period or scenario.record_period)
    _check_run_args(mode, duration, period)
    nodes = graph_nodes(scenario, record=True)
    config = RunConfig(mode=mode)
    params = graph_parameters(
        scenario, nodes, config, duration=duration, control_period=period, out=Path('run.mcap')
    )
    directory.mkdir(parents=True, exist_ok=True)
    meta = directory / 'metadata.yaml'
    meta.write_text(
        yaml.safe_dump(run_metadata(scenario, mode, period, command, ''), sort_keys=False)
    )
    out = []
    for node in nodes:
        values = params[node.key]
        if node.kind == 'recorder':
            values['metadata_file'] = str(meta.resolve())
        path = write_params_file({f'/**/{node.name}': values}, _node_params_file(directory, node))
        out.append((node, path))
    return out


def node_env(env: dict[str, str] | None, discovery: str = 'localhost') -> dict[str, str]:
    """The environment of a node process: `env` (default ``os.environ``) with the discovery
    range of `discovery` (`DISCOVERY_RANGES`), the ucm Fast DDS profile unless one is set,
    unbuffered output."""
    if discovery not in DISCOVERY_RANGES:
        raise ValueError(
            f'`discovery` must be one of {tuple(DISCOVERY_RANGES)}, got {discovery!r}'
        )
    out = dict(os.environ if env is None else env)
    out['ROS_AUTOMATIC_DISCOVERY_RANGE'] = DISCOVERY_RANGES[discovery]
    dds.use_ucm_dds_profile(out)
    out.setdefault('AMENT_PREFIX_PATH', sys.prefix)
    out['PYTHONUNBUFFERED'] = '1'
    return out


def _recorder_child(nice: int) -> None:
    """In the recorder child: `_die_with_parent` and `nice` (`recorder_nice`)."""
    _die_with_parent()
    with contextlib.suppress(OSError):
        os.nice(nice)


def _die_with_parent() -> None:
    """In the child: get SIGTERM if the launcher dies (no orphaned nodes)."""
    try:
        import ctypes

        ctypes.CDLL('libc.so.6', use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except OSError:
        pass


def node_command(module: str, params_file: str | os.PathLike, namespace: str = '') -> list[str]:
    """``python -m MODULE --ros-args [-r __ns:=NS] --params-file F``: one node by hand."""
    ns = topics.normalise_namespace(namespace)
    remap = ['-r', f'__ns:={ns}'] if ns else []
    return [sys.executable, '-m', module, '--ros-args', *remap, '--params-file', str(params_file)]


class _Child:
    """One node process: its output is prefixed and kept (last lines) for the summary."""

    def __init__(
        self, label: str, module: str, params_file: Path, env, log: TextIO, sink, ns: str = ''
    ):
        self.label = label
        self.module = module
        self.lines: deque[str] = deque(maxlen=40)
        self.log = log
        self.sink = sink
        cmd = node_command(module, params_file, ns)
        self.proc = subprocess.Popen(
            cmd,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env=env,
            text=True,
            bufsize=1,
            process_group=0,  # Ctrl-C reaches the launcher only; it stops children in order
            preexec_fn=(
                functools.partial(_recorder_child, recorder_nice())
                if label == 'recorder'
                else _die_with_parent
            ),
        )
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self) -> None:
        for raw in self.proc.stdout:
            line = raw.rstrip('\n')
            if not self.sink(self.label, line):
                self.lines.append(line)
                print(f'[{self.label}] {line}', file=self.log, flush=True)

    def exited(self) -> int | None:
        return self.proc.poll()

    def last_error(self) -> str:
        for line in reversed(self.lines):
            if line.strip():
                return line.strip()
        return ''

    def stop(self, sig: int = signal.SIGINT) -> None:
        """Send `sig`, then SIGCONT: a stopped child (SIGSTOP, Ctrl-Z) acts on it only once
        continued."""
        if self.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                self.proc.send_signal(sig)
                self.proc.send_signal(signal.SIGCONT)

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


#: what a node prints once it is built (`ucm_nodes.main.run_node`, the recorder's main)
READY_LINE = 'ucm_node ready'


class _Progress:
    """Parses the children's status lines: ready; the clock's start, progress, done, failure
    and what it waits for before tick 0. Shows the clock's progress as the run's one
    progress display (`ucm_bringup.progress.RunProgress`, opened at the clock's start);
    `stream` is `log` for the children's lines, above the bar while it shows."""

    def __init__(self, log: TextIO, last_tick_time: float, show: bool):
        self.log = log
        self.show = show
        self.total = last_tick_time
        self.started = False
        self.started_at: float | None = None  # monotonic time of the clock's tick 0
        self.ready_at: float | None = None
        self.done: dict[str, str] | None = None
        self.failure = ''
        self.waiting = ''
        self.ready: set[str] = set()
        self.clock_heard: float | None = None  # the clock's last line, once it started
        self.tick = 0
        self.t_ns = 0
        self.display = None
        self.stream = _LogStream(self)

    def __call__(self, label: str, line: str) -> bool:
        if label == 'clock' and self.started:
            self.clock_heard = time.monotonic()
        if line.startswith(READY_LINE):
            self.ready.add(label)
            self.ready_at = time.monotonic()  # the last node built
            return True
        if label != 'clock':
            return False
        if line.startswith('ucm_clock waiting for'):
            self.waiting = line.split('waiting for', 1)[1].strip()
            return True
        if line.startswith('ucm_clock nothing missing'):
            self.waiting = ''
            return True
        if line.startswith('ucm_clock started'):
            self.started = True
            self.started_at = self.clock_heard = time.monotonic()
            if self.show:
                from ucm_bringup.progress import RunProgress

                fields = dict(item.split('=', 1) for item in line.split()[2:] if '=' in item)
                period_ns = int(fields.get('period_ns', 0)) or None
                ticks = round(self.total * 1e9 / period_ns) if period_ns else None
                self.display = RunProgress(self.total, total_ticks=ticks, stream=self.log)
            return not self.show
        if line.startswith('ucm_clock progress') or line.startswith('ucm_clock done'):
            fields = dict(item.split('=', 1) for item in line.split()[2:] if '=' in item)
            self.tick = int(fields.get('tick', fields.get('ticks', self.tick)))
            self.t_ns = int(fields.get('t_ns', self.t_ns))
            if self.display is not None:
                self.display.update(self.t_ns * 1e-9, tick=self.tick)
            if line.startswith('ucm_clock done'):
                self.done = fields
                self.close()
            return True
        if line.startswith('ucm_clock: FAILED'):
            self.failure = line.split('FAILED', 1)[1].strip()
        return False

    def discount_stall(self, last: float) -> float:
        """The launcher's loop passed now, after `last`: a pass `STALL` late (the launcher
        was stopped) moves the clock's last line on by that time. Returns now."""
        now = time.monotonic()
        absent = now - last - LOOP_PERIOD
        if absent > STALL and self.clock_heard is not None:
            self.clock_heard = min(now, self.clock_heard + absent)
        return now

    def clock_silence(self) -> float:
        """Seconds since the clock's last line once it started (0 before): it prints progress
        at least every quarter of the watchdog's timeout, paused too."""
        if self.clock_heard is None or self.done is not None:
            return 0.0
        return time.monotonic() - self.clock_heard

    def close(self) -> None:
        """End the progress display (idempotent): what follows starts on a line of its own."""
        if self.display is not None:
            self.display.close()


class _LogStream:
    """`log` while the progress bar shows: lines go above it (`RunProgress.stream`)."""

    def __init__(self, progress: _Progress):
        self.progress = progress

    def _target(self):
        display = self.progress.display
        return self.progress.log if display is None or display.closed else display.stream

    def write(self, text: str) -> int:
        return self._target().write(text)

    def flush(self) -> None:
        self._target().flush()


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


# -- the run's ROS domain -------------------------------------------------------------------
#: ROS_DOMAIN_IDs that work with the default RTPS ports on Linux
DOMAIN_IDS = range(0, 102)
#: shared with tests/conftest.py: ``<id>.lock`` reserves a domain (a test session or a run
#: that chose it); ``<id>.run.lock`` is held by the ucm run using it, whoever chose it
LOCK_DIR = Path(os.environ.get('TMPDIR', '/tmp')) / 'ucm_ros_domains'


@dataclass
class DomainLease:
    """A ROS domain held for one run (`lease_domain`); `release` (or ``with``) frees it."""

    domain_id: int
    chosen: bool  # True: a free id picked by ucm; False: the caller's ROS_DOMAIN_ID
    handles: list = field(default_factory=list)

    def release(self) -> None:
        for handle in self.handles:
            handle.close()
        self.handles.clear()

    def __enter__(self) -> DomainLease:
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def _flock(name: str, note: str | None):
    """``(handle, '')`` if the lock file `name` was free (now held), else ``(None, holder)``."""
    return output_path.try_lock(LOCK_DIR / name, note)


def lease_domain(env: dict[str, str] | None = None, note: str = '') -> DomainLease:
    """Hold a ROS domain for one run.

    With ``ROS_DOMAIN_ID`` in `env` (default ``os.environ``) that domain, unless another ucm
    run holds it (two runs on one domain would see each other's messages); else the first
    free id in 1..101 (0 is every ROS user's default), free meaning neither reserved (by a
    test session, tests/conftest.py, or another run) nor in use by a ucm run.

    Raises
    ------
    ValueError
        One line: a malformed ``ROS_DOMAIN_ID``, a domain in use, no free domain.
    """
    env = os.environ if env is None else env
    given = env.get('ROS_DOMAIN_ID', '').strip()
    if given:
        if not given.isdigit() or int(given) not in DOMAIN_IDS:
            raise ValueError(f'`ROS_DOMAIN_ID` must be an integer in 0..101, got {given!r}')
        domain = int(given)
        handle, holder = _flock(f'{domain}.run.lock', note)
        if handle is None:
            raise ValueError(
                f'`ROS_DOMAIN_ID`={domain} is in use by another ucm run ({holder or "?"}): '
                'two runs on one domain would mix their messages; unset ROS_DOMAIN_ID to get '
                'a free domain, or wait for that run to end'
            )
        return DomainLease(domain, False, [handle])
    return _free_domain(note, run=True)


def reserve_domain(note: str = '') -> DomainLease:
    """Reserve a free ROS domain (as a test session does) without running on it: a run
    started with ``ROS_DOMAIN_ID`` set to it takes it (`lease_domain`), no other run chooses
    it while reserved (`ucm_bringup.testing` gives each test graph its own)."""
    return _free_domain(note, run=False)


def _free_domain(note: str, run: bool) -> DomainLease:
    """The first id in 1..101 neither reserved nor in use by a run, reserved (and, if
    `run`, held as in use)."""
    first = os.getpid() % 101
    for offset in range(101):
        domain = 1 + (first + offset) % 101
        reserved, _ = _flock(f'{domain}.lock', None)
        if reserved is None:
            continue
        running, _ = _flock(f'{domain}.run.lock', note)
        if running is None:
            reserved.close()
            continue
        if not run:
            running.close()
            return DomainLease(domain, True, [reserved])
        return DomainLease(domain, True, [reserved, running])
    raise ValueError('no free ROS_DOMAIN_ID in 1..101 (all held by ucm runs or test sessions)')


def _recorded(path: Path, topic: str) -> tuple[int, int]:
    """``(messages on topic, last log time [ns])`` of a finalised recording's summary."""
    from mcap.reader import make_reader

    with open(path, 'rb') as stream:
        summary = make_reader(stream).get_summary()
    if summary is None or summary.statistics is None:
        return 0, 0
    counts = summary.statistics.channel_message_counts
    count = sum(counts.get(cid, 0) for cid, ch in summary.channels.items() if ch.topic == topic)
    return count, summary.statistics.message_end_time


#: bytes of the MCAP magic and one record's opcode and length: a shorter file holds nothing
_SMALLEST_RECORD = 8 + 9


def _salvageable_states(part: Path, topic: str) -> int:
    """States on `topic` that the unfinalised recording `part` holds (1 if unreadable)."""
    from ucm_bringup.mcap_recovery import recover_summary

    if part.stat().st_size < _SMALLEST_RECORD:  # killed before its writes reached the file
        return 0
    try:
        return recover_summary(part).messages.get(topic, 0)
    except Exception:  # keep what cannot be read: `ucm recover` may know more
        return 1


def _outcome(exit_code: int) -> str:
    """'' for a run that ended as asked, else the word for how it ended."""
    if exit_code == EXIT_OK:
        return ''
    return 'interrupted' if exit_code == EXIT_INTERRUPTED else 'failed'


def _settle_output(
    summary: RunSummary, written: Path | None, out: Path | None, state: str, replacing: bool
):
    """Move the run's recording to `out` if it holds a state (beside `out` if it would
    replace an earlier file there and the run did not end as asked); say where a partial
    one is."""
    from ucm_bringup.mcap_writer import NO_MESSAGE  # a recorder's own line says it recorded none

    if written is None:
        return summary
    part = written.with_name(written.name + '.part')
    summary.out = None
    if written.exists():
        try:
            states, end_ns = _recorded(written, state)
        except Exception as exc:  # an unreadable summary: keep the file, name it
            summary.partial = written
            summary.reason = summary.reason or f'{written} is unreadable: {exc}'
            states, end_ns = 0, 0
        if states > 0:
            outcome = _outcome(summary.exit_code)
            target = output_path.final_path(out, summary.run_id, replacing, outcome)
            os.replace(written, target)
            if target == out:
                summary.out = out
            else:
                summary.aside = target
            if summary.exit_code == EXIT_INTERRUPTED:
                summary.reason += f', last recorded tick at sim time t = {end_ns * 1e-9:.9g} s'
        elif summary.partial is None:
            written.unlink()
    elif part.exists():
        if _salvageable_states(part, state):
            summary.partial = part
        else:  # a recorder stopped (or killed) before its first state: nothing to keep
            part.unlink()
            if summary.failed == 'recorder' and NO_MESSAGE not in summary.reason:
                # say it (unless its own line did): no .part will be named
                summary.reason += (
                    '; it died before writing its first chunk (held in its memory): nothing '
                    'was recorded'
                )
    if summary.out is None and summary.exit_code == EXIT_OK:
        summary.exit_code, summary.failed = EXIT_NODE_FAILED, 'recorder'
        summary.reason = f'{out} was not written (no state recorded)'
    return summary


def run_graph(scenario, config: RunConfig | None = None, **fields: Any) -> RunSummary:
    """Run `scenario` as a ROS graph and return its `RunSummary`.

    ``config`` (a `RunConfig`) says how; keyword arguments are `RunConfig` fields on top
    of it (``run_graph(sc, mode='realtime', out=None)``). Raises ValueError (one line) for
    bad arguments and for a ``ROS_DOMAIN_ID`` another run holds, before any node starts.
    """
    config = replace(config or RunConfig(), **fields)
    return _run(scenario, [(config.namespace, scenario)], config, shared=False)


def run_shared_graph(members, config: RunConfig | None = None, **fields: Any) -> RunSummary:
    """Several plants in one graph: ``members`` = ``[(namespace, scenario), ...]``.

    Each plant and its controller run in their namespace (``/robot1/<plant>/state``, ...);
    one sim clock steps them all in lockstep (``/clock`` is global: one sim time per graph,
    so the members share the tick period and the duration) and one recorder in
    ``config.namespace`` records every member into one file (`shared_graph_nodes`). The
    ``ucm_run``/``ucm_scenario`` metadata are those of the first member.
    """
    config = replace(config or RunConfig(), **fields)
    members = list(members)
    if not members:
        raise ValueError('`members` must name at least one (namespace, scenario)')
    periods = {_period(sc, config) for _, sc in members}
    durations = {_duration(sc, config) for _, sc in members}
    if len(periods) > 1 or len(durations) > 1:
        raise ValueError(
            '`members` must share the control period and the duration (one sim clock), got '
            f'periods {sorted(periods)} s and durations {sorted(durations)} s'
        )
    return _run(members[0][1], members, config, shared=True)


def _duration(scenario, config: RunConfig) -> float:
    return float(scenario.duration if config.duration is None else config.duration)


def _period(scenario, config: RunConfig) -> float:
    period = config.control_period
    if period is None:
        period = scenario.control_period or scenario.record_period
    return float(period)


def _run(scenario, members, config: RunConfig, shared: bool) -> RunSummary:
    from ucm_bringup.run_metadata import new_run_id, run_metadata

    log = sys.stderr if config.log is None else config.log
    duration, control_period = _duration(scenario, config), _period(scenario, config)
    _check_run_args(config.mode, duration, control_period)
    _check_controller(config)
    node_env(None, config.discovery)  # a bad `discovery` before anything starts
    recorder_nice()  # and a bad UCM_RECORDER_NICE
    run_id = config.run_id or new_run_id()
    out_final = None if config.out is None else Path(config.out).resolve()
    out_path = None if out_final is None else output_path.recording_path(out_final, run_id)
    record = out_path is not None
    if shared:
        if config.controller != 'ucm':
            raise ValueError(
                '`controller` external serves one plant (`run_graph`), not a shared graph'
            )
        nodes = shared_graph_nodes(members, record, config.namespace)
    else:
        nodes = graph_nodes(scenario, record, config.namespace, config.controller)
    params = graph_parameters(
        scenario,
        nodes,
        config,
        duration=duration,
        control_period=control_period,
        out=out_path,
        run_id=run_id,
    )
    env = dict(os.environ if config.env is None else config.env)
    note = f'pid {os.getpid()}, run {run_id}, out {out_final}'
    # the output is held first, until the recording is in place (`_settle_output`)
    held = (
        contextlib.nullcontext()
        if out_final is None
        else output_path.lease_output(out_final, f'pid {os.getpid()}, run {run_id}')
    )
    with (
        held,
        lease_domain(env, note) as lease,
        tempfile.TemporaryDirectory(prefix='ucm_run_', dir=config.workdir) as tmp,
    ):
        replacing = out_final is not None and out_final.exists()
        env['ROS_DOMAIN_ID'] = str(lease.domain_id)
        if config.show_progress:
            how = 'free, chosen for this run' if lease.chosen else 'from ROS_DOMAIN_ID'
            print(
                f'[ucm] ROS_DOMAIN_ID={lease.domain_id} ({how}; attach with '
                f'ROS_DOMAIN_ID={lease.domain_id}), run id {run_id}',
                file=log,
                flush=True,
            )
        for node in nodes:
            if node.external:
                print(attach_text(node, lease.domain_id, run_id, config), file=log, flush=True)
        if out_path is not None:
            # the records every ucm recording carries (ucm_run, ucm_scenario)
            command = config.command or shlex.join(sys.argv)
            meta = run_metadata(scenario, config.mode, control_period, command, run_id)
            meta_file = Path(tmp) / 'metadata.yaml'
            meta_file.write_text(yaml.safe_dump(meta, sort_keys=False))
            recorder = next(n for n in nodes if n.kind == 'recorder')
            params[recorder.key]['metadata_file'] = str(meta_file)
        params_file = write_params_file(params, Path(tmp) / 'params.yaml')
        run = _run_single_process if config.single_process else _run_processes
        summary = run(nodes, params_file, replace(config, env=env), out_path, duration, log)
        summary.run_id, summary.domain_id = run_id, lease.domain_id
        state = next(n for n in nodes if n.kind == 'plant').publishes[0]
        return _settle_output(summary, out_path, out_final, state, replacing)


def _check_controller(config: RunConfig) -> None:
    if config.controller not in CONTROLLERS:
        raise ValueError(f'`controller` must be one of {CONTROLLERS}, got {config.controller!r}')
    if config.controller == 'external' and config.mode != 'lockstep':
        raise ValueError(
            f'`controller` external needs mode lockstep (the clock waits for the foreign '
            f'control each tick), got {config.mode!r}'
        )
    if config.controller == 'external' and config.single_process:
        raise ValueError(
            '`controller` external runs the nodes as processes: `single_process` must be off'
        )


def attach_text(node: NodeSpec, domain_id: int, run_id: str, config: RunConfig) -> str:
    """How a foreign controller joins the run (`external_controller` `node`): the lines
    ``ucm run --controller external`` prints."""
    from ucm_msgs_py.qos import LOCKSTEP_CONTROL

    state, (control, wrench) = node.subscribes[0], node.publishes
    names = node.scenario.actuated_names
    shown = ', '.join(names[:6]) + (f', ... ({len(names)} names)' if len(names) > 6 else '')
    ns = node.namespace or '/ (the root namespace)'
    durability = LOCKSTEP_CONTROL.durability
    return '\n'.join(
        [
            '[ucm] --controller external: no ucm controller runs; the plant waits each tick '
            'for the control of yours',
            f'[ucm]   attach: ROS_DOMAIN_ID={domain_id} '
            f'ROS_AUTOMATIC_DISCOVERY_RANGE={DISCOVERY_RANGES[config.discovery]}, '
            f'namespace {ns}',
            f'[ucm]   read    {state} ({topics.JOINT_STATE_TYPE}): name, position [q], '
            'velocity [v], effort [the force held over the last tick]',
            f'[ucm]   answer  each state with one {control} ({topics.JOINT_STATE_TYPE}), '
            f'published {LOCKSTEP_CONTROL.reliability}, {durability}, keep last >= '
            f'{RECORDER_WINDOW + 1}: header = the '
            f"state's header (stamp t_k; frame_id = the run id {run_id}), name = [{shown}], "
            'effort = the generalised force on each [N or N m]',
            f'[ucm]   optional {wrench} ({topics.WRENCH_TYPE}), stamped like the control, '
            'reliable',
            f'[ucm]   the run ends if no controller answers within '
            f'{config.participant_timeout:g} s (--timeout) once its nodes are ready',
        ]
    )


def _unanswered(nodes, progress: _Progress, timeout: float) -> tuple[str, str] | None:
    """``(label, reason)`` once the run's own nodes are all ready, tick 0 has not gone out
    and `timeout` [s] passed: the foreign controller never attached (`NodeSpec.external`)."""
    external = [n for n in nodes if n.external]
    own = {n.label for n in nodes if not n.external}
    if not external or progress.started or not progress.waiting or not own <= progress.ready:
        return None
    if time.monotonic() - progress.ready_at <= timeout:
        return None
    node = external[0]
    waiting = f' (the clock waits for {progress.waiting})'
    return node.label, (
        f'no controller answered {node.subscribes[0]} on {node.publishes[0]} within '
        f'{timeout:g} s (--timeout) of the graph being ready{waiting}: start one on this '
        'ROS_DOMAIN_ID and namespace that publishes it reliable and transient_local'
    )


def _exit_text(code: int) -> str:
    if code < 0:
        with contextlib.suppress(ValueError):
            return f'was killed by {signal.Signals(-code).name}'
    return f'exited with code {code}'


def _not_ready(children: dict[str, _Child], progress: _Progress, limit: float) -> tuple:
    """``(label, reason)`` of a graph that did not become ready within `limit` [s]."""
    late = [label for label in children if label not in progress.ready]
    head = f'the graph did not become ready within {limit:g} s'
    advice = f'; `--ready-timeout S` gives it longer (now {limit:g} s)'
    if late:
        names = ', '.join(f'{label} ({children[label].module})' for label in late)
        return late[0], f'{head}: {names} still starting (not built yet){advice}'
    waiting = progress.waiting or 'the graph (no report)'
    return 'clock', f'{head}: every node is built; the clock still waits for {waiting}{advice}'


def _run_processes(nodes, params_file, config, out, duration, log) -> RunSummary:
    progress = _Progress(log, duration, config.show_progress)
    env_of_nodes = node_env(config.env, config.discovery)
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
        for node in (n for n in nodes if not n.external):
            children[node.label] = _Child(
                node.label,
                node.module,
                params_file,
                env_of_nodes,
                progress.stream,
                progress,
                node.namespace,
            )
        clock = children['clock']
        dead: dict[str, int] = {}
        dead_reason = ''
        dead_since = None
        passed = time.monotonic()
        while True:
            time.sleep(LOOP_PERIOD)
            passed = progress.discount_stall(passed)
            if interrupted:
                code, failed = EXIT_INTERRUPTED, None
                reason = f'interrupted ({interrupted[0]})'
                break
            clock_code = clock.exited()
            if clock_code is not None:
                clock.reader.join(1.0)
                if clock_code == 0 and progress.done is not None:
                    break
                code = EXIT_WATCHDOG if clock_code == EXIT_WATCHDOG else EXIT_NODE_FAILED
                failed = 'clock'
                reason = progress.failure or f'clock {_exit_text(clock_code)}: ' + (
                    clock.last_error()
                )
                if progress.failure:
                    failed = _silent_label(progress.failure, nodes) or 'clock'
                if dead:  # the node that died first is the cause; the clock saw its effect
                    failed = next(iter(dead))
                    reason = f'{dead_reason}; then the clock: {reason}'
                break
            now_fatal = False
            for label, child in children.items():
                child_code = child.exited()
                if label == 'clock' or child_code is None or label in dead:
                    continue
                child.reader.join(1.0)
                dead[label] = child_code
                said = child.last_error()
                failed = failed or label
                dead_reason = dead_reason or _death(label, child, child_code, said)
                reason = reason or dead_reason
                # A node that said why (exit 1 or 2) or the recorder ends the run now; a
                # participant killed by a signal is left to the clock's watchdog, which names
                # the tick it owes (the better message).
                now_fatal = now_fatal or child_code in (1, 2) or label == 'recorder'
                dead_since = dead_since or time.monotonic()
            if dead_since is not None and (
                now_fatal or not progress.started or time.monotonic() - dead_since > timeout + 3.0
            ):
                code = EXIT_NODE_FAILED
                break
            silent = progress.clock_silence()
            if silent > timeout:
                code, failed = EXIT_WATCHDOG, 'clock'
                reason = (
                    f'the sim clock (pid {clock.proc.pid}) made no progress for {silent:.1f} s '
                    '(stopped?)'
                )
                break
            unanswered = _unanswered(nodes, progress, timeout)
            if unanswered is not None:
                code, (failed, reason) = EXIT_NODE_FAILED, unanswered
                break
            limit = config.startup_timeout
            if not progress.started and time.monotonic() - wall0 > limit:
                code = EXIT_NODE_FAILED
                failed, reason = _not_ready(children, progress, limit)
                break
    finally:
        progress.close()
        _stop_all(children, progress.ready)
        signal.signal(signal.SIGINT, previous)
        signal.signal(signal.SIGTERM, previous_term)
    wall = time.monotonic() - wall0
    done = progress.done or {}
    return RunSummary(
        exit_code=code,
        mode=config.mode,
        out=out,
        ticks=int(done.get('ticks', progress.tick)),
        sim_time=int(done.get('t_ns', progress.t_ns)) * 1e-9,
        wall_s=wall,
        ticks_per_s=float(done.get('ticks_per_s', 0.0)),
        ready_s=None if progress.ready_at is None else progress.ready_at - wall0,
        first_tick_s=None if progress.started_at is None else progress.started_at - wall0,
        start_s=float(done['start_s']) if 'start_s' in done else None,
        failed=failed,
        reason=reason,
        logs={label: list(child.lines) for label, child in children.items()},
    )


def _death(label: str, child: _Child, code: int, said: str) -> str:
    """Why the node `label` ended: its own `ucm_bringup.record.FAILED` line as it is (the
    recorder's one-line reason), else its exit and its last line."""
    from ucm_bringup.record import FAILED

    if said.startswith(FAILED):
        return said[len(FAILED) :]
    return f'{label} ({child.module}) {_exit_text(code)}' + (f': {said}' if said else '')


def _silent_label(failure: str, nodes: list[NodeSpec]) -> str | None:
    """Map the clock's "participant 'energy' ..." to the launcher label ('controller')."""
    for node in nodes:
        if f"'{node.member}'" in failure:
            return node.label
    return 'recorder' if "'recorder'" in failure else None


def _stop_all(children: dict[str, _Child], ready: set[str] = frozenset()) -> None:
    """Clock first (no more ticks), then everyone; recorder last to be killed.

    A node that is built gets SIGINT (it finalises, the recorder its MCAP); one still
    starting gets SIGTERM, which ends a Python process silently where SIGINT would print a
    KeyboardInterrupt traceback from whatever it was importing.
    """

    def signal_for(label: str) -> int:
        return signal.SIGINT if label in ready else signal.SIGTERM

    if 'clock' in children:
        children['clock'].stop(signal_for('clock'))
        children['clock'].wait_or_kill(STOP_GRACE)
    for label, child in children.items():
        child.stop(signal_for(label))
    for label, child in children.items():
        child.wait_or_kill(RECORDER_GRACE if label == 'recorder' else STOP_GRACE)
        child.reader.join(2.0)


def _halted(nodes: dict[str, Any]) -> tuple[str, str] | None:
    """``(label, reason)`` of the first node whose callback failed (`ucm_nodes.halt`)."""
    from ucm_nodes.halt import HaltingNode

    for label, node in nodes.items():
        error = node.halt.error if isinstance(node, HaltingNode) else None
        if error is not None:
            return label, f'{label}: {type(error).__name__}: {" ".join(str(error).split())}'
    return None


def _run_single_process(specs, params_file, config, out, duration, log) -> RunSummary:
    """The same node classes on one executor in this process.

    The loop ends with the clock, a node's failure (`_halted`) or SIGINT/SIGTERM; then the
    clock leaves the executor (no grant after that) and the recorder drains what was
    granted and finalises the recording.
    """
    import importlib

    import rclpy
    from rclpy.signals import SignalHandlerOptions
    from rclpy.task import Future

    from ucm_nodes.executors import make_executor, spin_slice
    from ucm_nodes.halt import HaltingNode

    rclpy.init(
        args=['--ros-args', '--params-file', str(params_file)],
        signal_handler_options=SignalHandlerOptions.NO,
        domain_id=int(config.env['ROS_DOMAIN_ID']),
    )
    interrupted = []
    # Done at the clock's end, a node's halt or a signal: ends the spin slice at once (the
    # EventsExecutor runs every ready callback of a slice, so a busy lockstep loop returns
    # from a slice only when a future it waits on is done).
    stop = Future()

    def end_spin(*_) -> None:
        if not stop.done():
            stop.set_result(True)

    def on_signal(signum, frame):
        interrupted.append(signal.Signals(signum).name)
        end_spin()

    previous = signal.signal(signal.SIGINT, on_signal)
    previous_term = signal.signal(signal.SIGTERM, on_signal)
    nodes: dict[str, Any] = {}
    wall0 = time.monotonic()
    code, failed, reason = EXIT_OK, None, ''
    executor = make_executor()
    try:
        for spec in specs:
            module, factory, args = spec.factory
            try:
                build = getattr(importlib.import_module(module), factory)
                nodes[spec.label] = build(*args, namespace=spec.namespace or '')
            except ValueError as exc:
                code, failed, reason = EXIT_NODE_FAILED, spec.label, f'{spec.label}: {exc}'
                break
            executor.add_node(nodes[spec.label])
            if isinstance(nodes[spec.label], HaltingNode):
                nodes[spec.label].halt.future.add_done_callback(end_spin)
        clock = nodes.get('clock')
        if clock is not None:
            clock.finished.add_done_callback(end_spin)
            progress = _Progress(log, duration, config.show_progress)

            def report(line: str) -> None:
                if not progress('clock', line):
                    print(f'[clock] {line}', file=progress.stream, flush=True)

            clock.report = report
        halted = None
        while code == EXIT_OK and clock.exit_code is None and not interrupted and not halted:
            spin_slice(executor, 0.1, stop)
            halted = _halted(nodes)
        if clock is not None:
            progress.close()
            executor.remove_node(clock)
        if interrupted:
            code, reason = EXIT_INTERRUPTED, f'interrupted ({interrupted[0]})'
        elif halted is not None:
            code, (failed, reason) = EXIT_NODE_FAILED, halted
        elif clock is not None and clock.exit_code not in (None, 0):
            code = EXIT_WATCHDOG if clock.exit_code == EXIT_WATCHDOG else EXIT_NODE_FAILED
            reason = clock.failure
            failed = _silent_label(clock.failure, specs) or 'clock'
        recorder = nodes.get('recorder')
        if recorder is not None:
            from ucm_bringup.record import spin_until_stopped

            recorder.request_stop('run finished' if code == EXIT_OK else 'run failed')
            spin_until_stopped(recorder, executor)
            recorder.finish()
    finally:
        signal.signal(signal.SIGINT, previous)
        signal.signal(signal.SIGTERM, previous_term)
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
        out=out,
        ticks=max(ticks, 0),
        sim_time=max(ticks, 0) * period_ns * 1e-9,
        wall_s=wall,
        ticks_per_s=clock.ticks_per_s if clock is not None else 0.0,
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
    parser.add_argument('--namespace', default='', help='ROS namespace of every node')
    parser.add_argument('--discovery', default='localhost', choices=tuple(DISCOVERY_RANGES))
    parser.add_argument('--set', action='append', default=[], metavar='KEY=VALUE')
    parser.add_argument('--controller', default='ucm', choices=CONTROLLERS)
    parser.add_argument('--start-paused', action='store_true')
    parser.add_argument('--run-id', default='', help='the run id (default: a fresh one)')
    parser.add_argument('--ready-timeout', type=float, default=STARTUP_TIMEOUT)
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
            namespace=args.namespace,
            discovery=args.discovery,
            controller=args.controller,
            start_paused=args.start_paused,
            run_id=args.run_id or None,
            startup_timeout=args.ready_timeout,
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

"""The plant node, one class for every plant: sim-time ticks in, sample-and-hold, state out.

A plant node is wiring only (DESIGN.md "Data flow of one run"): parameters -> `Scenario`
(`ucm_nodes.params`, the plant's schema from `ucm_dynamics.plants`), ``/clock`` and
``/<plant>/control`` in, ``/<plant>/state``, ``/<plant>/energy`` and, at ``run.marker_rate``
frames per simulated second, ``/<plant>/markers`` (the 3-D picture) out. One interval is
`ucm_dynamics.solvers.Solver.advance_to` (the call the embedded sampled-data run makes) and
the effort and energy are the plant's outputs for a batch of one sample
(`ucm_dynamics.outputs.Outputs`, as the embedded run writes them), so a lockstep run reproduces
``ucm run --mode embedded --control-period P`` bit for bit. Wrenches are the controller's.

Tick protocol (docs/ros_graph.md). With ``t_k`` the k-th ``/clock`` time [ns]:

- first ``/clock``: publish the initial state stamped with it (effort = zeros), once every
  reader of the state is matched (`ucm_nodes.gate.MatchGate`);
- ``lockstep``: ``/clock = t_K`` is a *grant*: states up to t_K may go out (the clock
  grants windows of ticks, docs/ros_graph.md "Time and the tick protocol"). Once the force
  of [t_k, t_{k+1}] is known (the control stamped t_k, the answer to the state of t_k; or
  zero when uncontrolled) integrate the interval at once (t_{k+1} = t_k + P is known), and
  publish the state stamped t_{k+1}, whose effort is that control, as soon as the grant
  reaches t_{k+1} (the clock may pause or stop there). Control and grant can arrive in
  either order. This is `ucm_dynamics.simulate.simulate_sampled` step for step;
- ``realtime``: at every new ``/clock`` integrate from the last state to it with the latest
  control received (whatever its stamp);
- a repeated ``/clock`` (the clock resends a stalled tick 0) is ignored once seen, and so
  is a lockstep grant below the last one;
- lockstep ``/clock`` back to 0 from the run's only clock (the sim clock's ``~/reset``):
  back to the initial state (q0, v0, no held force), then tick 0 as at the start.

A control message whose names, length or values are wrong, or (lockstep) whose stamp is
not that of the last state published (the state it answers), stops the node with one line
naming the topic, the field and the value (never applied, never a hang); so does, at tick
0, a writer of the control whose QoS the plant's reader cannot match (lockstep: reliable,
transient local; a foreign controller's, docs/ros_graph.md "Your own controller"). So
does a message of another run (`ucm_nodes.isolation`): a control whose
``header.frame_id`` is not this run's ``run_id``, a first ``/clock`` that is not tick 0,
a ``/clock`` off the tick grid, a realtime ``/clock`` going back, or one with a second
publisher.
"""

from __future__ import annotations

import sys
import time

import numpy as np
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

from ucm_dynamics import plants
from ucm_dynamics.integrators import ADAPTIVE_METHODS
from ucm_dynamics.outputs import energy_table
from ucm_dynamics.solvers import Solver
from ucm_msgs_py import cdr, markers, qos, topics
from ucm_msgs_py.run_encoders import PlantEncoders
from ucm_nodes.fast_exit import run_main
from ucm_nodes.gate import MatchGate
from ucm_nodes.halt import HaltingNode
from ucm_nodes.isolation import (
    ForeignMessageError,
    check_run_id,
    declare_history_depth,
    declare_run_id,
    with_depth,
)
from ucm_nodes.main import run_node
from ucm_nodes.params import (
    LiveChanges,
    declare_scenario_parameters,
    declare_wait_matched,
    group_changes,
    rebuild_scenario,
)
from ucm_nodes.simtime import follow_sim_time

MODES = ('lockstep', 'realtime')


class ControlError(RuntimeError):
    """An incoming control message the plant must not apply."""


class PlantNode(HaltingNode):
    """The node of plant `plant` (a name in `ucm_dynamics.plants`)."""

    def __init__(self, plant: str, **node_kwargs):
        super().__init__(plant, **node_kwargs)
        self.plant = plant
        self.mode = self.declare_parameter(
            'mode', 'lockstep', ParameterDescriptor(description='lockstep | realtime')
        ).value
        if self.mode not in MODES:
            raise ValueError(f'`mode` must be one of {MODES}, got {self.mode!r}')
        self.controlled = self.declare_parameter(
            'controlled',
            True,
            ParameterDescriptor(description='lockstep: wait for a control each tick'),
        ).value
        wait_matched = declare_wait_matched(self)
        self.run_id = declare_run_id(self)
        depth = declare_history_depth(self)
        self.flat = declare_scenario_parameters(self, plant)
        self.scenario = rebuild_scenario(self.flat)
        # numba load/compile now; a compiled interval needs no scipy.integrate
        self.solver = Solver.for_scenario(self.scenario)  # held intervals
        compiled = self.solver.prepare()
        if not compiled and self.scenario.integrator.method in ADAPTIVE_METHODS:
            # The generic path's solve_ivp: paid while building (0.6-2.5 s; 0.5-0.8 s of a
            # compiled plant's start-up when it was imported for every method), not inside
            # tick 1's watchdog (it fired there).
            import scipy.integrate  # noqa: F401
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.names = list(self.scenario.coordinate_names)
        self.actuated = np.asarray(self.scenario.actuated, dtype=int)
        self.actuated_names = self.scenario.actuated_names
        self.q = np.array(self.scenario.q0, dtype=float)
        self.v = np.array(self.scenario.v0, dtype=float)
        sc = self.scenario  # the system's check of every tick (unstable ...)
        self.check = sc.model.run_check(sc.integrator, sc.record_period, sc.control_period)
        n = self.q.size
        self.applied = np.zeros(n)  # force over the interval that ends at t_ns
        self.held = np.zeros(n)  # force for the next interval
        self.held_stamp_ns = -1
        self.t_ns: int | None = None
        # lockstep: the grant, states up to it may go out; realtime: a tick not yet answered
        self.pending_ns: int | None = None
        # lockstep: the interval [t_k, t_k + P] integrated as soon as its force was known
        self.next_state: tuple | None = None
        period = self.scenario.control_period
        self.period_ns = round(period * 1e9) if period else 0
        # Relative names: the node's namespace moves every topic but /clock.
        self.control_topic = self.resolve_topic_name(topics.relative(topics.control_topic(plant)))
        self.clock_checked = 0.0  # realtime: when the /clock publishers were last counted

        # Out: CDR bytes from arrays (an rclpy message costs ~0.17 ms per 101-joint state,
        # `scripts/bench recording`); in: the raw bytes, decoded in place (`ucm_msgs_py.cdr`).
        self.encoders = PlantEncoders(self.names, self.run_id)
        self.control_decoder = cdr.Decoder(cdr.JOINT_STATE)
        state_topic, energy_topic = topics.state_topic(plant), topics.energy_topic(plant)
        self.state_pub = self.create_publisher(
            JointState, topics.relative(state_topic), qos.offered_qos(state_topic, depth)
        )
        self.energy_pub = self.create_publisher(
            JointState, topics.relative(energy_topic), qos.offered_qos(energy_topic, depth)
        )
        writers = [self.state_pub, self.energy_pub]
        self.marker_rate = self.scenario.data['run']['marker_rate']
        self.markers_pub = None
        if self.scenario.spec.outputs.markers is not None and self.marker_rate > 0:
            markers_topic = topics.markers_topic(plant)
            self.markers_pub = self.create_publisher(
                MarkerArray, topics.relative(markers_topic), qos.offered_qos(markers_topic)
            )
            writers.append(self.markers_pub)
        self.last_frame = -1
        self.changes = LiveChanges(self, self.flat, self.run_id, self._next_stamp_ns)
        writers.append(self.changes.publisher)
        self.gate = MatchGate(self, writers, wait_matched)
        self.create_subscription(
            Clock,
            topics.CLOCK,
            self._clock_callback,
            with_depth(qos.LOCKSTEP_CLOCK_QOS, depth),
            raw=True,
        )
        self.create_subscription(
            JointState,
            self.control_topic,
            self._control_callback,
            with_depth(qos.LOCKSTEP_CONTROL_QOS, depth),
            raw=True,
        )
        controller = self.scenario.controller
        if controller is not None:  # the views follow the law's live changes
            self.law_changes_topic = self.resolve_topic_name(
                topics.relative(topics.parameter_changes_topic(controller.node))
            )
            self.create_subscription(
                JointState,
                self.law_changes_topic,
                self._law_changes_callback,
                qos.PARAMETER_CHANGES_QOS,
                raw=True,
            )

    def _on_set_parameters(self, params) -> SetParametersResult:
        """A live (non-read-only) field, validated like a YAML scenario; the model stays."""
        changes = [p for p in params if p.name in self.flat]
        if not changes:
            return SetParametersResult(successful=True)
        try:
            scenario = rebuild_scenario(self.flat, changes)
        except ValueError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        for p in changes:
            self.flat[p.name] = p.value
        # the views (e.g. the energy target) follow the new law; the model cannot change
        self.scenario = scenario
        self.solver = Solver.for_scenario(scenario)
        return SetParametersResult(successful=True)

    def _next_stamp_ns(self) -> int:
        """The stamp of the next state this node publishes (a live change governs from it)."""
        return 0 if self.t_ns is None else self.t_ns + self.period_ns

    def _law_changes_callback(self, data: bytes) -> None:
        """The controller accepted a live change: set it here too, so that the views (the
        energy's target) follow the law; refused like a set of this node's own."""
        change = self.control_decoder.decode(data)
        check_run_id(self.law_changes_topic, change.frame_id, self.run_id, change.stamp_ns)
        values = group_changes(list(change.names), change.position)
        results = self.set_parameters([Parameter(name, value=v) for name, v in values.items()])
        for name, result in zip(values, results, strict=True):
            if not result.successful:
                self.get_logger().warning(
                    f'{self.law_changes_topic}: {name} not followed: {result.reason}'
                )

    # -- callbacks ----------------------------------------------------------------------
    def _clock_callback(self, data: bytes) -> None:
        t_ns = cdr.decode_clock(data)
        self._on_tick(t_ns)
        self._follow()

    def _follow(self) -> None:
        """The node's clock at the sim time of its last state (lockstep: the grant is ahead
        of it), set after the state went out: off the critical path."""
        if self.t_ns is not None:
            follow_sim_time(self, self.t_ns)

    def _on_tick(self, t_ns: int) -> None:
        if t_ns == 0 and self.t_ns and self.mode == 'lockstep':
            self._reset()
        self._check_tick(t_ns)
        if self.t_ns is None:
            self.t_ns = t_ns
            self.gate.run(self._publish_first)
            return
        if self.gate.waiting:
            # Still waiting for the first state's readers (realtime keeps ticking): the first
            # state goes out once they are matched, then integration follows the clock (in
            # lockstep up to the grant kept here).
            if self.mode == 'lockstep' and t_ns > (self.pending_ns or 0):
                self.pending_ns = t_ns
            return
        if t_ns == self.t_ns or (self.pending_ns is not None and t_ns <= self.pending_ns):
            return  # a resent tick 0 or an older grant: already answered
        if t_ns < self.t_ns:
            self.get_logger().warning(f'/clock went back to {t_ns} ns; ignored')
            return
        if self.mode == 'realtime':
            self._step_to(t_ns)
            return
        self.pending_ns = t_ns  # the grant: every state up to it may go out
        self._try_step()

    def _reset(self) -> None:
        """The sim clock was reset (``/clock`` back to 0): the initial state, nothing held."""
        clocks = self.count_publishers(topics.CLOCK)
        if clocks > 1:
            raise ForeignMessageError(
                f'{topics.CLOCK}: went back to 0 with {clocks} publishers of {topics.CLOCK}: '
                'another clock on this ROS_DOMAIN_ID?; not applied'
            )
        self.get_logger().info(f'reset to the initial state at t = {self.t_ns * 1e-9:.9g} s')
        self.q = np.array(self.scenario.q0, dtype=float)
        self.v = np.array(self.scenario.v0, dtype=float)
        self.applied = np.zeros(self.q.size)
        self.held = np.zeros(self.q.size)
        self.held_stamp_ns = -1
        self.t_ns = self.pending_ns = self.next_state = None
        self.last_frame = -1

    def _check_tick(self, t_ns: int) -> None:
        """Refuse a /clock that is not this run's clock's next tick (`ForeignMessageError`).

        Lockstep grants and realtime ticks are only known to be on the grid (realtime: and
        later), so a second publisher of /clock is looked for too. A grant below the last
        one is ignored by the caller.
        """
        if self.t_ns is not None and t_ns in (self.t_ns, self.pending_ns):
            return  # a resent tick: ignored by the caller
        if self.t_ns is None:
            ok, wanted = t_ns == 0, 'tick 0 first'
        else:
            # the publishers of /clock are counted at every grant (a few per window of
            # ticks), realtime at most every 50 ms (the graph query takes ~0.1 ms)
            last = self.t_ns if self.pending_ns is None else self.pending_ns
            lockstep = self.mode == 'lockstep'
            ok = (t_ns > self.t_ns or lockstep) and (
                not self.period_ns or t_ns % self.period_ns == 0
            )
            wanted = f'a multiple of {self.period_ns} ns after {last} ns'
            now = time.monotonic()
            if ok and (lockstep or now - self.clock_checked > 0.05):
                self.clock_checked = now
                clocks = self.count_publishers(topics.CLOCK)
                if clocks > 1:
                    raise ForeignMessageError(
                        f'{topics.CLOCK}: {clocks} publishers of {topics.CLOCK} at tick {t_ns} '
                        'ns: another clock on this ROS_DOMAIN_ID?; not applied'
                    )
        if ok:
            return
        raise ForeignMessageError(
            f"{topics.CLOCK}: tick {t_ns} ns is not this run's (expected {wanted}); "
            f'{self.count_publishers(topics.CLOCK)} publishers of {topics.CLOCK}: another '
            'clock on this ROS_DOMAIN_ID?; not applied'
        )

    def _control_callback(self, data: bytes) -> None:
        try:
            control = self.control_decoder.decode(data)
        except ValueError as exc:
            raise ControlError(f'{self.control_topic}: not a JointState ({exc})') from None
        stamp_ns, effort = control.stamp_ns, control.effort
        check_run_id(self.control_topic, control.frame_id, self.run_id, stamp_ns)
        self._check_control(stamp_ns, list(control.names), effort)
        if self.mode == 'lockstep':
            self._check_control_stamp(stamp_ns)
        u = np.zeros(self.q.size)
        u[self.actuated] = effort
        self.held = u
        self.held_stamp_ns = stamp_ns
        if self.mode == 'lockstep':
            self._integrate_ahead()
            self._try_step()
            self._follow()

    def _check_control(self, stamp_ns: int, names: list[str], effort: np.ndarray) -> None:
        where = f'{self.control_topic} (stamp {stamp_ns} ns)'
        if names != self.actuated_names:
            raise ControlError(
                f'{where}: `name` must be the actuated coordinates {self.actuated_names[:4]}'
                f'{"..." if len(self.actuated_names) > 4 else ""}, got {names[:4]}'
            )
        if effort.size != len(names):
            raise ControlError(
                f'{where}: `effort` has {effort.size} values for {len(names)} names'
            )
        bad = np.flatnonzero(~np.isfinite(effort))
        if bad.size:
            raise ControlError(f'{where}: `effort` of {names[bad[0]]} is {effort[bad[0]]}')

    def _check_control_stamp(self, stamp_ns: int) -> None:
        """Lockstep: a control answers the last state published, so carries its stamp."""
        if self.t_ns is None or self.gate.waiting:
            raise ControlError(
                f'{self.control_topic} (stamp {stamp_ns} ns): `header.stamp` answers no state '
                '(none published yet): a control must carry the stamp of the state it answers'
            )
        if stamp_ns != self.t_ns:
            raise ControlError(
                f'{self.control_topic} (stamp {stamp_ns} ns): `header.stamp` must be that of '
                f'the state it answers, {self.t_ns} ns (the last state published)'
            )

    def _check_control_writers(self) -> None:
        """Lockstep, controlled: every writer of the control must offer what the plant's
        reader requests (reliable, transient local); one that does not would never be heard,
        and the run would stall on it."""
        from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

        for info in self.get_publishers_info_by_topic(self.control_topic):
            offered = info.qos_profile
            if (
                offered.reliability == ReliabilityPolicy.RELIABLE
                and offered.durability == DurabilityPolicy.TRANSIENT_LOCAL
            ):
                continue
            raise ControlError(
                f'{self.control_topic}: the writer of node {info.node_namespace.rstrip("/")}/'
                f'{info.node_name} offers {offered.reliability.name.lower()}, '
                f'{offered.durability.name.lower()}; a lockstep control must be published '
                'reliable and transient_local (the plant would never receive it)'
            )

    def _answered(self) -> bool:
        return not self.controlled or self.held_stamp_ns == self.t_ns

    def _integrate_ahead(self) -> None:
        """Lockstep: integrate [t_k, t_k + P] as soon as its force is known."""
        if self.next_state is None and self.period_ns and self._answered():
            t1_ns = self.t_ns + self.period_ns
            self.next_state = (t1_ns, *self._advance(self.held, t1_ns), self.held)

    def _advance(self, u: np.ndarray, t1_ns: int) -> tuple[np.ndarray, np.ndarray]:
        self.solver.set_state(self.t_ns * 1e-9, self.q, self.v)
        segment = self.solver.advance_to(t1_ns * 1e-9, held_force=u)
        return segment.q[-1], segment.v[-1]

    def _try_step(self) -> None:
        """Lockstep: publish every state the grant allows and the controls make known."""
        if not self.period_ns or self.t_ns is None or self.gate.waiting:
            return
        while (
            self.pending_ns is not None
            and self.pending_ns >= self.t_ns + self.period_ns
            and self._answered()
        ):
            self._integrate_ahead()
            self._step_to(self.t_ns + self.period_ns)
        if not self.controlled:
            self._integrate_ahead()  # the force is zero: the next interval can start now

    def _publish_first(self) -> None:
        """The initial state (held until its readers matched), then what the grant allows."""
        if self.mode == 'lockstep' and self.controlled:
            self._check_control_writers()
        self._publish()
        if self.mode == 'lockstep':
            self._try_step()

    def _step_to(self, t1_ns: int) -> None:
        ahead, self.next_state = self.next_state, None
        if ahead is not None and ahead[0] == t1_ns:
            _, self.q, self.v, self.applied = ahead
        else:  # realtime, or a tick that is not t_k + P: integrate to it now
            self.q, self.v = self._advance(self.held, t1_ns)
            self.applied = self.held
        self.t_ns = t1_ns
        if self.mode == 'realtime':
            self.pending_ns = None
        self._publish()

    def _publish(self) -> None:
        t = self.t_ns
        if self.check is not None:  # raises a one-line error: the node stops, the run fails
            self.check(t * 1e-9, self.q, self.v)
        # State first: it releases the controller (the critical path of a lockstep tick);
        # the energy goes out while the controller works. The outputs take a batch: of one.
        sc, out, t_s = self.scenario, self.scenario.spec.outputs, t * 1e-9
        effort = out.state_effort(sc, self.applied[None])[0]
        self.state_pub.publish(self.encoders.state(t, self.q, self.v, effort))
        labels, values = energy_table(
            out.energies(sc, np.array([t_s]), self.q[None], self.v[None])
        )
        self.energy_pub.publish(self.encoders.energy(t, labels, values[0]))
        frame = plants.marker_frame(t_s, self.marker_rate)
        if self.markers_pub is not None and frame > self.last_frame:
            self.last_frame = frame
            shapes = out.markers(sc, t_s, self.q, self.v, self.applied)
            self.markers_pub.publish(markers.encode_marker_array(shapes, t, self.run_id))


def plant_main(plant: str, args: list[str] | None = None) -> int:
    """``python -m ucm_plants.<plant> --ros-args --params-file F.yaml``."""
    return run_node(plant, lambda: PlantNode(plant), args)


def main(args: list[str] | None = None) -> int:
    """``python -m ucm_plants.plant_node PLANT --ros-args ...``: the node of any plant."""
    from rclpy.utilities import remove_ros_args

    argv = remove_ros_args(sys.argv if args is None else args)[1:]
    if len(argv) != 1:
        print('usage: python -m ucm_plants.plant_node PLANT --ros-args ...', file=sys.stderr)
        return 2
    return plant_main(argv[0], args)


if __name__ == '__main__':
    run_main(main)

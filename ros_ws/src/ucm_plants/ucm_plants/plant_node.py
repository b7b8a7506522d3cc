"""Plant node base: sim-time ticks in, sample-and-hold integration, state out.

A plant node is wiring only (DESIGN.md "Data flow of one run"): parameters -> `Scenario`
(`ucm_plants.node_params`), ``/clock`` and ``/<plant>/control`` in, ``/<plant>/state``,
``/<plant>/wrench`` and ``/<plant>/energy`` out. Subclasses say how to advance the model over
one interval and what the wrench and energy views are; the physics lives in
`ucm_dynamics`.

Tick protocol (docs/ros_graph.md). With ``t_k`` the k-th ``/clock`` time [ns]:

- first ``/clock``: publish the initial state stamped with it (effort = zeros);
- ``lockstep``: at ``/clock`` = t_{k+1}, wait for the control stamped t_k (the answer to the
  state of t_k; it can arrive after the clock, on another path), then integrate
  [t_k, t_{k+1}] with it held and publish the state stamped t_{k+1}, whose effort is that
  control. This is `ucm_dynamics.simulate.simulate_sampled` step for step;
- ``realtime``: at every new ``/clock`` integrate from the last state to it with the latest
  control received (whatever its stamp);
- a repeated ``/clock`` (the clock resends a stalled tick 0) is ignored once seen: the first
  messages are held until every writer is matched (``wait_matched``), so they are not lost.
"""

from __future__ import annotations

from geometry_msgs.msg import WrenchStamped
import numpy as np
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.clock import Clock as RclpyClock
from rclpy.clock_type import ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from ucm_msgs_py import codecs, qos, topics
from ucm_plants.node_params import (
    declare_scenario_parameters,
    declare_wait_matched,
    lockstep_qos,
    rebuild_scenario,
)

MODES = ('lockstep', 'realtime')


class PlantNode(Node):
    """Base of every plant node; subclasses set `plant` and implement the three views."""

    plant = ''

    def __init__(self, node_name: str, **node_kwargs):
        super().__init__(node_name, **node_kwargs)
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
        self.wait_matched = declare_wait_matched(self)
        self.flat = declare_scenario_parameters(self, self.plant)
        self.scenario = rebuild_scenario(self.flat, [])
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.names = list(self.scenario.coordinate_names)
        self.actuated = np.asarray(self.scenario.actuated, dtype=int)
        self.actuated_names = [self.names[i] for i in self.actuated]
        self.q = np.array(self.scenario.q0, dtype=float)
        self.v = np.array(self.scenario.v0, dtype=float)
        n = self.q.size
        self.applied = np.zeros(n)  # force over the interval that ends at t_ns
        self.held = np.zeros(n)  # force for the next interval
        self.held_stamp_ns = -1
        self.t_ns: int | None = None
        self.pending_ns: int | None = None

        self.state_pub = self.create_publisher(
            JointState, topics.state_topic(self.plant), lockstep_qos(qos.STATE_QOS)
        )
        self.wrench_pub = self.create_publisher(
            WrenchStamped, topics.wrench_topic(self.plant), qos.WRENCH_QOS
        )
        self.energy_pub = self.create_publisher(
            JointState, topics.energy_topic(self.plant), qos.DIAGNOSTIC_QOS
        )
        self.gate_timer = None
        self.create_subscription(
            Clock, topics.CLOCK, self._clock_callback, lockstep_qos(qos.CLOCK_QOS)
        )
        self.create_subscription(
            JointState,
            topics.control_topic(self.plant),
            self._control_callback,
            lockstep_qos(qos.CONTROL_QOS),
        )

    # -- what a subclass provides -------------------------------------------------------
    def advance(self, u, t0: float, t1: float, q, v) -> tuple[np.ndarray, np.ndarray]:
        """Integrate [t0, t1] [s] with the force `u` held; return (q1, v1)."""
        raise NotImplementedError

    def wrench_view(self, u) -> tuple[list[str], np.ndarray, np.ndarray]:
        """(frames, forces (k, 3) [N], torques (k, 3) [N m]) of the actuated bodies."""
        raise NotImplementedError

    def energies(self, q, v) -> dict[str, float]:
        """Energy labels -> values [J] for ``/<plant>/energy``."""
        raise NotImplementedError

    def live_change(self, scenario) -> None:
        """A live (non-read-only) scenario field changed; the model itself cannot change."""

    def _on_set_parameters(self, params) -> SetParametersResult:
        changes = [p for p in params if p.name in self.flat]
        if not changes:
            return SetParametersResult(successful=True)
        try:
            scenario = rebuild_scenario(self.flat, changes)
        except ValueError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        for p in changes:
            self.flat[p.name] = p.value
        self.live_change(scenario)
        return SetParametersResult(successful=True)

    # -- callbacks ----------------------------------------------------------------------
    def _clock_callback(self, msg: Clock) -> None:
        t_ns = codecs.clock_from_msg(msg)
        if self.t_ns is None:
            self.t_ns = t_ns
            self._publish_when_matched()
            return
        if self.gate_timer is not None:
            # Still waiting for the first state's readers (realtime keeps ticking): the first
            # state goes out at the first tick once they are matched, then integration
            # follows the clock from there.
            return
        if t_ns == self.t_ns:
            # The clock resends a stalled tick 0 in case /clock was lost; this plant has it
            # (and has published, or will once its writers are matched): nothing to repeat,
            # a second state would be a duplicate in the recording.
            return
        if t_ns < self.t_ns:
            self.get_logger().warning(f'/clock went back to {t_ns} ns; ignored')
            return
        if self.mode == 'realtime':
            self._step_to(t_ns)
            return
        self.pending_ns = t_ns
        self._try_step()

    def _control_callback(self, msg: JointState) -> None:
        stamp_ns, names, effort = codecs.control_from_msg(msg)
        if names != self.actuated_names:
            raise ValueError(
                f'control names {names[:4]} do not match the actuated coordinates '
                f'{self.actuated_names[:4]}'
            )
        u = np.zeros(self.q.size)
        u[self.actuated] = effort
        self.held = u
        self.held_stamp_ns = stamp_ns
        if self.mode == 'lockstep':
            self._try_step()

    def _writers(self):
        return (self.state_pub, self.wrench_pub, self.energy_pub)

    def _matched(self) -> bool:
        pubs = {p.topic_name: p for p in self._writers()}
        return all(
            topic not in pubs or pubs[topic].get_subscription_count() >= count
            for topic, count in self.wait_matched.items()
        )

    def _publish_when_matched(self) -> None:
        if self._matched():
            self._publish()
            return
        # A wall-clock timer: the node's own clock is sim time, which stands still here.
        self.gate_timer = self.create_timer(
            0.02, self._gate_callback, clock=RclpyClock(clock_type=ClockType.STEADY_TIME)
        )

    def _gate_callback(self) -> None:
        self.gate_polls = getattr(self, 'gate_polls', 0) + 1
        if self.gate_polls % 100 == 0:  # every 2 s
            counts = {p.topic_name: p.get_subscription_count() for p in self._writers()}
            self.get_logger().warning(f'waiting for readers: matched {counts}, required '
                                      f'{self.wait_matched}')  # fmt: skip
        if self._matched() and self.gate_timer is not None:
            self.destroy_timer(self.gate_timer)
            self.gate_timer = None
            self._publish()

    def _try_step(self) -> None:
        answered = not self.controlled or self.held_stamp_ns == self.t_ns
        if self.pending_ns is not None and answered:
            self._step_to(self.pending_ns)

    def _step_to(self, t1_ns: int) -> None:
        u = self.held
        self.q, self.v = self.advance(u, self.t_ns * 1e-9, t1_ns * 1e-9, self.q, self.v)
        self.applied = u
        self.t_ns = t1_ns
        self.pending_ns = None
        self._publish()

    def _publish(self) -> None:
        t = self.t_ns
        frames, forces, torques = self.wrench_view(self.applied)
        messages = [
            (self.state_pub, codecs.state_msg(self.names, self.q, self.v, self.applied, t))
        ]
        messages += [(self.wrench_pub, m) for m in codecs.wrench_msgs(frames, forces, torques, t)]
        messages.append((self.energy_pub, codecs.energy_msg(t, self.energies(self.q, self.v))))
        # State first: it releases the controller (the critical path of a lockstep tick);
        # the diagnostics go out while the controller works.
        for pub, message in messages:
            pub.publish(message)

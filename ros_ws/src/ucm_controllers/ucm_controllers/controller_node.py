"""Controller node base: one control message per state, stamped like the state.

Wiring only: parameters are read once at construction (the configure step) into a
`Scenario` (`ucm_plants.node_params`, the same schema and validation as YAML scenarios; an
empty configuration is rejected); the pure law ``u = law(t, q, v)`` comes from the subclass;
``/<plant>/state`` in, ``/<plant>/control`` out with ``name`` = the actuated coordinates and
``effort`` = u on them. A repeated state stamp (the clock resent tick 0) repeats the last
control instead of answering twice. Live gains: a set of a non-read-only scenario field
(``control.h_star``, ``control.alpha0``) is validated as a scenario and takes effect from the
next state.
"""

from __future__ import annotations

import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock as RclpyClock
from rclpy.clock_type import ClockType
from rclpy.node import Node
from sensor_msgs.msg import JointState

from ucm_msgs_py import codecs, qos, topics
from ucm_plants.node_params import (
    declare_scenario_parameters,
    declare_wait_matched,
    lockstep_qos,
    rebuild_scenario,
)


class ControllerNode(Node):
    """Base of every controller node; subclasses set `plant` and implement `make_law`."""

    plant = ''

    def __init__(self, node_name: str, **node_kwargs):
        super().__init__(node_name, **node_kwargs)
        self.wait_matched = declare_wait_matched(self)
        self.flat = declare_scenario_parameters(self, self.plant)
        self.scenario = rebuild_scenario(self.flat, [])
        self.law = self.make_law(self.scenario)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        names = list(self.scenario.coordinate_names)
        self.actuated = np.asarray(self.scenario.actuated, dtype=int)
        self.actuated_names = [names[i] for i in self.actuated]
        self.last_stamp_ns = -1
        self.last_control = None
        self.control_pub = self.create_publisher(
            JointState, topics.control_topic(self.plant), lockstep_qos(qos.CONTROL_QOS)
        )
        self.create_subscription(
            JointState,
            topics.state_topic(self.plant),
            self._state_callback,
            lockstep_qos(qos.STATE_QOS),
        )
        self.gated: list[JointState] = []
        self.gate_timer = None

    def _on_set_parameters(self, params) -> SetParametersResult:
        """Live gains (the schema's non-read-only fields, e.g. ``control.h_star``): validate
        the changed scenario like a YAML one and switch to its law from the next state on."""
        changes = [p for p in params if p.name in self.flat]
        if not changes:
            return SetParametersResult(successful=True)
        try:
            scenario = rebuild_scenario(self.flat, changes)
            law = self.make_law(scenario)
        except ValueError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        for p in changes:
            self.flat[p.name] = p.value
        self.scenario, self.law = scenario, law
        self.get_logger().info(
            'law updated: ' + ', '.join(f'{p.name} = {p.value}' for p in changes)
        )
        return SetParametersResult(successful=True)

    def make_law(self, scenario):
        """Return the pure law ``u = law(t [s], q, v) -> ndarray (n,)``."""
        raise NotImplementedError

    def _matched(self) -> bool:
        count = self.wait_matched.get(self.control_pub.topic_name, 0)
        return self.control_pub.get_subscription_count() >= count

    def _gate_callback(self) -> None:
        self.gate_polls = getattr(self, 'gate_polls', 0) + 1
        if self.gate_polls % 100 == 0:  # every 2 s
            self.get_logger().warning(
                f'waiting for readers of {self.control_pub.topic_name}: '
                f'{self.control_pub.get_subscription_count()} matched, '
                f'{self.wait_matched.get(self.control_pub.topic_name, 0)} required'
            )
        if self._matched() and self.gate_timer is not None:
            self.destroy_timer(self.gate_timer)
            self.gate_timer = None
            for msg in self.gated:
                self._answer(msg)
            self.gated = []

    def _state_callback(self, msg: JointState) -> None:
        # Until the control publisher is matched with every reader, hold the states back.
        if self.gate_timer is not None or (self.last_stamp_ns < 0 and not self._matched()):
            self.gated.append(msg)
            if self.gate_timer is None:
                self.gate_timer = self.create_timer(
                    0.02, self._gate_callback, clock=RclpyClock(clock_type=ClockType.STEADY_TIME)
                )
            return
        self._answer(msg)

    def _answer(self, msg: JointState) -> None:
        stamp_ns, q, v, _ = codecs.state_from_msg(msg)
        if stamp_ns == self.last_stamp_ns and self.last_control is not None:
            self.control_pub.publish(self.last_control)
            return
        u = self.law(stamp_ns * 1e-9, q, v)
        control = codecs.control_msg(self.actuated_names, u[self.actuated], stamp_ns)
        self.control_pub.publish(control)
        self.last_stamp_ns, self.last_control = stamp_ns, control

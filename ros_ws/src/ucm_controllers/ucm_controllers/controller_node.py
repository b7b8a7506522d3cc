"""The controller node, one class for every controller: one answer per state.

Wiring only: parameters are read once at construction (the configure step) into a
`Scenario` (`ucm_nodes.params`: the plant's schema and validation, an empty configuration
refused); the pure law ``u = scenario.law(t, q, v)`` and the outputs (for a batch of one
sample) come from the plant's registry entry (`ucm_dynamics.plants`). ``/<plant>/state``
in; out, per state and stamped like it:

- ``/<plant>/control``: ``name`` = the actuated coordinates, ``effort`` = u on them (the
  exact generalised force the plant applies, one atomic message);
- ``/<plant>/wrench``: one WrenchStamped per actuated body (the physical view of u);
- ``/<controller>/<diagnostic>`` (e.g. ``constraint_error``) when the plant defines it.

A state whose ``header.frame_id`` is not this run's ``run_id`` (`ucm_nodes.isolation`) stops
the node with one line naming the topic; it is never answered. A repeated state stamp (the
clock resent tick 0) repeats the last control instead of answering twice. Live gains: a set
of a non-read-only scenario field (``control.h_star``) is validated as a scenario and takes
effect from the next state; the accepted change goes out on ``/<controller>/parameter_changes``
stamped with that state's time (`ucm_nodes.params.LiveChanges`: the plant's views follow it
and the recording keeps it).
"""

from __future__ import annotations

from collections.abc import Iterator

from geometry_msgs.msg import WrenchStamped
import numpy as np
from rcl_interfaces.msg import SetParametersResult
from sensor_msgs.msg import JointState

from ucm_dynamics import plants
from ucm_dynamics.scenarios import controller_spec
from ucm_msgs_py import cdr, qos, topics
from ucm_msgs_py.run_encoders import ControllerEncoders
from ucm_nodes.gate import MatchGate
from ucm_nodes.halt import HaltingNode
from ucm_nodes.isolation import check_run_id, declare_history_depth, declare_run_id, with_depth
from ucm_nodes.main import run_node
from ucm_nodes.params import (
    LiveChanges,
    declare_scenario_parameters,
    declare_wait_matched,
    rebuild_scenario,
)
from ucm_nodes.simtime import follow_sim_time


class ControllerNode(HaltingNode):
    """The node of the controller of law `law` of plant `plant` (None: the generic
    controller of a written objective learns its plant from the ``plant`` parameter)."""

    def __init__(self, plant: str | None, law: str, **node_kwargs):
        self.controller = controller_spec(plant, law)
        super().__init__(self.controller.node, **node_kwargs)
        if plant is None:
            plant = str(self.declare_parameter('plant', '').value)
            self.undeclare_parameter('plant')  # declared again with the plant's schema
            plants.get(plant)  # one line naming `plant` when it is not one
        self.plant, self.law_name = plant, law
        wait_matched = declare_wait_matched(self)
        self.run_id = declare_run_id(self)
        depth = declare_history_depth(self)
        self.flat = declare_scenario_parameters(self, plant)
        self.scenario = self._checked(rebuild_scenario(self.flat))
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.actuated = np.asarray(self.scenario.actuated, dtype=int)
        self.actuated_names = self.scenario.actuated_names
        self.last_stamp_ns = -1
        self.last_messages: list = []
        period = self.scenario.control_period
        self.period_ns = round(period * 1e9) if period else 0
        self.changes = LiveChanges(self, self.flat, self.run_id, self._next_stamp_ns)
        # In: the state's raw bytes decoded in place; out: CDR bytes from arrays
        # (`ucm_msgs_py.run_encoders`: rclpy messages cost ~0.2 ms each here).
        self.state_decoder = cdr.Decoder(cdr.JOINT_STATE)
        self.encoders = ControllerEncoders(self.actuated_names, self.run_id)
        # Relative names (topics.relative): the node's namespace moves them.
        control, wrench = topics.control_topic(plant), topics.wrench_topic(plant)
        self.control_pub = self.create_publisher(
            JointState, topics.relative(control), qos.offered_qos(control, depth)
        )
        self.wrench_pub = self.create_publisher(
            WrenchStamped, topics.relative(wrench), qos.offered_qos(wrench, depth)
        )
        self.diagnostic_pubs = {}
        for suffix in self.controller.diagnostics:
            topic = topics.diagnostic_topic(self.controller.node, suffix)
            self.diagnostic_pubs[suffix] = self.create_publisher(
                JointState, topics.relative(topic), qos.offered_qos(topic, depth)
            )
        writers = [
            self.control_pub,
            self.wrench_pub,
            *self.diagnostic_pubs.values(),
            self.changes.publisher,
        ]
        self.gate = MatchGate(self, writers, wait_matched)
        self.state_topic = self.resolve_topic_name(topics.relative(topics.state_topic(plant)))
        self.create_subscription(
            JointState,
            self.state_topic,
            self._state_callback,
            with_depth(qos.LOCKSTEP_STATE_QOS, depth),
            raw=True,
        )

    def _checked(self, scenario):
        law = scenario.data['control']['law']
        if law != self.law_name:
            raise ValueError(f'`control.law` must be {self.law_name!r} for this node, got {law!r}')
        return scenario

    def _on_set_parameters(self, params) -> SetParametersResult:
        """Live gains (the schema's non-read-only fields, e.g. ``control.h_star``): validate
        the changed scenario like a YAML one and switch to its law from the next state on."""
        changes = [p for p in params if p.name in self.flat]
        if not changes:
            return SetParametersResult(successful=True)
        try:
            scenario = self._checked(rebuild_scenario(self.flat, changes))
        except ValueError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        for p in changes:
            self.flat[p.name] = p.value
        self.scenario = scenario
        self.get_logger().info(
            'law updated: ' + ', '.join(f'{p.name} = {p.value}' for p in changes)
        )
        return SetParametersResult(successful=True)

    def _next_stamp_ns(self) -> int:
        """The stamp of the next state this node answers (a live change governs from it)."""
        return 0 if self.last_stamp_ns < 0 else self.last_stamp_ns + self.period_ns

    def _state_callback(self, data: bytes) -> None:
        state = self.state_decoder.decode(data)
        check_run_id(self.state_topic, state.frame_id, self.run_id)  # never answered
        # Until every writer is matched with its readers, the answers are held back.
        self.gate.run(lambda: self._answer(state))

    def _answer(self, state: cdr.JointStateSample) -> None:
        stamp_ns, q, v = state.stamp_ns, np.array(state.position), np.array(state.velocity)
        if stamp_ns < self.last_stamp_ns:  # the sim was reset: nothing held is valid
            self.get_logger().info(f'reset: state at t = {stamp_ns * 1e-9:.9g} s')
            self.last_stamp_ns, self.last_messages = -1, []
        if stamp_ns == self.last_stamp_ns and self.last_messages:
            for pub, message in self.last_messages:  # a repeated state: the same answer
                pub.publish(message)
            return
        self.last_stamp_ns, self.last_messages = stamp_ns, []
        for pub, message in self.messages(stamp_ns, q, v):
            pub.publish(message)  # each as soon as it is encoded: the control first
            self.last_messages.append((pub, message))
        follow_sim_time(self, stamp_ns)  # after the answer: off the loop's critical path

    def messages(self, stamp_ns: int, q: np.ndarray, v: np.ndarray) -> Iterator[tuple]:
        """``(publisher, message)`` pairs answering the state (t, q, v): the control first
        (it releases the plant, so it is yielded before the outputs are computed), then the
        plant's controller outputs for a batch of one sample (`ucm_dynamics.outputs.Outputs`;
        `ucm_bringup.embedded.sample_messages` writes the same)."""
        sc, out, t = self.scenario, self.scenario.spec.outputs, stamp_ns * 1e-9
        u = np.asarray(sc.law(t, q, v), dtype=float)
        enc = self.encoders
        yield self.control_pub, enc.control(stamp_ns, u[self.actuated])
        frames, forces, torques = out.wrenches(sc, u[None])
        for message in enc.wrenches(stamp_ns, frames, forces[0], torques[0]):
            yield self.wrench_pub, message
        diagnostics = out.diagnostics(sc, np.array([t]), q[None], v[None])
        for suffix, (names, pos, vel) in diagnostics.items():
            yield self.diagnostic_pubs[suffix], enc.diagnostic(stamp_ns, names, pos[0], vel[0])


def controller_main(plant: str, law: str, args: list[str] | None = None) -> int:
    """``python -m ucm_controllers.<node> --ros-args --params-file F.yaml``."""
    node = plants.get(plant).controllers[law].node
    return run_node(node, lambda: ControllerNode(plant, law), args)

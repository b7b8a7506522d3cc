"""What keeps one run's nodes to their own run: the run id and bounded writer histories.

Run id (docs/messages.md, "Run id"). `ucm run` gives every run a fresh id (``ucm-`` + 12 hex
digits, `ucm_bringup.run_metadata.new_run_id`) and hands it to every node as the ``run_id``
parameter. Nodes write it to ``header.frame_id`` of every JointState they publish (state,
control, energy, diagnostics) and refuse, with `ForeignMessageError`, a message on a topic they act
on whose ``frame_id`` is another: the plant a control, the controller a state, the clock a
tick report. A node started by hand has ``run_id`` ``''`` and talks to nodes with ``''``.

History depth. Every reliable writer keeps its last ``depth`` samples (transient-local ones for
the whole run): 10 000 states of 101 coordinates are 35 MB, of 10^5 coordinates 24 GB. The
launcher sizes ``history_depth`` to what the protocol can have in flight (lockstep: a few
recorder windows; docs/reliability.md) and the node builds its profiles with `with_depth`.
"""

from __future__ import annotations

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.qos import QoSProfile

from ucm_msgs_py import qos


class ForeignMessageError(RuntimeError):
    """A message that does not belong to this run; it is never applied."""


def declare_run_id(node: Node) -> str:
    """Declare the ``run_id`` parameter (string, ``''`` = a node started by hand)."""
    return node.declare_parameter(
        'run_id',
        '',
        ParameterDescriptor(
            description="this run's id: written to header.frame_id, required of what comes in"
        ),
    ).value


def check_run_id(topic: str, got: str, expected: str, stamp_ns: int | None = None) -> None:
    """Raise `ForeignMessageError` naming `topic` unless ``header.frame_id`` `got` is
    `expected`."""
    if got == expected:
        return
    at = '' if stamp_ns is None else f' (stamp {stamp_ns} ns)'
    raise ForeignMessageError(
        f'{topic}{at}: a message of another run: `header.frame_id` is {got!r}, this run is '
        f'{expected!r} (another ucm run or node on this ROS_DOMAIN_ID?); not applied'
    )


def declare_history_depth(node: Node) -> int:
    """Declare ``history_depth`` (samples kept per reliable writer; default the lossless
    depth of `ucm_msgs_py.qos`); ValueError unless it is a positive integer."""
    depth = node.declare_parameter(
        'history_depth',
        qos.LOSSLESS_DEPTH,
        ParameterDescriptor(description='samples kept per reliable writer (memory bound)'),
    ).value
    if not isinstance(depth, int) or depth < 1:
        raise ValueError(f'`history_depth` must be a positive integer, got {depth!r}')
    return depth


def with_depth(profile: QoSProfile, depth: int) -> QoSProfile:
    """`profile` with its history depth set to `depth` (`ucm_msgs_py.qos.with_depth`)."""
    return qos.with_depth(profile, depth)

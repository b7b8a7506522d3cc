"""Scenario parameters of a node: declared from its plant's schema, read once, validated.

Plant and controller nodes of one run read the same flat, dotted parameters
(``<plant>.n``, ``control.*``, ... as `Scenario.to_ros_params` writes them) and build
the same `Scenario` with `ucm_dynamics.scenarios.from_ros_params`, so a node accepts exactly
what a YAML scenario accepts. Descriptors carry the schema's description with its unit and
its range; structural fields (sizes, kinds, the integrator) are read-only. The ``plant``
parameter is required: a node started without it (an empty configuration) is refused.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import ParameterException
from rclpy.node import Node

if TYPE_CHECKING:
    from ucm_dynamics import scenarios
    from ucm_dynamics.scenarios.schema import Field

_INT_MAX = 2**63 - 1
# Kinds whose ROS type depends on the value (a scalar or a list).
_DYNAMIC_KINDS = ('floats', 'ints')


def _scenarios():
    """The scenarios package, imported on first use: it loads the dynamics (numba, scipy:
    seconds per process), which the sim clock, needing only `parse_counts`, never does."""
    from ucm_dynamics import scenarios

    return scenarios


def descriptor_for(field: Field) -> ParameterDescriptor:
    """The ROS descriptor of one schema field: description [unit], range, read_only."""
    unit = f' [{field.unit}]' if field.unit else ''
    choices = f' (one of {", ".join(field.choices)})' if field.choices else ''
    desc = ParameterDescriptor(
        description=f'{field.description}{unit}{choices}', read_only=field.read_only
    )
    if field.kind in _DYNAMIC_KINDS:
        desc.dynamic_typing = True
    elif field.kind == 'int' and (math.isfinite(field.lo) or math.isfinite(field.hi)):
        lo = int(field.lo) if math.isfinite(field.lo) else -_INT_MAX
        hi = int(field.hi) if math.isfinite(field.hi) else _INT_MAX
        desc.integer_range = [IntegerRange(from_value=lo, to_value=hi, step=1)]
    elif field.kind in ('float', 'optional_float') and (
        math.isfinite(field.lo) or math.isfinite(field.hi)
    ):
        # float() on both ends: an int bound would be stored as a denormal by the message
        lo = float(field.lo) if math.isfinite(field.lo) else -math.inf
        hi = float(field.hi) if math.isfinite(field.hi) else math.inf
        desc.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
    return desc


def _ros_default(field: Field):
    """The declared default: '' for the required ``plant``, None (unset, any type) for
    scalar-or-list kinds, else the schema default in its ROS form."""
    if field.name == 'plant':
        return ''
    if field.kind in _DYNAMIC_KINDS:
        return None
    value = _scenarios().ros_value(field, field.default)
    return [''] if value == [] else value  # rclpy cannot type an empty list


def declare_scenario_parameters(node: Node, plant: str) -> dict:
    """Declare every schema field of `plant` on `node`; return the flat values that are set.

    Raises
    ------
    ValueError
        One line naming the parameter, if a given value has the wrong type or is out of
        range, if ``plant`` is not given (an empty configuration), or names another plant.
    """
    flat = {}
    for field in _scenarios().ros_parameter_specs(plant):
        try:
            value = node.declare_parameter(
                field.name, _ros_default(field), descriptor_for(field)
            ).value
        except ParameterException as exc:
            raise ValueError(f'`{field.name}`: {one_line(exc)}') from None
        if value is None:
            continue
        flat[field.name] = list(value) if isinstance(value, list | tuple) else value
    if not flat.get('plant'):
        raise ValueError(
            'empty configuration: parameter `plant` is not set (pass --params-file with the '
            'file `ucm run` or `ucm show --ros-params` writes)'
        )
    if flat['plant'] != plant:
        raise ValueError(f'`plant` must be {plant!r} for this node, got {flat["plant"]!r}')
    return flat


def rebuild_scenario(flat: dict, params=()) -> scenarios.Scenario:
    """The scenario of `flat` with the rclpy `params` applied (for on-set callbacks).

    Raises a one-line ValueError when the result fails the scenario validation, so a live
    change is checked exactly like a YAML scenario.
    """
    changed = dict(flat)
    for param in params:
        if param.name in changed:
            value = param.value
            changed[param.name] = list(value) if isinstance(value, list | tuple) else value
    try:
        return _scenarios().from_ros_params(changed)
    except ValueError as exc:
        raise ValueError(one_line(exc)) from None


def one_line(exc: Exception) -> str:
    return ' '.join(str(exc).split())


def parse_counts(entries: list[str], what: str) -> dict[str, int]:
    """Parse ``['topic=count', ...]`` (one-line ValueError naming parameter `what`).

    A topic may be relative (``<plant>/state``, resolved in the node's namespace by the
    node) or absolute (``/clock``).
    """
    out = {}
    for entry in (e for e in entries if e):
        topic, sep, count = entry.rpartition('=')
        if not sep or not topic.strip('/') or not count.isdigit():
            raise ValueError(f'`{what}` entries must be "topic=count", got {entry!r}')
        out[topic] = int(count)
    return out


def declare_wait_matched(node: Node) -> dict[str, int]:
    """Declare ``wait_matched`` (``'/topic=count'`` entries) and parse it.

    A node publishes its first message only once each listed publisher of its own has that
    many *matched* subscriptions (DDS matching, not graph discovery), so that the first
    tick reaches every reader, the recorder included (docs/ros_graph.md, "Start").
    """
    entries = node.declare_parameter(
        'wait_matched',
        [''],
        ParameterDescriptor(
            description="'topic=count': matched subscribers required before the first message"
        ),
    ).value
    return parse_counts(entries, 'wait_matched')


def flatten_changes(changes: dict) -> tuple[list[str], list[float]]:
    """``{name: value}`` of live changes as JointState ``name`` / ``position`` entries: a
    float, or one entry ``name[i]`` per item of a list (the live fields are float-valued)."""
    names, values = [], []
    for name, value in changes.items():
        if isinstance(value, list | tuple):
            names += [f'{name}[{i}]' for i in range(len(value))]
            values += [float(v) for v in value]
        else:
            names.append(name)
            values.append(float(value))
    return names, values


def group_changes(names: list[str], values) -> dict:
    """The inverse of `flatten_changes`: ``{name: float or [floats]}``."""
    out: dict = {}
    for name, value in zip(names, values, strict=True):
        base, bracket, _ = name.partition('[')
        if bracket:
            out.setdefault(base, []).append(float(value))
        else:
            out[name] = float(value)
    return out


class LiveChanges:
    """Publishes every live scenario parameter change `node` accepted on
    ``<node>/parameter_changes`` (docs/messages.md, "Live parameter changes"), so that a
    recording knows which gains and targets were in force when.

    One JointState per accepted set: ``name`` = the dotted parameters (`flatten_changes`),
    ``position`` = their new values, ``header.stamp`` = ``since_ns()``, the sim time from
    which they govern (the next state the node handles), ``header.frame_id`` = the run id.
    It is sent from rclpy's post-set callback: only changes every on-set callback accepted.
    """

    def __init__(self, node: Node, flat: dict, run_id: str, since_ns) -> None:
        from sensor_msgs.msg import JointState

        from ucm_msgs_py import qos, topics
        from ucm_msgs_py.run_encoders import NamedEncoders

        topic = topics.parameter_changes_topic(node.get_name())
        self.flat, self.since_ns = flat, since_ns
        self.encoders = NamedEncoders(run_id)
        self.publisher = node.create_publisher(
            JointState, topics.relative(topic), qos.offered_qos(topic)
        )
        node.add_post_set_parameters_callback(self._post_set)

    def _post_set(self, params) -> None:
        changes = {p.name: p.value for p in params if p.name in self.flat}
        if changes:
            names, values = flatten_changes(changes)
            self.publisher.publish(self.encoders(names).encode(self.since_ns(), values))

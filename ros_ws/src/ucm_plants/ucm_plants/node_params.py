"""Scenario parameters of a node: declared from the scenario schema, read once, validated.

Plant and controller nodes of one run read the same flat, dotted parameters
(``lattice.n``, ``control.h_star``, ... as `Scenario.to_ros_params` writes them) and build
the same `Scenario` with `ucm_dynamics.scenarios.from_ros_params`, so a node accepts exactly
what a YAML scenario accepts. Descriptors carry the schema's description with its unit and
its range; structural fields (sizes, kinds, the integrator) are read-only.
"""

from __future__ import annotations

import math

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
)
from rclpy.node import Node

from ucm_dynamics import scenarios

_INT_MAX = 2**63 - 1
# Schema kinds that accept a scalar or a list (or a map in YAML): typed at run time.
_DYNAMIC_KINDS = ('floats', 'ints')


def descriptor_for(field) -> ParameterDescriptor:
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
        lo = field.lo if math.isfinite(field.lo) else -math.inf
        hi = field.hi if math.isfinite(field.hi) else math.inf
        desc.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
    return desc


def _ros_default(field):
    if field.kind in _DYNAMIC_KINDS:
        return None
    if field.kind == 'optional_float':
        return 0.0 if field.default is None else float(field.default)
    if field.kind == 'float':
        return float(field.default)
    return field.default


def declare_scenario_parameters(node: Node, plant: str) -> dict:
    """Declare every schema field of `plant` on `node`; return the flat values that are set.

    Raises
    ------
    ValueError
        One line naming the parameter, if a given value has the wrong type or is out of
        range, or if no scenario parameter was given at all (empty configuration).
    """
    flat = {}
    given_arrays = 0
    for field in scenarios.ros_parameter_specs(plant):
        try:
            value = node.declare_parameter(
                field.name, _ros_default(field), descriptor_for(field)
            ).value
        except (InvalidParameterTypeException, InvalidParameterValueException) as exc:
            raise ValueError(f'`{field.name}`: {_one_line(exc)}') from None
        except ParameterException as exc:
            raise ValueError(f'`{field.name}`: {_one_line(exc)}') from None
        if value is None:
            continue
        if field.kind in _DYNAMIC_KINDS:
            given_arrays += 1
        flat[field.name] = list(value) if isinstance(value, list | tuple) else value
    if given_arrays == 0:
        raise ValueError(
            'empty configuration: no scenario parameters given (pass --params-file with the '
            'file `ucm run` writes, or Scenario.to_ros_params())'
        )
    return flat


def scenario_from_node(node: Node, plant: str) -> scenarios.Scenario:
    """Declare, read and validate the scenario parameters of `node` (one-line ValueError)."""
    flat = declare_scenario_parameters(node, plant)
    try:
        return scenarios.from_ros_params(flat)
    except ValueError as exc:
        raise ValueError(_one_line(exc)) from None


def rebuild_scenario(flat: dict, params) -> scenarios.Scenario:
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
        return scenarios.from_ros_params(changed)
    except ValueError as exc:
        raise ValueError(_one_line(exc)) from None


def _one_line(exc: Exception) -> str:
    return ' '.join(str(exc).split())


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
            description="'/topic=count': matched subscribers required before the first message"
        ),
    ).value
    out = {}
    for entry in (e for e in entries if e):
        topic, sep, count = entry.rpartition('=')
        if not sep or not topic.startswith('/') or not count.isdigit():
            raise ValueError(f'`wait_matched` entries must be "/topic=count", got {entry!r}')
        out[topic] = int(count)
    return out


def lockstep_qos(profile):
    """`profile` with TRANSIENT_LOCAL durability, for the barrier's own writers and readers.

    Why: after a crash, a dead node's endpoints stay in DDS discovery until their lease
    expires (~20 s), so "enough matched readers" can be satisfied by a dead reader while the
    real one has not matched yet; a volatile writer would then drop tick 0 for it and the
    lockstep barrier would stall. A transient-local writer hands its history to a reader that
    matches late, exactly once. (Volatile readers such as the recorder still match; the
    writer keeps the history for reliability anyway, so it costs no extra memory.)
    """
    from rclpy.qos import DurabilityPolicy, QoSProfile

    return QoSProfile(
        history=profile.history,
        depth=profile.depth,
        reliability=profile.reliability,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )

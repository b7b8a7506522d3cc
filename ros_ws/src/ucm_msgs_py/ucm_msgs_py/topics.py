"""Topic names and the message type each topic carries (DESIGN.md, "Data flow of one run").

The functions return absolute names. A namespace prefix (``/robot1``) may precede the plant
or controller name; ``/clock`` is never namespaced because rclpy's time source always reads
``/clock``. The nodes create their endpoints with the *relative* form (`relative`:
``lattice/state``, ``~/pause``, ``ucm/record/progress``), so a node started with
``--ros-args -r __ns:=/robot1`` (or ``ucm run --namespace robot1``) publishes
``/robot1/lattice/state`` and a whole run moves with its namespace (docs/ros_graph.md,
"Namespaces").

=============================================  ===================================
topic                                          type
=============================================  ===================================
``/clock``                                     ``rosgraph_msgs/msg/Clock``
``[/ns]/<plant>/state``                        ``sensor_msgs/msg/JointState``
``[/ns]/<plant>/control``                      ``sensor_msgs/msg/JointState``
``[/ns]/<plant>/wrench``                       ``geometry_msgs/msg/WrenchStamped``
``[/ns]/<plant>/energy``                       ``sensor_msgs/msg/JointState``
``[/ns]/<plant>/markers``                      ``visualization_msgs/msg/MarkerArray``
``[/ns]/<controller>/constraint_error``        ``sensor_msgs/msg/JointState``
``[/ns]/<node>/parameter_changes``              ``sensor_msgs/msg/JointState``
=============================================  ===================================
"""

from __future__ import annotations

import re

CLOCK = '/clock'

CLOCK_TYPE = 'rosgraph_msgs/msg/Clock'
JOINT_STATE_TYPE = 'sensor_msgs/msg/JointState'
WRENCH_TYPE = 'geometry_msgs/msg/WrenchStamped'
MARKERS_TYPE = 'visualization_msgs/msg/MarkerArray'

# The last name component of a per-plant or per-controller topic -> its message type.
SUFFIX_TYPES: dict[str, str] = {
    'state': JOINT_STATE_TYPE,
    'control': JOINT_STATE_TYPE,
    'wrench': WRENCH_TYPE,
    'energy': JOINT_STATE_TYPE,
    'constraint_error': JOINT_STATE_TYPE,
    'markers': MARKERS_TYPE,
    'parameter_changes': JOINT_STATE_TYPE,
}

# Service that asks the recorder to finalise its file and exit (std_srvs/srv/Trigger);
# relative: ``/ucm/record/stop`` in the root namespace, ``/robot1/ucm/record/stop`` in
# ``/robot1``.
RECORD_STOP_SERVICE = 'ucm/record/stop'
# The recorder's flow-control report (rosgraph_msgs/Clock): every state and control message
# stamped up to this sim time has been received. A lockstep clock that must never outrun the
# recorder keeps tick k within a window of this stamp (BARRIER_QOS). Relative, like the stop
# service: clock and recorder of one run share a namespace.
RECORD_PROGRESS = 'ucm/record/progress'
# The recorder's per-topic report (diagnostic_msgs/DiagnosticStatus, `codecs.latest_msg`,
# BARRIER_QOS): the latest stamp received of each state and control topic, and the resets
# seen. A lockstep clock with a recorder reads its plants' and controllers' progress here
# instead of their messages (one delivery per plant and tick less); sent when it changed
# and at least every `LATEST_HEARTBEAT` s (a silent recorder is told from a silent plant).
RECORD_LATEST = 'ucm/record/latest'
LATEST_HEARTBEAT = 0.1


def run_scoped(run_id: str, name: str) -> str:
    """`name` qualified by the run id: ``'<run_id>/<name>'`` (`name` itself for run id ``''``).

    The ``header.frame_id`` of a wrench (``ucm-0123456789ab/m75``) and the ``ns`` of a marker
    (``ucm-0123456789ab/masses``) (docs/messages.md, "Run id"): their ``frame_id`` carries no
    run id of its own (the body, or Foxglove's display frame ``world``).
    """
    return f'{run_id}/{name}' if run_id else name


def run_id_of_scoped(scoped: str) -> str:
    """The run id of a `run_scoped` name (``''`` for a name without one)."""
    return scoped.rpartition('/')[0]


# The sim clock's reset marker (rosgraph_msgs/Clock, BARRIER_QOS): published when the clock
# is reset to t = 0 (``~/reset``), stamped with the time the next tick would have had; the
# recorder records it and continues its log time from there (docs/ros_graph.md, "Sim
# control"). Relative: clock and recorder of one run share a namespace.
SIM_RESET = 'ucm/sim/reset'

_TOKEN = re.compile(r'^[A-Za-z][A-Za-z0-9_]*$')


def _validate_token(value: str, what: str) -> None:
    if not isinstance(value, str) or not _TOKEN.match(value):
        raise ValueError(
            f'`{what}` must be a ROS name token (a letter, then letters, digits or _), '
            f'got {value!r}'
        )


def _prefix(namespace: str) -> str:
    """Normalise a namespace to '' or '/a/b' (no trailing slash)."""
    if namespace in ('', '/'):
        return ''
    parts = namespace.strip('/').split('/')
    for part in parts:
        _validate_token(part, 'namespace')
    return '/' + '/'.join(parts)


def normalise_namespace(namespace: str) -> str:
    """``'robot1'``, ``'/robot1/'`` -> ``'/robot1'``; ``''`` and ``'/'`` -> ``''``.

    Raises ValueError naming `namespace` unless every component is a ROS name token.
    """
    return _prefix(namespace)


def relative(topic: str, namespace: str = '') -> str:
    """`topic` as a node in `namespace` names it: relative to the namespace, no leading /.

    ``/clock`` (global) and names outside `namespace` stay absolute.

    Examples
    --------
    >>> relative('/lattice/state')
    'lattice/state'
    >>> relative('/robot1/lattice/state', '/robot1')
    'lattice/state'
    >>> relative('/clock', '/robot1')
    '/clock'
    """
    if topic == CLOCK:
        return topic
    prefix = _prefix(namespace)
    if prefix and not topic.startswith(prefix + '/'):
        return topic
    return topic[len(prefix) :].lstrip('/')


def split_namespace(topic: str) -> tuple[str, str]:
    """``'/robot1/lattice/state'`` -> ``('/robot1', '/lattice/state')``: the namespace of a
    ``[/ns]/<owner>/<suffix>`` topic and its name without it (``('', topic)`` for none)."""
    parts = topic.strip('/').split('/')
    if len(parts) <= 2:
        return '', topic
    return '/' + '/'.join(parts[:-2]), '/' + '/'.join(parts[-2:])


def _topic(owner: str, suffix: str, namespace: str, what: str) -> str:
    _validate_token(owner, what)
    return f'{_prefix(namespace)}/{owner}/{suffix}'


def state_topic(plant: str, namespace: str = '') -> str:
    """Return ``[/ns]/<plant>/state``: q, q' and the applied control (JointState)."""
    return _topic(plant, 'state', namespace, 'plant')


def control_topic(plant: str, namespace: str = '') -> str:
    """Return ``[/ns]/<plant>/control``: the generalised control force (JointState.effort)."""
    return _topic(plant, 'control', namespace, 'plant')


def wrench_topic(plant: str, namespace: str = '') -> str:
    """Return ``[/ns]/<plant>/wrench``: one WrenchStamped per actuated body per tick."""
    return _topic(plant, 'wrench', namespace, 'plant')


def energy_topic(plant: str, namespace: str = '') -> str:
    """Return ``[/ns]/<plant>/energy``: energies as a named JointState (see codecs)."""
    return _topic(plant, 'energy', namespace, 'plant')


def markers_topic(plant: str, namespace: str = '') -> str:
    """Return ``[/ns]/<plant>/markers``: the 3-D picture (MarkerArray, frame ``world``)."""
    return _topic(plant, 'markers', namespace, 'plant')


def parameter_changes_topic(node: str, namespace: str = '') -> str:
    """Return ``[/ns]/<node>/parameter_changes``: the live parameter changes node `node`
    accepted (JointState: ``name`` = parameters, ``position`` = values, stamp = the sim
    time from which they govern; `ucm_nodes.params.LiveChanges`)."""
    return diagnostic_topic(node, 'parameter_changes', namespace)


def constraint_error_topic(controller: str, namespace: str = '') -> str:
    """Return ``[/ns]/<controller>/constraint_error``: constraint residuals (JointState)."""
    return diagnostic_topic(controller, 'constraint_error', namespace)


def diagnostic_topic(owner: str, suffix: str, namespace: str = '') -> str:
    """Return ``[/ns]/<owner>/<suffix>`` for a diagnostic whose suffix is in `SUFFIX_TYPES`."""
    if suffix not in SUFFIX_TYPES:
        raise ValueError(f'`suffix` must be one of {tuple(SUFFIX_TYPES)}, got {suffix!r}')
    return _topic(owner, suffix, namespace, 'owner')


def plant_topics(plant: str, namespace: str = '') -> list[str]:
    """Return the four topics a plant node publishes, in a fixed order."""
    return [
        state_topic(plant, namespace),
        control_topic(plant, namespace),
        wrench_topic(plant, namespace),
        energy_topic(plant, namespace),
    ]


def type_for_topic(topic: str) -> str | None:
    """Return the conventional message type of `topic`, or None if it follows no convention.

    Examples
    --------
    >>> type_for_topic('/lattice/state')
    'sensor_msgs/msg/JointState'
    >>> type_for_topic('/robot1/gyros/wrench')
    'geometry_msgs/msg/WrenchStamped'
    """
    if topic == CLOCK:
        return CLOCK_TYPE
    parts = topic.strip('/').split('/')
    if len(parts) < 2:
        return None
    return SUFFIX_TYPES.get(parts[-1])

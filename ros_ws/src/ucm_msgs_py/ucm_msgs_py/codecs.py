"""numpy <-> ROS message conversions for every ucm topic (pure functions, bit-exact).

Conventions (DESIGN.md, "Data flow of one run"; docs/messages.md):

- times are integer nanoseconds of sim time; ``header.stamp = (ns // 1e9, ns % 1e9)``;
- ``/<plant>/state``: JointState, ``name`` = generalised coordinates, ``position`` = q,
  ``velocity`` = q', ``effort`` = control force applied over the interval ending at the stamp;
- ``/<plant>/control``: JointState, ``name`` = actuated coordinates, ``effort`` = control;
- ``/<plant>/wrench``: one WrenchStamped per actuated body, ``header.frame_id`` = the body
  scoped by the run id (``<run_id>/<body>``, `ucm_msgs_py.topics.run_scoped`);
- ``/<plant>/energy``: JointState, ``name`` = ``ENERGY_NAMES`` (or any labels), ``position``
  = the energies [J];
- ``/<controller>/constraint_error``: JointState, ``name`` = constraint labels, ``position``
  = residual phi, ``velocity`` = its rate (empty if not available);
- every JointState carries the id of the run that produced it in ``header.frame_id``
  (``run_id``; docs/messages.md, "Run id"): nodes drop or refuse messages of another run.

Every JointState built here fills all three arrays (``position``, ``velocity``, ``effort``)
with one entry per name; the ones a topic does not use carry zeros. The reason is
interoperability: rclpy's CDR serializer reports 4 more bytes than it wrote for every empty
float64[] (its size estimate assumes alignment padding), the extra bytes end up after the
message, and rosbags refuses more than 3 trailing bytes ("CDR message size mismatch").

Arrays enter messages as ``array.array('d')`` built from the raw float64 bytes (one memcpy,
~1 us, instead of a per-element conversion) and leave as numpy copies of those bytes, so a
round trip is bit-exact (NaN payloads and signed zeros included).
"""

from __future__ import annotations

from array import array
from collections.abc import Mapping, Sequence
import struct

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
import numpy as np
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from ucm_msgs_py.topics import run_scoped

_NS = 1_000_000_000
_MAX_STAMP_NS = (2**31 - 1) * _NS + _NS - 1

# The labels of the energy message of a plant, in this order [J].
ENERGY_NAMES = ('kinetic', 'potential', 'total', 'target')

_EMPTY = np.empty(0, dtype=np.float64)


def _check_stamp(stamp_ns: int) -> int:
    stamp = int(stamp_ns)
    if stamp != stamp_ns or not 0 <= stamp <= _MAX_STAMP_NS:
        raise ValueError(
            f'`stamp_ns` must be an integer number of ns in [0, {_MAX_STAMP_NS}], got {stamp_ns!r}'
        )
    return stamp


def stamp_to_time(stamp_ns: int) -> Time:
    """Return a ``builtin_interfaces/Time`` for `stamp_ns` [ns]."""
    sec, nanosec = divmod(_check_stamp(stamp_ns), _NS)
    return Time(sec=sec, nanosec=nanosec)


def time_to_ns(stamp: Time) -> int:
    """Return the integer nanoseconds of a ``builtin_interfaces/Time``."""
    return stamp.sec * _NS + stamp.nanosec


def _set_stamp(header, stamp_ns: int) -> None:
    sec, nanosec = divmod(_check_stamp(stamp_ns), _NS)
    header.stamp.sec = sec
    header.stamp.nanosec = nanosec


def _to_array(values, n: int | None, what: str) -> array:
    """float64 vector -> array('d') through its bytes (bit-exact, one copy)."""
    if values is None:
        return array('d')
    a = np.ascontiguousarray(values, dtype=np.float64)
    if a.ndim != 1:
        raise ValueError(f'`{what}` must be a 1-D array, got shape {a.shape}')
    if n is not None and a.shape[0] != n:
        raise ValueError(f'`{what}` must have one entry per name ({n}), got {a.shape[0]}')
    return array('d', a.tobytes())


def _from_array(values: array) -> np.ndarray:
    """array('d') -> a numpy copy of its bytes (independent of the message)."""
    if len(values) == 0:
        return _EMPTY.copy()
    return np.frombuffer(values, dtype=np.float64).copy()


def _names(names: Sequence[str], what: str = 'names') -> list[str]:
    out = list(names)
    for name in out:
        if not isinstance(name, str):
            raise ValueError(f'`{what}` must be strings, got {type(name).__name__}')
    return out


def state_msg(names: Sequence[str], q, v, effort, stamp_ns: int, run_id: str = '') -> JointState:
    """Build a ``/<plant>/state`` message.

    Parameters
    ----------
    names : sequence of str, length n
        Generalised coordinate names: ``m1`` ... ``mN`` (lattice), ``master``, ``slave1`` ...
        (gyros), ``node<k>.<r|rx|ry|rz|ryz>.<x|y|z>`` (beam); the plant's registry entry
        gives them (`Scenario.coordinate_names`).
    q, v : array_like, shape (n,)
        Generalised positions [m or rad] and velocities [m/s or rad/s].
    effort : array_like, shape (n,), or None
        Control force applied over the interval that ends at `stamp_ns` [N or N m];
        None means no control: zeros.
    stamp_ns : int
        Sim time of the state [ns].
    run_id : str
        The run's id, written to ``header.frame_id`` (docs/messages.md, "Run id").
    """
    name_list = _names(names)
    n = len(name_list)
    msg = JointState()
    _set_stamp(msg.header, stamp_ns)
    msg.header.frame_id = run_id
    msg.name = name_list
    msg.position = _to_array(q, n, 'q')
    msg.velocity = _to_array(v, n, 'v')
    msg.effort = _to_array(np.zeros(n) if effort is None else effort, n, 'effort')
    return msg


def state_from_msg(msg: JointState) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
    """Return ``(stamp_ns, q, v, effort)`` of a state message (effort may be empty)."""
    return (
        time_to_ns(msg.header.stamp),
        _from_array(msg.position),
        _from_array(msg.velocity),
        _from_array(msg.effort),
    )


def control_msg(names: Sequence[str], effort, stamp_ns: int, run_id: str = '') -> JointState:
    """Build a ``/<plant>/control`` message: ``effort`` [N or N m] on the `names` coordinates,
    stamped like the state it answers [ns], ``header.frame_id`` = `run_id`; ``position`` and
    ``velocity`` are zeros."""
    name_list = _names(names)
    n = len(name_list)
    msg = JointState()
    _set_stamp(msg.header, stamp_ns)
    msg.header.frame_id = run_id
    msg.name = name_list
    msg.effort = _to_array(effort, n, 'effort')
    zeros = np.zeros(n)
    msg.position = _to_array(zeros, n, 'position')
    msg.velocity = _to_array(zeros, n, 'velocity')
    return msg


def control_from_msg(msg: JointState) -> tuple[int, list[str], np.ndarray]:
    """Return ``(stamp_ns, names, effort)`` of a control message."""
    return time_to_ns(msg.header.stamp), list(msg.name), _from_array(msg.effort)


def wrench_msgs(
    frames: Sequence[str], forces, torques, stamp_ns: int, run_id: str = ''
) -> list[WrenchStamped]:
    """Build the ``/<plant>/wrench`` messages of one tick, one per actuated body.

    Parameters
    ----------
    frames : sequence of str, length k
        Body names (``'m75'``, ``'slave3'``, ``'node31'``), written to ``header.frame_id``
        scoped by `run_id` (``'ucm-0123456789ab/m75'``, `topics.run_scoped`).
    forces, torques : array_like, shape (k, 3)
        Force [N] and torque [N m] on each body; None means zeros.
    stamp_ns : int
        Sim time [ns].
    run_id : str
        The run's id (``''``: the bare body names).
    """
    frame_list = [run_scoped(run_id, frame) for frame in _names(frames, 'frames')]
    k = len(frame_list)
    f = np.zeros((k, 3)) if forces is None else np.asarray(forces, dtype=np.float64)
    t = np.zeros((k, 3)) if torques is None else np.asarray(torques, dtype=np.float64)
    for arr, what in ((f, 'forces'), (t, 'torques')):
        if arr.shape != (k, 3):
            raise ValueError(f'`{what}` must have shape ({k}, 3), got {arr.shape}')
    sec, nanosec = divmod(_check_stamp(stamp_ns), _NS)
    # .tolist() gives Python floats with the same bits as the float64 entries.
    f_rows, t_rows = f.tolist(), t.tolist()
    out = []
    for frame, (fx, fy, fz), (tx, ty, tz) in zip(frame_list, f_rows, t_rows, strict=True):
        msg = WrenchStamped()
        msg.header.stamp.sec = sec
        msg.header.stamp.nanosec = nanosec
        msg.header.frame_id = frame
        force, torque = msg.wrench.force, msg.wrench.torque
        force.x, force.y, force.z = fx, fy, fz
        torque.x, torque.y, torque.z = tx, ty, tz
        out.append(msg)
    return out


def wrench_from_msg(msg: WrenchStamped) -> tuple[int, str, np.ndarray, np.ndarray]:
    """Return ``(stamp_ns, frame, force (3,), torque (3,))`` of one wrench message."""
    f, t = msg.wrench.force, msg.wrench.torque
    return (
        time_to_ns(msg.header.stamp),
        msg.header.frame_id,
        np.array([f.x, f.y, f.z]),
        np.array([t.x, t.y, t.z]),
    )


def named_values_msg(
    stamp_ns: int, names: Sequence[str], values, rates=None, run_id: str = ''
) -> JointState:
    """Build a diagnostic JointState: ``name`` = labels, ``position`` = values,
    ``velocity`` = their rates (zeros if None), ``effort`` = zeros (unused, see above),
    ``header.frame_id`` = `run_id`."""
    name_list = _names(names)
    n = len(name_list)
    msg = JointState()
    _set_stamp(msg.header, stamp_ns)
    msg.header.frame_id = run_id
    msg.name = name_list
    msg.position = _to_array(values, n, 'values')
    zeros = np.zeros(n)
    msg.velocity = _to_array(zeros if rates is None else rates, n, 'rates')
    msg.effort = _to_array(zeros, n, 'effort')
    return msg


def energy_msg(stamp_ns: int, values: Mapping[str, float], run_id: str = '') -> JointState:
    """Build a ``/<plant>/energy`` message from ``{label: energy [J]}``.

    The usual labels are `ENERGY_NAMES`: ``kinetic``, ``potential``, ``total`` (H) and
    ``target`` (H*); the order of `values` is kept.
    """
    if not isinstance(values, Mapping) or not values:
        raise ValueError('`values` must be a non-empty mapping label -> energy [J]')
    return named_values_msg(stamp_ns, list(values.keys()), list(values.values()), run_id=run_id)


def energy_from_msg(msg: JointState) -> tuple[int, dict[str, float]]:
    """Return ``(stamp_ns, {label: energy})`` of an energy message."""
    return time_to_ns(msg.header.stamp), dict(zip(msg.name, msg.position, strict=True))


def constraint_error_msg(
    stamp_ns: int, names: Sequence[str], phi, phi_dot=None, run_id: str = ''
) -> JointState:
    """Build a ``/<controller>/constraint_error`` message: residuals phi and, optionally,
    their time derivatives (units of each constraint)."""
    return named_values_msg(stamp_ns, names, phi, phi_dot, run_id)


def constraint_error_from_msg(msg: JointState) -> tuple[int, list[str], np.ndarray, np.ndarray]:
    """Return ``(stamp_ns, names, phi, phi_dot)``; phi_dot is zeros if it was not sent."""
    return (
        time_to_ns(msg.header.stamp),
        list(msg.name),
        _from_array(msg.position),
        _from_array(msg.velocity),
    )


def clock_msg(stamp_ns: int) -> Clock:
    """Build a ``/clock`` message for sim time `stamp_ns` [ns]."""
    msg = Clock()
    sec, nanosec = divmod(_check_stamp(stamp_ns), _NS)
    msg.clock.sec = sec
    msg.clock.nanosec = nanosec
    return msg


def clock_from_msg(msg: Clock) -> int:
    """Return the sim time of a ``/clock`` message [ns]."""
    return time_to_ns(msg.clock)


#: `DiagnosticStatus.name` of the recorder's per-topic report (``topics.RECORD_LATEST``)
LATEST_NAME = 'ucm_recorder latest'
#: its first value: the sim resets the recorder has seen (a report from before a reset is
#: stale for a clock that has made more)
LATEST_RESETS_KEY = 'resets'


def latest_msg(resets: int, latest: Mapping[str, int]) -> DiagnosticStatus:
    """The recorder's per-topic report: ``resets``, then ``topic: latest stamp [ns]`` (-1:
    none yet) as decimal strings (exact integers, unlike a float field)."""
    values = [KeyValue(key=LATEST_RESETS_KEY, value=str(int(resets)))]
    values += [KeyValue(key=topic, value=str(int(stamp))) for topic, stamp in latest.items()]
    return DiagnosticStatus(level=DiagnosticStatus.OK, name=LATEST_NAME, values=values)


def latest_from_msg(msg: DiagnosticStatus) -> tuple[int, dict[str, int]]:
    """``(resets, {topic: latest stamp [ns]})`` of a `latest_msg`; ValueError if it is not one."""
    if msg.name != LATEST_NAME or not msg.values or msg.values[0].key != LATEST_RESETS_KEY:
        raise ValueError(f'not a recorder report ({LATEST_NAME!r}): name {msg.name!r}')
    try:
        resets = int(msg.values[0].value)
        return resets, {kv.key: int(kv.value) for kv in msg.values[1:]}
    except ValueError:
        raise ValueError(f'{LATEST_NAME!r}: values must be integers') from None


_STAMP = struct.Struct('<iI')
# Types whose CDR encoding begins with a builtin_interfaces/Time (a Header, or Clock).
STAMP_FIRST_TYPES = frozenset(
    {
        'sensor_msgs/msg/JointState',
        'geometry_msgs/msg/WrenchStamped',
        'rosgraph_msgs/msg/Clock',
        'diagnostic_msgs/msg/DiagnosticArray',
        'std_msgs/msg/Header',
    }
)


def stamp_from_cdr(data: bytes) -> int:
    """Read the leading stamp [ns] of a serialized message without deserializing it.

    Valid for `STAMP_FIRST_TYPES`: after the 4-byte CDR encapsulation header the first field
    is ``builtin_interfaces/Time`` (int32 sec, uint32 nanosec), 4-byte aligned.
    """
    if len(data) < 12 or data[0] != 0 or data[1] not in (0, 1):
        raise ValueError('`data` is not a CDR message with a leading stamp')
    fmt = _STAMP if data[1] == 1 else struct.Struct('>iI')
    sec, nanosec = fmt.unpack_from(data, 4)
    return sec * _NS + nanosec


_LENGTH = struct.Struct('<I')


def frame_id_from_cdr(data: bytes) -> str:
    """Read ``header.frame_id`` of a serialized JointState/WrenchStamped (a Header first)
    without deserializing it: after the 4-byte encapsulation and the 8-byte stamp comes a
    CDR string, uint32 length (with the NUL) and the bytes. ``''`` if it cannot be read."""
    if len(data) < 16 or data[0] != 0 or data[1] not in (0, 1):
        return ''
    (size,) = (_LENGTH if data[1] == 1 else struct.Struct('>I')).unpack_from(data, 12)
    if size <= 1 or 16 + size > len(data):
        return ''
    return data[16 : 16 + size - 1].decode('utf-8', 'replace')

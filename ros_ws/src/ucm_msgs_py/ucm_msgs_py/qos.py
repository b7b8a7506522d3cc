"""QoS profiles of every ucm topic, in one place, each with the reason it is what it is.

Compatibility rule that drives the choices (DDS request/offer): a RELIABLE offer serves both
RELIABLE and BEST_EFFORT subscribers, a BEST_EFFORT offer serves only BEST_EFFORT ones; a
TRANSIENT_LOCAL offer serves VOLATILE and TRANSIENT_LOCAL subscribers. Publishers therefore
offer the strongest policy any reader needs, and the recorder requests what the topic offers.

Depth: in lockstep at most one state and one control per plant are outstanding per tick, but
the recorder is not part of the barrier and may fall behind the loop for a while (a burst
of ticks while it compresses a chunk). `LOSSLESS_DEPTH` messages of history on the writer
and on the reader let it catch up without a drop (measured in docs/messages.md).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from ucm_msgs_py import topics

# History kept per reliable writer and reader; sized for a recorder that lags the loop.
LOSSLESS_DEPTH = 10000

# State: reliable, deep history - a lost state stalls the lockstep barrier or, worse, makes
# the controller answer a stale state; the recorder must see every tick.
STATE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=LOSSLESS_DEPTH,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

# Control: same as state - one control per tick is the plant's only input; losing one holds a
# wrong force for a whole control period and breaks determinism.
CONTROL_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=LOSSLESS_DEPTH,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

# Wrench: reliable like state - it is the recorded physical view of the control, and counts of
# one wrench per actuated body per tick are checked on recordings.
WRENCH_QOS = CONTROL_QOS

# /clock offer: reliable, so that it serves rclpy's time source (best effort, depth 1) and
# also reliable readers that need every tick (recorder, lockstep participants).
CLOCK_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=LOSSLESS_DEPTH,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

# What rclpy's own time source requests on /clock (rclpy/time_source.py): only the latest time
# matters to now(), so a late clock sample is worthless and is dropped.
TIME_SOURCE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)

# Lockstep barrier (tick reports, acknowledgements, registration): reliable, deep - a lost
# report stalls the barrier until the participant timeout fires.
BARRIER_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=LOSSLESS_DEPTH,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

# Diagnostics (energy, constraint error): reliable keep-last - every recorded topic must hold
# every tick (best effort lost the first ticks while the recorder's reader was still
# matching, docs/reliability.md); a keep-last writer never blocks, it drops its oldest sample
# once `depth` are unacknowledged, so the loop feels no back-pressure.
DIAGNOSTIC_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=LOSSLESS_DEPTH,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

# Static data (model description, run parameters): transient local, depth 1 - a node or a
# recorder that joins late still receives the one message that describes the run.
STATIC_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)


def lockstep_qos(profile: QoSProfile) -> QoSProfile:
    """`profile` with TRANSIENT_LOCAL durability, for the barrier's own writers and readers.

    Why: after a crash, a dead node's endpoints stay in DDS discovery until their lease
    expires (~20 s), so "enough matched readers" can be satisfied by a dead reader while the
    real one has not matched yet; a volatile writer would then drop tick 0 for it and the
    lockstep barrier would stall. A transient-local writer hands its history to a reader that
    matches late, exactly once. (Volatile readers such as the recorder still match; the
    writer keeps the history for reliability anyway, so it costs no extra memory.)
    """
    return QoSProfile(
        history=profile.history,
        depth=profile.depth,
        reliability=profile.reliability,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )


# The profiles the lockstep participants use on their own topics (see `lockstep_qos`).
LOCKSTEP_STATE_QOS = lockstep_qos(STATE_QOS)
LOCKSTEP_CONTROL_QOS = lockstep_qos(CONTROL_QOS)
LOCKSTEP_CLOCK_QOS = lockstep_qos(CLOCK_QOS)


# Markers (the 3-D picture, a few per simulated second): reliable and shallow - a recording
# should hold every frame, but a viewer that falls behind only needs the latest.
MARKERS_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=100,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

_SUFFIX_QOS = {
    'state': STATE_QOS,
    'control': CONTROL_QOS,
    'wrench': WRENCH_QOS,
    'energy': DIAGNOSTIC_QOS,
    'constraint_error': DIAGNOSTIC_QOS,
    'markers': MARKERS_QOS,
}


def qos_for_topic(topic: str) -> QoSProfile | None:
    """Return the conventional QoS of `topic` (see `ucm_msgs_py.topics`), or None.

    This is what a reader of the topic requests (volatile: it matches any writer); what the
    ucm nodes offer is `offered_qos`.
    """
    if topic == topics.CLOCK:
        return CLOCK_QOS
    if topics.type_for_topic(topic) is None:
        return None
    return _SUFFIX_QOS[topic.strip('/').split('/')[-1]]


# What the ucm publishers offer (the lockstep topics transient local, see `lockstep_qos`).
_SUFFIX_OFFERED = {
    **_SUFFIX_QOS,
    'state': LOCKSTEP_STATE_QOS,
    'control': LOCKSTEP_CONTROL_QOS,
}
# Topics whose writers keep a fixed history (not the run's ``history_depth``).
_FIXED_DEPTH = frozenset({'markers'})


def with_depth(profile: QoSProfile, depth: int) -> QoSProfile:
    """`profile` with its history depth set to `depth` (the other policies kept)."""
    return QoSProfile(
        history=profile.history,
        depth=int(depth),
        reliability=profile.reliability,
        durability=profile.durability,
        deadline=profile.deadline,
        lifespan=profile.lifespan,
        liveliness=profile.liveliness,
        liveliness_lease_duration=profile.liveliness_lease_duration,
        avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions,
    )


def offered_qos(topic: str, depth: int | None = None) -> QoSProfile | None:
    """The profile a ucm node's publisher of `topic` offers (None: no ucm convention).

    The one definition: the nodes create their publishers with it (plant: state, energy,
    markers; controller: control, wrench, diagnostics; sim clock: ``/clock``), and the
    recorder and the embedded run write it as the channel's ``offered_qos_profiles``.
    `topic` may carry a namespace (``/robot1/lattice/state``).

    Parameters
    ----------
    topic : str
        Absolute or relative topic name.
    depth : int, optional
        The run's writer history depth (``history_depth``); None: the lossless depth.
        Markers keep their own fixed depth.
    """
    if topic.strip('/') == topics.CLOCK.strip('/'):
        profile = LOCKSTEP_CLOCK_QOS
        suffix = 'clock'
    else:
        if topics.type_for_topic('/' + topic.lstrip('/')) is None:
            return None
        suffix = topic.strip('/').split('/')[-1]
        profile = _SUFFIX_OFFERED[suffix]
    if depth is None or suffix in _FIXED_DEPTH:
        return profile
    return with_depth(profile, depth)


def _duration_yaml(name: str, value: Duration) -> list[str]:
    sec, nsec = divmod(int(value.nanoseconds), 1_000_000_000)
    return [f'  {name}:', f'    sec: {sec}', f'    nsec: {nsec}']


def rosbag2_qos_yaml(profile: QoSProfile | Sequence[QoSProfile]) -> str:
    """Render QoS profiles as rosbag2 (Jazzy, metadata version 9) writes `offered_qos_profiles`.

    rosbag2 stores, per topic, the list of profiles the publishers offered, as a YAML block
    sequence with policy names in lower case (``keep_last``, ``reliable``, ``volatile``,
    ``automatic``) and durations as ``{sec, nsec}``.

    Parameters
    ----------
    profile : QoSProfile or sequence of QoSProfile
        One profile or the profiles of several publishers.

    Returns
    -------
    str
        The YAML text (empty string for an empty sequence, as rosbag2 writes).
    """
    profiles = [profile] if isinstance(profile, QoSProfile) else list(profile)
    lines: list[str] = []
    for p in profiles:
        if not isinstance(p, QoSProfile):
            raise ValueError(f'`profile` must be QoSProfile items, got {type(p).__name__}')
        lines.append(f'- history: {p.history.name.lower()}')
        lines.append(f'  depth: {int(p.depth)}')
        lines.append(f'  reliability: {p.reliability.name.lower()}')
        lines.append(f'  durability: {p.durability.name.lower()}')
        lines += _duration_yaml('deadline', p.deadline)
        lines += _duration_yaml('lifespan', p.lifespan)
        lines.append(f'  liveliness: {p.liveliness.name.lower()}')
        lines += _duration_yaml('liveliness_lease_duration', p.liveliness_lease_duration)
        avoid = 'true' if p.avoid_ros_namespace_conventions else 'false'
        lines.append(f'  avoid_ros_namespace_conventions: {avoid}')
    return '\n'.join(lines)


def _policy(enum, value):
    if isinstance(value, int):
        return enum(value)
    return enum[str(value).upper()]


def _duration(d) -> Duration:
    return Duration(nanoseconds=int(d['sec']) * 1_000_000_000 + int(d['nsec']))


def qos_from_rosbag2_yaml(text: str) -> list[QoSProfile]:
    """Parse `offered_qos_profiles` text (versions 8 and 9: integer or named policies)."""
    import yaml

    items: Iterable[dict] = yaml.safe_load(text) or []
    profiles = []
    for item in items:
        profiles.append(
            QoSProfile(
                history=_policy(HistoryPolicy, item['history']),
                depth=max(1, int(item['depth'])),
                reliability=_policy(ReliabilityPolicy, item['reliability']),
                durability=_policy(DurabilityPolicy, item['durability']),
                deadline=_duration(item['deadline']),
                lifespan=_duration(item['lifespan']),
                liveliness=_policy(LivelinessPolicy, item['liveliness']),
                liveliness_lease_duration=_duration(item['liveliness_lease_duration']),
                avoid_ros_namespace_conventions=bool(item['avoid_ros_namespace_conventions']),
            )
        )
    return profiles

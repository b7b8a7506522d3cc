"""QoS profiles of every ucm topic, in one place, each with the reason it is what it is.

Compatibility rule that drives the choices (DDS request/offer): a RELIABLE offer serves both
RELIABLE and BEST_EFFORT subscribers, a BEST_EFFORT offer serves only BEST_EFFORT ones; a
TRANSIENT_LOCAL offer serves VOLATILE and TRANSIENT_LOCAL subscribers. Publishers therefore
offer the strongest policy any reader needs, and the recorder requests what the topic offers.

Depth: in lockstep at most one state and one control per plant are outstanding per tick, but
the recorder is not part of the barrier and may fall behind the loop for a while (a burst
of ticks while it compresses a chunk). `LOSSLESS_DEPTH` messages of history on the writer
and on the reader let it catch up without a drop (measured in docs/messages.md).

Every profile is defined once, as plain data (`QosPolicy`); the rclpy ``QoSProfile`` of a
name (``STATE_QOS``, ...) is built from it on first use. A process that only writes a
recording (the embedded run: `offered_policy` and `rosbag2_qos_yaml`) never imports rclpy,
which costs about 0.1 s of its start-up.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

from ucm_msgs_py import topics

if TYPE_CHECKING:
    from rclpy.qos import QoSProfile

# History kept per reliable writer and reader; sized for a recorder that lags the loop.
LOSSLESS_DEPTH = 10000


@dataclass(frozen=True)
class QosPolicy:
    """The policies ucm sets on a topic; every other one is rclpy's default (deadline,
    lifespan and lease 0 = unset, liveliness ``system_default``).

    Attributes
    ----------
    reliability : str
        ``'reliable'`` or ``'best_effort'``.
    durability : str
        ``'volatile'`` or ``'transient_local'``.
    depth : int
        History depth (``keep_last``).
    """

    reliability: str = 'reliable'
    durability: str = 'volatile'
    depth: int = LOSSLESS_DEPTH

    def profile(self) -> QoSProfile:
        """The rclpy ``QoSProfile`` of this policy (one object per policy, built once)."""
        profile = _PROFILES.get(self)
        if profile is None:
            from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

            profile = _PROFILES[self] = QoSProfile(
                history=HistoryPolicy.KEEP_LAST,
                depth=self.depth,
                reliability=ReliabilityPolicy[self.reliability.upper()],
                durability=DurabilityPolicy[self.durability.upper()],
            )
        return profile


_PROFILES: dict[QosPolicy, QoSProfile] = {}

# State: reliable, deep history - a lost state stalls the lockstep barrier or, worse, makes
# the controller answer a stale state; the recorder must see every tick.
STATE = QosPolicy()

# Control: same as state - one control per tick is the plant's only input; losing one holds a
# wrong force for a whole control period and breaks determinism.
CONTROL = QosPolicy()

# Wrench: reliable like state - it is the recorded physical view of the control, and counts of
# one wrench per actuated body per tick are checked on recordings.
WRENCH = CONTROL

# /clock offer: reliable, so that it serves rclpy's time source (best effort, depth 1) and
# also reliable readers that need every tick (recorder, lockstep participants).
CLOCK = QosPolicy()

# What rclpy's own time source requests on /clock (rclpy/time_source.py): only the latest time
# matters to now(), so a late clock sample is worthless and is dropped.
TIME_SOURCE = QosPolicy('best_effort', depth=1)

# Lockstep barrier (tick reports, acknowledgements, registration): reliable, deep - a lost
# report stalls the barrier until the participant timeout fires.
BARRIER = QosPolicy()

# Diagnostics (energy, constraint error): reliable keep-last - every recorded topic must hold
# every tick (best effort lost the first ticks while the recorder's reader was still
# matching, docs/reliability.md); a keep-last writer never blocks, it drops its oldest sample
# once `depth` are unacknowledged, so the loop feels no back-pressure.
DIAGNOSTIC = QosPolicy()

# Static data (model description, run parameters): transient local, depth 1 - a node or a
# recorder that joins late still receives the one message that describes the run.
STATIC = QosPolicy(durability='transient_local', depth=1)

# Lockstep participants' own topics (state, control, /clock): transient local.
# Why: after a crash, a dead node's endpoints stay in DDS discovery until their lease
# expires (~20 s), so "enough matched readers" can be satisfied by a dead reader while the
# real one has not matched yet; a volatile writer would then drop tick 0 for it and the
# lockstep barrier would stall. A transient-local writer hands its history to a reader that
# matches late, exactly once. (Volatile readers such as the recorder still match; the
# writer keeps the history for reliability anyway, so it costs no extra memory.)
LOCKSTEP_STATE = replace(STATE, durability='transient_local')
LOCKSTEP_CONTROL = replace(CONTROL, durability='transient_local')
LOCKSTEP_CLOCK = replace(CLOCK, durability='transient_local')

# Markers (the 3-D picture, a few per simulated second): reliable and shallow - a recording
# should hold every frame, but a viewer that falls behind only needs the latest.
MARKERS = QosPolicy(depth=100)

# Live parameter changes (a few per run at most): reliable, so that the recording holds every
# one, with a fixed shallow history.
PARAMETER_CHANGES = QosPolicy(depth=100)

# rclpy's default profile (reliable, keep_last 10, volatile): what a recording states for a
# topic that follows no ucm convention and whose offer is unknown.
DEFAULT = QosPolicy(depth=10)

# The rclpy profile of each name, built on first access (`__getattr__`).
_PROFILE_NAMES = {
    'STATE_QOS': STATE,
    'CONTROL_QOS': CONTROL,
    'WRENCH_QOS': WRENCH,
    'CLOCK_QOS': CLOCK,
    'TIME_SOURCE_QOS': TIME_SOURCE,
    'BARRIER_QOS': BARRIER,
    'DIAGNOSTIC_QOS': DIAGNOSTIC,
    'STATIC_QOS': STATIC,
    'LOCKSTEP_STATE_QOS': LOCKSTEP_STATE,
    'LOCKSTEP_CONTROL_QOS': LOCKSTEP_CONTROL,
    'LOCKSTEP_CLOCK_QOS': LOCKSTEP_CLOCK,
    'MARKERS_QOS': MARKERS,
    'PARAMETER_CHANGES_QOS': PARAMETER_CHANGES,
}


def __getattr__(name: str) -> Any:
    policy = _PROFILE_NAMES.get(name)
    if policy is None:
        raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
    return policy.profile()


def lockstep_qos(profile: QoSProfile) -> QoSProfile:
    """`profile` with TRANSIENT_LOCAL durability, for the barrier's own writers and readers
    (why: `LOCKSTEP_STATE`)."""
    from rclpy.qos import DurabilityPolicy, QoSProfile

    return QoSProfile(
        history=profile.history,
        depth=profile.depth,
        reliability=profile.reliability,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )


_SUFFIX = {
    'state': STATE,
    'control': CONTROL,
    'wrench': WRENCH,
    'energy': DIAGNOSTIC,
    'constraint_error': DIAGNOSTIC,
    'markers': MARKERS,
    'parameter_changes': PARAMETER_CHANGES,
}


def requested_policy(topic: str) -> QosPolicy | None:
    """The conventional policy a reader of `topic` requests (volatile: it matches any
    writer), or None (see `ucm_msgs_py.topics`)."""
    if topic == topics.CLOCK:
        return CLOCK
    if topics.type_for_topic(topic) is None:
        return None
    return _SUFFIX[topic.strip('/').split('/')[-1]]


def qos_for_topic(topic: str) -> QoSProfile | None:
    """Return the conventional QoS of `topic` (see `ucm_msgs_py.topics`), or None.

    This is what a reader of the topic requests (volatile: it matches any writer); what the
    ucm nodes offer is `offered_qos`.
    """
    policy = requested_policy(topic)
    return None if policy is None else policy.profile()


# What the ucm publishers offer (the lockstep topics transient local, see `LOCKSTEP_STATE`).
_SUFFIX_OFFERED = {**_SUFFIX, 'state': LOCKSTEP_STATE, 'control': LOCKSTEP_CONTROL}
# Topics whose writers keep a fixed history (not the run's ``history_depth``).
_FIXED_DEPTH = frozenset({'markers', 'parameter_changes'})


def with_depth(profile: QoSProfile, depth: int) -> QoSProfile:
    """`profile` with its history depth set to `depth` (the other policies kept)."""
    from rclpy.qos import QoSProfile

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


def offered_policy(topic: str, depth: int | None = None) -> QosPolicy | None:
    """The policy a ucm node's publisher of `topic` offers (None: no ucm convention).

    The one definition: the nodes create their publishers with it (`offered_qos`: plant:
    state, energy, markers; controller: control, wrench, diagnostics; sim clock:
    ``/clock``), and the recorder and the embedded run write it as the channel's
    ``offered_qos_profiles``. `topic` may carry a namespace (``/robot1/lattice/state``).

    Parameters
    ----------
    topic : str
        Absolute or relative topic name.
    depth : int, optional
        The run's writer history depth (``history_depth``); None: the lossless depth.
        Markers keep their own fixed depth.
    """
    if topic.strip('/') == topics.CLOCK.strip('/'):
        policy, suffix = LOCKSTEP_CLOCK, 'clock'
    else:
        if topics.type_for_topic('/' + topic.lstrip('/')) is None:
            return None
        suffix = topic.strip('/').split('/')[-1]
        policy = _SUFFIX_OFFERED[suffix]
    if depth is None or suffix in _FIXED_DEPTH:
        return policy
    return replace(policy, depth=int(depth))


def offered_qos(topic: str, depth: int | None = None) -> QoSProfile | None:
    """The rclpy profile of `offered_policy` (same arguments), or None."""
    policy = offered_policy(topic, depth)
    return None if policy is None else policy.profile()


def _duration_yaml(name: str, nanoseconds: int) -> list[str]:
    sec, nsec = divmod(int(nanoseconds), 1_000_000_000)
    return [f'  {name}:', f'    sec: {sec}', f'    nsec: {nsec}']


def _rosbag2_fields(p) -> tuple:
    """(history, depth, reliability, durability, deadline ns, lifespan ns, liveliness,
    lease ns, avoid) of a `QosPolicy` or an rclpy ``QoSProfile``."""
    if isinstance(p, QosPolicy):
        return ('keep_last', p.depth, p.reliability, p.durability, 0, 0, 'system_default', 0,
                False)  # fmt: skip
    from rclpy.qos import QoSProfile

    if not isinstance(p, QoSProfile):
        raise ValueError(
            f'`profile` must be QosPolicy or QoSProfile items, got {type(p).__name__}'
        )
    return (p.history.name.lower(), int(p.depth), p.reliability.name.lower(),
            p.durability.name.lower(), p.deadline.nanoseconds, p.lifespan.nanoseconds,
            p.liveliness.name.lower(), p.liveliness_lease_duration.nanoseconds,
            p.avoid_ros_namespace_conventions)  # fmt: skip


def rosbag2_qos_yaml(profile: Any) -> str:
    """Render QoS profiles as rosbag2 (Jazzy, metadata version 9) writes `offered_qos_profiles`.

    rosbag2 stores, per topic, the list of profiles the publishers offered, as a YAML block
    sequence with policy names in lower case (``keep_last``, ``reliable``, ``volatile``,
    ``automatic``) and durations as ``{sec, nsec}``.

    Parameters
    ----------
    profile : QosPolicy or QoSProfile, or a list or tuple of them
        One profile or the profiles of several publishers.

    Returns
    -------
    str
        The YAML text (empty string for an empty sequence, as rosbag2 writes).
    """
    profiles = list(profile) if isinstance(profile, (list, tuple)) else [profile]
    lines: list[str] = []
    for p in profiles:
        history, depth, reliability, durability, deadline, lifespan, liveliness, lease, avoid = (
            _rosbag2_fields(p)
        )
        lines.append(f'- history: {history}')
        lines.append(f'  depth: {int(depth)}')
        lines.append(f'  reliability: {reliability}')
        lines.append(f'  durability: {durability}')
        lines += _duration_yaml('deadline', deadline)
        lines += _duration_yaml('lifespan', lifespan)
        lines.append(f'  liveliness: {liveliness}')
        lines += _duration_yaml('liveliness_lease_duration', lease)
        lines.append(f'  avoid_ros_namespace_conventions: {"true" if avoid else "false"}')
    return '\n'.join(lines)


def _policy(enum, value):
    if isinstance(value, int):
        return enum(value)
    return enum[str(value).upper()]


def qos_from_rosbag2_yaml(text: str) -> list[QoSProfile]:
    """Parse `offered_qos_profiles` text (versions 8 and 9: integer or named policies)."""
    from rclpy.duration import Duration
    from rclpy.qos import (
        DurabilityPolicy,
        HistoryPolicy,
        LivelinessPolicy,
        QoSProfile,
        ReliabilityPolicy,
    )
    import yaml

    def duration(d) -> Duration:
        return Duration(nanoseconds=int(d['sec']) * 1_000_000_000 + int(d['nsec']))

    items: Iterable[dict] = yaml.safe_load(text) or []
    profiles = []
    for item in items:
        profiles.append(
            QoSProfile(
                history=_policy(HistoryPolicy, item['history']),
                depth=max(1, int(item['depth'])),
                reliability=_policy(ReliabilityPolicy, item['reliability']),
                durability=_policy(DurabilityPolicy, item['durability']),
                deadline=duration(item['deadline']),
                lifespan=duration(item['lifespan']),
                liveliness=_policy(LivelinessPolicy, item['liveliness']),
                liveliness_lease_duration=duration(item['liveliness_lease_duration']),
                avoid_ros_namespace_conventions=bool(item['avoid_ros_namespace_conventions']),
            )
        )
    return profiles

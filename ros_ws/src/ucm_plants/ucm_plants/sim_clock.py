"""Sim clock node: owns sim time (integer ns) and publishes ``/clock``.

Usage::

    python -m ucm_plants.sim_clock --ros-args -p mode:=lockstep -p period:=0.01 \\
        -p duration:=10.0 -p participants:="['lattice=/lattice/state', 'energy=/lattice/control']"

Protocol (docs/ros_graph.md, DESIGN.md "Time and modes"). Tick k is sim time
``t_k = k * period_ns`` (`ucm_dynamics.simulate.tick_time`, the definition the embedded
sampled-data run uses).

- ``lockstep``: ``/clock = t_K`` is a grant: the plants may publish every state up to t_K
  (`ucm_plants.plant_node`). The clock publishes tick 0, then, once every participant
  (``participants``: the plants, by their state) has published tick 0, grants
  ``K = min(done + grant_window, target, recorder progress + recorder_window)``: ``done``
  the last tick every participant has published, ``target`` the end of the run, the
  run-until tick or, while paused, the steps asked for, the recorder's term if
  ``recorder_window`` > 0 (the lowest stamp of the recorder's per-topic report
  ``/ucm/record/latest``: it has every state and control up to it). A new grant goes out
  once the participants passed the middle of the last one
  (``done >= K - grant_window // 2``) or when it reaches the target: about 2 /
  ``grant_window`` ``/clock`` messages per tick; ``grant_window`` 1 is one tick per
  ``/clock``, published once every plant has the previous one. The followers
  (``followers``: the controllers, by their control) do not gate a grant (a plant cannot
  publish t_{k+1} before it has the control of t_k); the end of the run, a reset and the
  watchdog wait for them. Both lists are ``'name=topic'`` entries fixed by the launcher:
  it knows the graph it starts, and a fixed list makes a missing node an error, not a
  smaller run. With a recorder (``recorder_window`` > 0) the clock subscribes to no
  participant: it reads every plant's and controller's latest stamp from the recorder's
  per-topic report (``/ucm/record/latest``, `ucm_msgs_py.codecs.latest_msg`, sent within
  10 ms of a change and every 0.1 s), whose lowest stamp is the recorder's confirmed
  progress; a report from before the clock's last reset is ignored. A pause stops the run
  at the tick already granted (at most
  ``grant_window`` ticks after the request); ``tick`` in the services' answers is the last
  tick granted.
- ``realtime``: tick ``k = floor(rtf * wall / period)`` is published from a wall-clock timer;
  nobody waits (ticks that the timer overran are skipped, not queued). Wall time starts
  once every participant has answered tick 0.

Start: the clock publishes tick 0 only once every participant topic has a publisher, every
topic in ``wait_subscribers`` ('topic=count') has that many subscribers, and then
``settle`` seconds have passed (endpoint matching can trail graph discovery); its own
``/clock`` writer must have the ``/clock`` count of *matched* readers. What it still waits
for goes to stdout as ``ucm_clock waiting for ...`` when it changes (and every 5 s), and
``ucm_clock nothing missing for tick 0`` once nothing is (a paused start may then still
wait for a step): the launcher names it, or, with a foreign controller, gives up on it
after ``--timeout`` (`ucm_bringup.launch`). Optionally
(``resend_period`` > 0; off by default, since it puts a second tick-0 ``/clock`` into the
recording) a stalled tick 0 is published again.

Sim control, shaped after ROS 2 ``simulation_interfaces`` where std types allow it
(std_srvs/Trigger services): ``~/pause``, ``~/resume``, ``~/step`` (one tick while paused);
step N ticks: set the live parameter ``step_ticks`` to N (like ``StepSimulation.steps``: the
clock advances N ticks, then pauses; before tick 0, after a reset or ``start_paused``, it
publishes tick 0 and then N ticks, a ``~/step`` tick 0 alone); ``~/get_state`` answers
with the ``GetSimulationState`` fields as JSON (``state``: 0 stopped, 1 playing, 2 paused,
3 quitting; ``tick``, ``t``); run-until: set parameter ``pause_at`` [s] (live; 0 = never),
the clock pauses once it has published the first tick at or after it
(``python -m ucm_plants.clock_ctl until 5.0``).
Reset (``~/reset``, lockstep, while paused; ``ResetSimulation`` with the default scope):
the clock goes back to "stopped at t = 0" (the next resume or step publishes tick 0 again
after the start checks), publishes the reset marker (`ucm_msgs_py.topics.SIM_RESET`) and
the plants, seeing ``/clock`` jump back to 0, return to their initial state; refused while
playing, before tick 0, or while the current tick is not complete (a plant, controller or
the recorder still owes it): answered ``success: false`` with the reason. At tick 0 the run
is in its initial state already: answered ``success: true``, nothing changes.

Watchdog: a participant (or the recorder) that owes a report (lockstep: a state or control
up to the grant) and has sent none for longer than ``participant_timeout`` [s] of wall
time (tick 0: ``startup_timeout``, since writers may still be matching; realtime: has sent
nothing for that long) ends the run:
one line ``ucm_clock: FAILED participant 'energy' (/lattice/control) silent for 2.0 s
(timeout 2 s) at sim time t = 1.23 s (tick 123)`` on stderr and exit code 3. Time the
clock itself did not run (a timer callback `CLOCK_STALL` late: SIGSTOP, Ctrl-Z) is not
counted. Progress lines ``ucm_clock progress t_ns=... tick=... ticks_per_s=...`` go to
stdout once a second (paused, or stopped after a reset, too; every ``participant_timeout /
4`` if that is shorter): the launcher turns them into its progress display, and takes their
absence for ``participant_timeout`` as a stopped clock (the clock's own watchdog). Exit 0
when tick
``round(duration / period)`` is complete; the ``ucm_clock done`` line then gives
``ticks_per_s`` of the loop from the moment tick 0 was complete (``start_s`` after it was
published: the wait for DDS matching, 0.004 s or ~2.6 s with a recorder, which
would otherwise dominate a short run).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import json
import math
import struct
import sys
import time

from diagnostic_msgs.msg import DiagnosticStatus
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
import rclpy
from rclpy.task import Future
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from ucm_dynamics.ticks import period_ns
from ucm_msgs_py import cdr, codecs, qos, topics
from ucm_nodes.executors import spin_slice
from ucm_nodes.fast_exit import run_main
from ucm_nodes.halt import HaltingNode
from ucm_nodes.isolation import ForeignMessageError, check_run_id, with_depth
from ucm_nodes.main import run_node
from ucm_nodes.params import parse_counts

MODES = ('lockstep', 'realtime')
_LENGTH = struct.Struct('<I')
_STAMP_LE = struct.Struct('<iI')
EXIT_DONE = 0
EXIT_BAD_PARAMETER = 2
EXIT_WATCHDOG = 3
EXIT_FOREIGN = 1  # a report of another run (header.frame_id is not this run's run_id)
EXIT_INTERRUPTED = 130
#: a timer callback this much later than its period [s] means the clock itself did not run
#: (SIGSTOP, Ctrl-Z, a starved process): the watchdog does not count that time
CLOCK_STALL = 0.25
#: longest interval between two progress lines [s]; the launcher takes their absence for
#: ``participant_timeout`` as a stopped clock (at most a quarter of it between two)
PROGRESS_PERIOD = 1.0
#: said once tick 0 no longer waits for anything (a paused start may still wait for a step)
READY_LINE = 'ucm_clock nothing missing for tick 0'


@dataclass
class Participant:
    """One barrier member: a node name and the topic whose stamps report its ticks."""

    name: str
    topic: str
    #: ticks the participant may trail the clock's last tick before the next goes out
    lag: int = 0
    last_stamp_ns: int = -1
    last_heard: float = field(default_factory=time.monotonic)
    #: a member the clock does not read: its stamps come from the recorder (`SimClock.infer`)
    inferred: bool = False

    def advance(self, stamp_ns: int, now: float) -> None:
        """A report of `stamp_ns` (or one inferred): later stamps only."""
        if stamp_ns > self.last_stamp_ns:
            self.last_stamp_ns = stamp_ns
            self.last_heard = now


def parse_participants(
    entries: list[str], what: str = 'participants', lag: int = 0
) -> list[Participant]:
    """Parse ``['name=topic', ...]``; raises ValueError naming parameter `what`."""
    out = []
    for entry in entries:
        name, sep, topic = entry.partition('=')
        if not sep or not name.strip() or not topic.strip().strip('/'):
            raise ValueError(f'`{what}` entries must be "name=topic", got {entry!r}')
        out.append(Participant(name.strip(), topic.strip(), lag))
    names = [p.name for p in out]
    if len(set(names)) != len(names):
        raise ValueError(f'`participants` names must be unique, got {names}')
    return out


#: The clock publishes /clock from its own ticks; reading /clock back would wait forever.
SIM_TIME_REFUSED = (
    '`use_sim_time` must be false: the sim clock is the time source (/clock); '
    'set use_sim_time:=true on the other nodes'
)


class SimClock(HaltingNode):
    """Publishes ``/clock``; lockstep barrier or realtime pacing; pause/step/run-until."""

    def __init__(self, **node_kwargs):
        super().__init__('sim_clock', **node_kwargs)
        if self.get_parameter('use_sim_time').value:
            raise ValueError(SIM_TIME_REFUSED)
        p = self._declare_all()
        if p['mode'] not in MODES:
            raise ValueError(f'`mode` must be one of {MODES}, got {p["mode"]!r}')
        self.mode = p['mode']
        self.period_ns = period_ns(p['period'])
        if self.period_ns <= 0:
            raise ValueError(f'`period` must be at least 1 ns [s], got {p["period"]}')
        if not (math.isfinite(p['duration']) and p['duration'] > 0):
            raise ValueError(f'`duration` must be positive [s], got {p["duration"]}')
        # Same tick count as ucm_dynamics.simulate.simulate_sampled.
        self.last_tick = round(p['duration'] * 1e9 / self.period_ns)
        self.participants = parse_participants(p['participants']) + parse_participants(
            p['followers'], 'followers', lag=1
        )
        # Relative topics ('lattice/state') are the participant's in this node's namespace.
        for part in self.participants:
            part.topic = self.resolve_topic_name(part.topic)
        self.recorder_window = p['recorder_window']
        # Lockstep: /clock = t_K grants the plants every state up to t_K; the clock extends
        # the grant to (the plants' progress + grant_window) once they passed its middle
        # (`_try_advance`), so /clock costs ~2 / grant_window deliveries per tick.
        self.grant_window = p['grant_window']
        if not (isinstance(self.grant_window, int) and self.grant_window >= 1):
            raise ValueError(f'`grant_window` must be an integer >= 1, got {self.grant_window}')
        self.regrant = self.grant_window // 2  # the smallest extension worth a /clock
        # Lockstep with a recorder: the clock reads no state and no control (one delivery
        # per plant and controller and tick less, docs/ros_graph.md "Cost per tick"): the
        # recorder, which receives them all, reports each topic's latest stamp.
        self.infer = self.mode == 'lockstep' and self.recorder_window > 0
        for part in self.participants:
            part.inferred = self.infer
        if self.mode == 'lockstep' and not self.participants:
            raise ValueError('`participants` must not be empty in lockstep mode')
        self.wait_subscribers = {
            self.resolve_topic_name(t): c
            for t, c in parse_counts(p['wait_subscribers'], 'wait_subscribers').items()
        }
        self.rtf = p['real_time_factor']
        if not self.rtf > 0:
            raise ValueError(f'`real_time_factor` must be positive, got {self.rtf}')
        self.timeout = p['participant_timeout']
        self.settle = p['settle']
        self.startup_timeout = max(p['startup_timeout'], self.timeout)
        self.resend_period = p['resend_period']
        self.pause_at_ns = round(p['pause_at'] * 1e9)
        self.paused = p['start_paused']

        self.tick = -1  # last published tick
        self.ticks_per_s = 0.0  # of the loop, set when the run ends
        self.clock_msgs = 0  # /clock messages sent (lockstep: grants)
        self.published_at = time.monotonic()
        self.resent_at = self.published_at
        self.started = False
        self.ready_since: float | None = None
        self._last_timer: float | None = None  # realtime: the last timer call (pause accounting)
        self.recorder_progress_ns = -1
        self.waiting_reported = time.monotonic()
        self.missing = ''  # what tick 0 waited for at the last look ('' = nothing)
        self.recorder_heard = time.monotonic()
        self.step_requested = False
        self.exit_code: int | None = None
        self.finished = Future()  # done with the exit code (`spin_until_finished`)
        self.failure = ''
        self.wall_start = 0.0
        # When tick 0 was complete: ticks/s counts the loop from here, not the DDS matching
        # that tick 0 waits for (plant and controller hold it until their writers matched).
        self.loop_start: float | None = None
        self.progress_at = time.monotonic()
        self.progress_tick = 0
        self.progress_period = min(PROGRESS_PERIOD, self.timeout / 4)

        self.run_id = p['run_id']
        depth = p['history_depth']
        if not depth >= 1:
            raise ValueError(f'`history_depth` must be a positive integer, got {depth}')
        self.clock_pub = self.create_publisher(
            Clock, topics.CLOCK, qos.offered_qos(topics.CLOCK, depth)
        )
        for part in self.participants:
            if part.inferred:
                continue
            self.create_subscription(
                JointState,
                part.topic,
                self._report_callback(part),
                with_depth(
                    qos.lockstep_qos(qos.qos_for_topic(part.topic) or qos.BARRIER_QOS), depth
                ),
                raw=True,  # only the stamp matters: read it from the CDR bytes
            )
        if self.recorder_window > 0:
            self.create_subscription(
                DiagnosticStatus, topics.RECORD_LATEST, self._latest_callback, qos.BARRIER_QOS
            )
        self.create_service(Trigger, '~/pause', self._pause_callback)
        self.create_service(Trigger, '~/resume', self._resume_callback)
        self.create_service(Trigger, '~/step', self._step_callback)
        self.create_service(Trigger, '~/get_state', self._state_callback)
        self.create_service(Trigger, '~/reset', self._reset_callback)
        self.reset_pub = self.create_publisher(Clock, topics.SIM_RESET, qos.BARRIER_QOS)
        self.resets = 0
        self.steps_left = 0
        self.add_on_set_parameters_callback(self._on_set_parameters)
        timer_period = 0.05
        if self.mode == 'realtime':
            timer_period = min(0.05, max(1e-4, self.period_ns * 1e-9 / self.rtf))
        self.timer_period = timer_period
        self.timer_at = time.monotonic()  # the last timer callback
        self.create_timer(timer_period, self._timer_callback)

    @staticmethod
    def report(line: str) -> None:
        """Machine-readable status lines (start, progress, done on stdout; FAILED on stderr);
        the launcher parses them. Replace on the instance to redirect (single-process mode)."""
        stream = sys.stderr if line.startswith('ucm_clock: FAILED') else sys.stdout
        print(line, file=stream, flush=True)

    def _declare_all(self) -> dict:
        specs = [
            ('mode', 'lockstep', 'lockstep | realtime'),
            ('period', 0.01, 'tick period = control period [s], > 0'),
            ('duration', 1.0, 'run length [s]; the run ends after tick round(duration/period)'),
            ('participants', [''], "barrier members, 'name=topic' (lockstep)"),
            ('followers', [''], "barrier members one tick behind, 'name=topic' (lockstep)"),
            ('wait_subscribers', [''], "'topic=count': subscribers required before tick 0"),
            ('real_time_factor', 1.0, 'sim seconds per wall second (realtime) [-], > 0'),
            ('participant_timeout', 5.0, 'watchdog: longest silence of a participant [s]'),
            ('settle', 0.3, 'wait after discovery before tick 0 [s]'),
            ('startup_timeout', 15.0, 'watchdog for tick 0 (writers still matching) [s]'),
            ('resend_period', 0.0, 'republish a stalled tick 0 after this long [s]; 0 = never'),
            ('recorder_window', 0, 'max ticks ahead of the recorder progress; 0 = off'),
            ('grant_window', 50, 'lockstep: ticks granted ahead of the plants; 1 = per tick'),
            ('pause_at', 0.0, 'run-until: pause at the first tick >= this [s]; 0 = never'),
            ('start_paused', False, 'wait for ~/resume or ~/step before tick 0'),
            ('step_ticks', 0, 'live: advance this many ticks, then pause (StepSimulation)'),
            ('run_id', '', "this run's id: reports with another header.frame_id end the run"),
            ('history_depth', qos.LOSSLESS_DEPTH, 'samples kept per reliable writer'),
        ]
        out = {}
        for name, default, description in specs:
            value = self.declare_parameter(
                name, default, ParameterDescriptor(description=description)
            ).value
            out[name] = [v for v in value if v] if isinstance(value, list) else value
        return out

    # -- reports -----------------------------------------------------------------------
    def _report_callback(self, part: Participant):
        # header.frame_id == run_id as it follows the stamp in little-endian CDR (uint32
        # length with the NUL, the bytes, the NUL): compared in place, per message
        raw_id = self.run_id.encode()
        own = _LENGTH.pack(len(raw_id) + 1) + raw_id + b'\0'
        end = 12 + len(own)
        lockstep = self.mode == 'lockstep'
        monotonic = time.monotonic

        def callback(data: bytes) -> None:
            if data[12:end] != own or data[1] != 1:  # not this run's, or big-endian CDR
                frame_id = codecs.frame_id_from_cdr(data)
                if frame_id != self.run_id:
                    if self.exit_code is None:
                        stamp = codecs.stamp_from_cdr(data)  # ValueError: not CDR, exit 1
                        try:
                            check_run_id(part.topic, frame_id, self.run_id, stamp)
                        except ForeignMessageError as exc:
                            self._finish(EXIT_FOREIGN, str(exc))
                    return
                stamp_ns = codecs.stamp_from_cdr(data)
            else:
                sec, nanosec = _STAMP_LE.unpack_from(data, 4)
                stamp_ns = sec * 1_000_000_000 + nanosec
            now = monotonic()
            part.last_stamp_ns = stamp_ns
            part.last_heard = now
            if lockstep:
                self._try_advance()

        return callback

    def _latest_callback(self, msg: DiagnosticStatus) -> None:
        """The recorder's per-topic report: its lowest stamp is the confirmed progress;
        where the clock does not read its members (`infer`), every member's latest stamp
        (later ones only)."""
        try:
            resets, latest = codecs.latest_from_msg(msg)
        except ValueError as exc:
            self.get_logger().warning(
                f'{topics.RECORD_LATEST}: ignored ({exc})', throttle_duration_sec=5.0
            )
            return
        if resets != self.resets:
            return  # sent before the clock's last reset reached the recorder: stale
        self.recorder_heard = now = time.monotonic()
        self.recorder_progress_ns = min(latest.values(), default=-1)
        if not self.infer:
            return
        for part in self.participants:
            stamp = latest.get(part.topic)
            if stamp is not None:
                part.advance(stamp, now)
        self._try_advance()

    # -- services and live parameters --------------------------------------------------
    def _at(self, word: str = 'at') -> str:
        """Where the run is for the services' answers: ``at tick 12``, or ``before tick 0``
        while nothing is published (never tick -1)."""
        return f'{word} tick {self.tick}' if self.tick >= 0 else 'before tick 0'

    def _pause_callback(self, request, response):
        self.paused = True
        response.success, response.message = True, f'paused {self._at()}'
        return response

    def _resume_callback(self, request, response):
        self.paused = False
        response.success, response.message = True, f'resumed {self._at()}'
        self._try_advance()
        return response

    def _step_callback(self, request, response):
        self.step_requested = True
        self._try_advance()
        response.success, response.message = True, f'stepped {self._at("to")}'
        return response

    def _reset_refusal(self) -> str:
        """Why a reset is not possible now ('' = it is)."""
        if self.mode != 'lockstep':
            return 'reset: lockstep runs only'
        if self.exit_code is not None:
            return 'reset: the run has ended'
        if not self.started:
            return 'reset: nothing to reset (tick 0 not published yet)'
        if not self.paused:
            return 'reset: pause first (reset only while paused)'
        stamp = self.tick * self.period_ns
        late = [p.name for p in self.participants if p.last_stamp_ns < stamp]
        if late:
            return f'reset: tick {self.tick} not complete yet ({", ".join(late)}); try again'
        if self.recorder_window > 0 and self.recorder_progress_ns < stamp:
            return f'reset: the recorder has not confirmed tick {self.tick} yet; try again'
        return ''

    def _reset_callback(self, request, response):
        refusal = self._reset_refusal()
        if refusal:
            response.success, response.message = False, refusal
            return response
        if self.tick == 0:
            # Already the initial state (a step from start_paused stops here). A plant at
            # tick 0 takes a second /clock = 0 for a resent tick, not a reset: resetting
            # would wait for a state 0 that never comes again.
            response.success = True
            response.message = 'reset: already at t = 0 (tick 0); nothing to reset'
            return response
        was = self.tick
        self.reset_pub.publish(codecs.clock_msg((was + 1) * self.period_ns))
        self.tick = -1
        self.started = False
        self.ready_since = None
        self.loop_start = None
        self.steps_left = 0
        self.step_requested = False
        self.recorder_progress_ns = -1
        self.progress_tick = 0
        for part in self.participants:
            part.last_stamp_ns = -1
        self.resets += 1
        self.report(f'ucm_clock reset at tick {was} (t = {was * self.period_ns * 1e-9:.9g} s)')
        response.success = True
        response.message = f'reset to t = 0 from tick {was}; resume or step to start again'
        return response

    #: simulation_interfaces/SimulationState values
    STATE_STOPPED, STATE_PLAYING, STATE_PAUSED, STATE_QUITTING = 0, 1, 2, 3

    def _state_callback(self, request, response):
        if self.exit_code is not None:
            state = self.STATE_QUITTING
        elif not self.started:
            state = self.STATE_STOPPED
        else:
            state = self.STATE_PAUSED if self.paused else self.STATE_PLAYING
        tick = max(self.tick, 0)
        response.success = True
        response.message = json.dumps(
            {
                'state': state,
                'tick': tick,  # the last tick published (lockstep: granted): paused, the end
                't': tick * self.period_ns * 1e-9,
                'done': self._done_tick() if self.started else 0,  # every plant has published
                'last_tick': self.last_tick,
            }
        )
        return response

    def _on_set_parameters(self, params) -> SetParametersResult:
        for param in params:
            if param.name == 'step_ticks':
                if not (isinstance(param.value, int) and param.value >= 0):
                    return SetParametersResult(successful=False, reason='`step_ticks` >= 0')
                self.steps_left = param.value
                self.paused = True
            elif param.name == 'pause_at':
                if not param.value >= 0:
                    return SetParametersResult(successful=False, reason='`pause_at` >= 0 [s]')
                self.pause_at_ns = round(param.value * 1e9)
            elif param.name == 'use_sim_time':
                if param.value:
                    return SetParametersResult(successful=False, reason=SIM_TIME_REFUSED)
            else:
                return SetParametersResult(
                    successful=False, reason=f'`{param.name}` cannot change during a run'
                )
        return SetParametersResult(successful=True)

    # -- ticking -----------------------------------------------------------------------
    def _publish_tick(self, k: int) -> None:
        now = time.monotonic()
        if k != self.tick and (self.tick < 0 or self.mode == 'realtime' or self._next_allowed()):
            # the watchdog measures silence from when a report became owed: the first send
            # of a tick (grant) that found every report in
            self.published_at = now
        self.resent_at = now
        self.tick = k
        self.clock_pub.publish(cdr.encode_clock(k * self.period_ns))  # bytes: no rclpy message
        self.clock_msgs += 1
        if self.pause_at_ns > 0 and k * self.period_ns >= self.pause_at_ns:
            self._pause_at_reached(k)

    def _tick_complete(self) -> bool:
        """Every participant and follower has reported the last published tick."""
        stamp = self.tick * self.period_ns
        return all(p.last_stamp_ns >= stamp for p in self.participants)

    def _next_allowed(self) -> bool:
        """Participants reported the last tick, followers the one before (lockstep)."""
        return all(
            p.last_stamp_ns >= (self.tick - p.lag) * self.period_ns for p in self.participants
        )

    def _plants_done(self) -> int:
        """The last tick every participant (plant) has published a state of (-1: none)."""
        stamps = [p.last_stamp_ns for p in self.participants if not p.lag]
        return min(stamps, default=self.tick * self.period_ns) // self.period_ns

    def _laggard(self) -> Participant:
        """Who the loop waits for: the earliest report, a participant before a follower of
        the same stamp (the chain is state k, control k, state k+1, ...)."""
        return min(self.participants, key=lambda p: (p.last_stamp_ns, p.lag))

    def _recorder_allows(self, k: int) -> bool:
        if self.recorder_window <= 0:
            return True
        return (k - self.recorder_window) * self.period_ns <= self.recorder_progress_ns

    def _target(self) -> int:
        """The tick the run may go to: the end, run-until's tick and, while paused, the
        steps asked for (the recorder's window aside)."""
        target = self.last_tick
        if self.pause_at_ns > 0:
            until = -(-self.pause_at_ns // self.period_ns)  # the first tick at or after it
            if until <= self.tick:  # set below the grant: pause where the grant ends
                self._pause_at_reached(self.tick)
            else:
                target = min(target, until)
        if self.paused:
            target = min(target, self.tick + self.step_requested + self.steps_left)
        return target

    def _pause_at_reached(self, k: int) -> None:
        self.pause_at_ns = 0
        self.paused = True
        self.get_logger().info(f'paused at t = {k * self.period_ns * 1e-9:.9g} s (run-until)')

    def _take_steps(self, n: int) -> None:
        """`n` ticks granted while paused: the step asked for first, then ``step_ticks``."""
        if self.step_requested:
            self.step_requested = False
            n -= 1
        self.steps_left = max(0, self.steps_left - n)

    def _try_advance(self) -> None:
        if not self.started or self.exit_code is not None:
            return
        if self.tick >= self.last_tick:
            if self._tick_complete() and self._recorder_allows(self.tick + self.recorder_window):
                self._finish(EXIT_DONE, '')
            return
        done = self._plants_done()
        if done < 0:
            return  # tick 0 first: the start's checks and waits are about it
        if self.loop_start is None:
            self.loop_start = time.monotonic()
        # Grant up to the plants' progress + the window once they passed its middle, within
        # the recorder's window; a target (the end, run-until, steps) at once. grant_window
        # 1 is the per-tick protocol: t_{k+1} once every plant has published t_k.
        target = self._target()
        grant = min(done + self.grant_window, target)
        if self.recorder_window > 0:
            grant = min(grant, self.recorder_progress_ns // self.period_ns + self.recorder_window)
        if grant <= self.tick or (done < self.tick - self.regrant and grant < target):
            return
        if self.paused:
            self._take_steps(grant - self.tick)
        self._publish_tick(grant)

    def _graph_ready(self) -> bool:
        return not self._missing()

    def _missing(self) -> str:
        """What tick 0 still waits for ('' = nothing), as the launcher reports it."""
        for part in self.participants:
            if self.count_publishers(part.topic) < 1:
                return f"a publisher of {part.topic} (participant '{part.name}')"
        for topic, count in self.wait_subscribers.items():
            found = self.count_subscribers(topic)
            if found < count:
                return f'subscribers of {topic}: {found} of {count}'
        # /clock: DDS-matched readers of our own publisher, not only discovered ones.
        needed = self.wait_subscribers.get(topics.CLOCK, 1 if self.participants else 0)
        matched = self.clock_pub.get_subscription_count()
        return '' if matched >= needed else f'matched readers of /clock: {matched} of {needed}'

    def _timer_callback(self) -> None:
        if self.exit_code is not None:
            return
        now = time.monotonic()
        self._discount_stall(now)
        self._report_progress(now)  # the launcher's heartbeat: also paused, or reset
        if not self.started:
            self._start_when_ready(now)
            return
        if self.mode == 'realtime':
            self._realtime_tick(now)
        else:
            self._lockstep_housekeeping(now)
        self._watchdog(now)

    def _start_when_ready(self, now: float) -> None:
        missing = self._missing()
        if missing:
            self.ready_since = None
            # the launcher names it if it never comes: said when it changes, else every 5 s
            if missing != self.missing or now - self.waiting_reported > 5.0:
                self.waiting_reported, self.missing = now, missing
                self.report(f'ucm_clock waiting for {missing}')
            return
        if self.missing:
            self.missing = ''
            self.report(READY_LINE)
        if self.ready_since is None:
            self.ready_since = now
        if now - self.ready_since < self.settle:
            return
        if self.paused and not (self.step_requested or self.steps_left):
            return  # paused before tick 0: a step (tick 0) or `step_ticks` N (0, then N) starts
        self.step_requested = False
        self.started = True
        self.wall_start = now
        for part in self.participants:
            part.last_heard = now
        self.recorder_heard = now
        self.report(f'ucm_clock started mode={self.mode} period_ns={self.period_ns}')
        self._publish_tick(0)

    def _lockstep_housekeeping(self, now: float) -> None:
        # A tick that completed while paused or window-blocked is advanced here too.
        self._try_advance()
        stalled = self.resend_period > 0 and now - self.resent_at > self.resend_period
        if self.tick == 0 and stalled and not self._tick_complete():
            self.get_logger().warning('tick 0 incomplete: publishing it again')
            self._publish_tick(0)

    def _realtime_tick(self, now: float) -> None:
        if self.tick == 0 and not self._tick_complete():
            # Wall pacing starts once every participant has answered tick 0 (their writers
            # are matched), so a slow start is not integrated as one long uncontrolled step.
            self.wall_start = now
            return
        if self.paused and not self.step_requested:
            self.wall_start += now - (now if self._last_timer is None else self._last_timer)
            self._last_timer = now
            return
        self._last_timer = now
        k = min(
            self.last_tick, math.floor((now - self.wall_start) * self.rtf * 1e9 / self.period_ns)
        )
        if self.step_requested:
            self.step_requested = False
            k = min(self.last_tick, self.tick + 1)
        if k > self.tick:
            self._publish_tick(k)
        # The run ends once every participant has answered the last tick (the watchdog
        # bounds the wait), so the recording holds the final state and control.
        if self.tick >= self.last_tick and self._tick_complete():
            self._finish(EXIT_DONE, '')

    def _discount_stall(self, now: float) -> None:
        """A timer callback `CLOCK_STALL` late: the clock was not running (stopped, starved)
        and could neither hear nor grant; the silences it measures skip that time, so no
        participant is blamed for it."""
        last, self.timer_at = self.timer_at, now
        absent = now - last - self.timer_period
        if absent < CLOCK_STALL:
            return
        # a report heard in the gap may be from before the stop or after it: moved on by
        # the whole gap, but never past now
        for part in self.participants:
            part.last_heard = min(now, part.last_heard + absent)
        self.recorder_heard = min(now, self.recorder_heard + absent)
        self.published_at = min(now, self.published_at + absent)

    def _watchdog(self, now: float) -> None:
        # Paused time does not count, once the plants have published what was granted
        # before the pause (lockstep: up to a window of ticks after the request).
        if self.paused and (self.mode == 'realtime' or self._next_allowed()):
            for part in self.participants:
                part.last_heard = now
            self.recorder_heard = now
            return
        limit = self.startup_timeout if self.tick == 0 else self.timeout
        if self.infer and now - self.recorder_heard > limit:
            # the members' stamps come from the recorder's reports, sent at least every
            # 0.1 s: without them nobody else can be judged
            since = now - self.recorder_heard
            topic = self.resolve_topic_name(topics.RECORD_LATEST)
            self._finish(EXIT_WATCHDOG, self._silence('recorder', topic, since, limit))
            return
        if self.mode == 'realtime':
            late = [(p, now - p.last_heard) for p in self.participants]
        elif not (self._tick_complete() if self.tick >= self.last_tick else self._next_allowed()):
            part = self._laggard()
            late = [(part, now - max(part.last_heard, self.published_at))]
        else:
            late = []
        for part, since in late:
            if since > limit:
                owed = self.tick if self.mode == 'realtime' else self._owed_tick(part)
                message = self._silence(part.name, part.topic, since, limit, owed)
                self._finish(EXIT_WATCHDOG, message)
                return
        if self.recorder_window > 0 and not self._recorder_allows(self.tick + 1):
            since = now - max(self.recorder_heard, self.published_at)
            if since > self.timeout:
                self._finish(
                    EXIT_WATCHDOG,
                    self._silence(
                        'recorder',
                        self.resolve_topic_name(topics.RECORD_LATEST),
                        since,
                        self.timeout,
                    ),
                )

    def _owed_tick(self, part: Participant) -> int:
        """The tick whose report `part` has not sent (the one after its last)."""
        return 0 if part.last_stamp_ns < 0 else part.last_stamp_ns // self.period_ns + 1

    def _silence(
        self, name: str, topic: str, since: float, limit: float, tick: int | None = None
    ) -> str:
        tick = self.tick if tick is None else tick
        t = tick * self.period_ns * 1e-9
        return (
            f"participant '{name}' ({topic}) silent for {since:.1f} s "
            f'(timeout {limit:g} s) at sim time t = {t:.9g} s (tick {tick})'
        )

    def _done_tick(self) -> int:
        """The tick the run has reached: lockstep the plants' (the grant runs ahead)."""
        return max(0, self._plants_done()) if self.mode == 'lockstep' else self.tick

    def _report_progress(self, now: float) -> None:
        if now - self.progress_at < self.progress_period:
            return
        tick = self._done_tick()
        rate = (tick - self.progress_tick) / (now - self.progress_at)
        self.progress_at, self.progress_tick = now, tick
        self.report(
            f'ucm_clock progress t_ns={tick * self.period_ns} tick={tick} '
            f'last={self.last_tick} ticks_per_s={rate:.1f}'
        )

    def _finish(self, code: int, failure: str) -> None:
        self.exit_code = code
        self.finished.set_result(code)  # ends the spin slice at once
        self.failure = failure
        now = time.monotonic()
        wall = now - self.wall_start
        # Ticks 1..N after tick 0 was complete; realtime resets wall_start to that moment.
        loop_start = self.wall_start if self.loop_start is None else self.loop_start
        if self.mode == 'realtime':
            loop_start = self.wall_start
        self.ticks_per_s = self.tick / max(now - loop_start, 1e-9)
        if code == EXIT_DONE:
            self.report(
                f'ucm_clock done ticks={self.tick} t_ns={self.tick * self.period_ns} '
                f'wall_s={wall:.3f} start_s={loop_start - self.wall_start:.3f} '
                f'ticks_per_s={self.ticks_per_s:.1f} clock_msgs={self.clock_msgs}'
            )
        else:
            self.report(f'ucm_clock: FAILED {failure}')


def spin_until_finished(node: SimClock, executor) -> int:
    """Spin until the clock has finished or halted (`ucm_nodes.halt`); returns its exit
    code (0 if it halted first)."""
    while node.exit_code is None and rclpy.ok() and not node.halt.halted:
        spin_slice(executor, 0.1, node.finished)
    return EXIT_DONE if node.exit_code is None else node.exit_code


def main(args: list[str] | None = None) -> int:
    return run_node(
        'sim_clock', SimClock, args, spin=spin_until_finished, interrupt_code=EXIT_INTERRUPTED
    )


if __name__ == '__main__':
    run_main(main)

"""The sim clock grants windows of ticks in lockstep (docs/ros_graph.md, "Time and the tick
protocol"): ``/clock = t_K`` lets the plants publish every state up to t_K, the clock extends
the grant once they passed its middle, within the recorder's window, and stops it exactly at
a step, run-until or the end. The clock's callbacks are fed the CDR bytes a plant and a
recorder send (the plant and recorder below follow the protocol's rules); no other node
runs. With a recorder the clock learns the plants' and controllers' progress from its
per-topic report (`ucm_msgs_py.codecs.latest_msg`) only. ``clock.tick`` is the last tick the
clock published on ``/clock``."""

from __future__ import annotations

import time

import numpy as np
import pytest
from rclpy.parameter import Parameter

from ucm_msgs_py import codecs
from ucm_msgs_py.run_encoders import PlantEncoders
from ucm_plants.sim_clock import EXIT_DONE, EXIT_WATCHDOG, SimClock

P_NS = 10_000_000
RUN_ID = 'ucm-test'
ENCODERS = PlantEncoders(['m1', 'm2', 'm3'], RUN_ID)


@pytest.fixture
def make_clock(sim_clocks):
    def make(window: int = 50, grant_window: int = 50, duration: float = 10.0, **extra):
        node = sim_clocks(
            mode='lockstep',
            period=P_NS * 1e-9,
            duration=duration,
            participants=['lattice=lattice/state'],
            followers=['energy=lattice/control'],
            recorder_window=window,
            grant_window=grant_window,
            participant_timeout=2.0,
            run_id=RUN_ID,
            **extra,
        )
        node.report = lambda line: None  # status lines are the launcher's
        node.started = True  # past the start checks: tick 0 is out
        node._publish_tick(0)
        return node

    return make


def _feed(clock: SimClock, topic: str, data) -> None:
    sub = next(s for s in clock.subscriptions if s.topic_name == topic)
    sub.callback(data)


def report(clock: SimClock, state: int, control: int) -> None:
    """The recorder's per-topic report: it has state `state` and control `control`."""
    latest = {'/lattice/state': state * P_NS, '/lattice/control': control * P_NS}
    _feed(clock, '/ucm/record/latest', codecs.latest_msg(clock.resets, latest))


class Loop:
    """A plant that publishes state k as soon as ``/clock`` grants it (its controller answers
    at once) and a recorder that confirms every `every` ticks what is `lag` ticks old."""

    def __init__(self, clock: SimClock, lag: int = 10, every: int = 10) -> None:
        self.clock, self.lag, self.every = clock, lag, every
        self.state = -1  # the plant's last state
        self.progress = -1  # the recorder's confirmed tick
        self.grants = [clock.tick]  # every /clock the clock sent, in order
        self.violations: list[str] = []

    def _note(self) -> None:
        if self.clock.tick != self.grants[-1]:
            self.grants.append(self.clock.tick)

    def confirm(self, tick: int) -> None:
        """The recorder reports state and control `tick` (the controller answers at once)."""
        self.progress = tick
        report(self.clock, tick, tick)
        self._note()

    def step(self) -> bool:
        """The plant's next state if granted (False: it waits for the clock)."""
        if self.state + 1 > self.clock.tick:
            return False
        self.state += 1
        window = self.clock.recorder_window
        if not window:  # without a recorder the clock reads the states
            state = ENCODERS.state(self.state * P_NS, *[np.zeros(3)] * 3)
            _feed(self.clock, '/lattice/state', state)
        if window and self.clock.tick > self.progress + window:
            self.violations.append(f'grant {self.clock.tick} > progress {self.progress} + window')
        if self.clock.tick > self.state + self.clock.grant_window:
            self.violations.append(f'grant {self.clock.tick} > state {self.state} + W')
        self._note()
        if window and self.state % self.every == 0 and self.state - self.lag > self.progress:
            self.confirm(self.state - self.lag)
        return True

    def run(self, limit: int = 100_000) -> None:
        """Until the plant waits for the clock, after the recorder caught up and the
        clock's timer (its 50 ms housekeeping) ran."""
        for _ in range(limit):
            if not self.step():
                if self.clock.recorder_window and self.progress < self.state:
                    self.confirm(self.state)
                self.clock._lockstep_housekeeping(time.monotonic())
                self._note()
                if not self.step():
                    return


@pytest.mark.parametrize('lag', [0, 10, 30])
def test_grants_come_in_windows_within_the_recorders(make_clock, lag):
    clock = make_clock()
    loop = Loop(clock, lag=lag)
    loop.run()
    assert loop.state == clock.last_tick == 1000  # never starved: the whole run
    assert clock.exit_code == EXIT_DONE  # the recorder confirmed the last tick
    assert loop.violations == []
    # A grant moves when the plants passed the middle of the window, by at least
    # W - W/2 - (the recorder's lag + its report interval) ticks when that is positive, and
    # at most once per progress report of the recorder (that moves its window): 50-98 grants
    # for 1000 ticks instead of one per tick; the last one at the end of the run.
    assert loop.grants[-1] == clock.last_tick
    every = loop.every
    per_grant = max(every, clock.grant_window - clock.regrant - lag - every)
    assert len(loop.grants) <= 2 + 1000 // per_grant
    assert len(loop.grants) >= 1000 // clock.grant_window


def test_grant_window_1_is_the_per_tick_protocol(make_clock):
    clock = make_clock(grant_window=1)
    loop = Loop(clock, lag=0, every=1)
    for k in range(200):
        assert clock.tick == k  # tick k granted, k+1 not before state k
        assert loop.step()
    assert loop.grants == list(range(201))


def test_without_a_recorder_the_plants_progress_alone_bounds_the_grant(make_clock):
    clock = make_clock(window=0)
    loop = Loop(clock, lag=0)
    # The clock reads the controls: feed them as the controller sends them.
    while loop.step():
        control = ENCODERS.state(loop.state * P_NS, *[np.zeros(3)] * 3)
        _feed(clock, '/lattice/control', control)
    assert loop.state == 1000 and clock.exit_code == EXIT_DONE
    assert loop.violations == [] and len(loop.grants) <= 2 + 1000 // clock.regrant


def test_pause_stops_at_the_grant_and_steps_grant_exactly(make_clock):
    clock = make_clock()
    loop = Loop(clock, lag=0)
    for _ in range(120):
        loop.step()
    clock._pause_callback(None, _Response())
    granted = clock.tick
    assert granted > loop.state  # the plant has a tail of the window to go
    loop.run()
    assert loop.state == clock.tick == granted  # and stops there: no grant while paused
    assert clock._step_callback(None, _Response()).message == f'stepped to tick {granted + 1}'
    loop.run()
    assert loop.state == clock.tick == granted + 1
    # step N (the live parameter step_ticks), more than a window: exactly N more ticks
    clock.set_parameters([Parameter('step_ticks', value=130)])
    loop.run()
    assert loop.state == clock.tick == granted + 131
    assert clock.paused and clock.steps_left == 0
    clock._resume_callback(None, _Response())
    loop.run()
    assert loop.state == clock.last_tick and clock.exit_code == EXIT_DONE


def test_run_until_grants_up_to_its_tick_and_pauses(make_clock):
    clock = make_clock()
    clock.set_parameters([Parameter('pause_at', value=3.005)])  # the first tick at/after: 301
    loop = Loop(clock, lag=5)
    loop.run()
    assert loop.state == clock.tick == 301 and clock.paused
    assert loop.violations == []
    # set below the grant: the run pauses where the grant ends
    clock._resume_callback(None, _Response())
    for _ in range(30):
        loop.step()
    clock.set_parameters([Parameter('pause_at', value=0.5)])
    clock._try_advance()
    granted = clock.tick
    loop.run()
    assert clock.paused and loop.state == clock.tick == granted


def test_the_watchdog_watches_a_paused_runs_tail(make_clock):
    """Paused while the plant still owes granted ticks: its silence counts (it did not
    before the grants, when a pause stopped the plant at once)."""
    clock = make_clock()
    loop = Loop(clock, lag=0)
    for _ in range(10):
        loop.step()
    loop.confirm(loop.state)  # the recorder has control 9: the plant owes state 10
    clock._pause_callback(None, _Response())
    assert clock.tick > loop.state  # owed: states up to the grant
    later = time.monotonic() + 3.0
    clock.recorder_heard = later  # the recorder's reports kept coming, unchanged
    clock._watchdog(later)  # the plant silent for 3 s > 2 s
    assert clock.exit_code == EXIT_WATCHDOG
    assert "participant 'lattice'" in clock.failure and 'tick 10)' in clock.failure


def test_a_paused_run_that_has_its_grant_is_not_watched(make_clock):
    clock = make_clock()
    loop = Loop(clock, lag=0)
    for _ in range(10):
        loop.step()
    clock._pause_callback(None, _Response())
    loop.run()
    clock._watchdog(time.monotonic() + 30.0)
    assert clock.exit_code is None


class _Response:
    """What a std_srvs/Trigger callback fills in."""

    success = False
    message = ''


@pytest.mark.parametrize('bad', [0, -3])
def test_a_grant_window_below_one_is_refused_naming_it(sim_clocks, bad):
    with pytest.raises(ValueError, match=r'^`grant_window` must be an integer >= 1, got'):
        sim_clocks(mode='lockstep', period=P_NS * 1e-9, grant_window=bad)


def test_a_reset_at_tick_0_is_a_no_op_that_succeeds(make_clock):
    """Paused at tick 0 (a step from ``start_paused``), every report of tick 0 in: the run is
    in its initial state already. The clock answers success and stays at tick 0; it does not
    go back to "stopped", since a plant at tick 0 ignores a second /clock = 0 (a resent
    tick) and the run would wait for a state 0 that never comes."""
    clock = make_clock()
    loop = Loop(clock, lag=0)
    clock._pause_callback(None, _Response())
    assert loop.step() and loop.state == 0
    loop.confirm(0)
    assert clock.tick == 0
    answer = clock._reset_callback(None, _Response())
    assert answer.success and 'already at t = 0' in answer.message
    assert clock.tick == 0 and clock.started and clock.resets == 0
    clock._resume_callback(None, _Response())
    loop.run()
    assert loop.state == clock.last_tick and clock.exit_code == EXIT_DONE

"""In lockstep with a recorder the sim clock reads no state and no control: the recorder's
per-topic report (``/ucm/record/latest``, `ucm_msgs_py.codecs.latest_msg`) gives every
plant's and controller's latest stamp (docs/ros_graph.md, "Time and the tick protocol" 5.,
"Watchdog"). Without a recorder it reads them all. The clock's callbacks are fed the bytes
and messages a plant and a recorder send; no other node runs."""

from __future__ import annotations

import time

import numpy as np
import pytest

from ucm_msgs_py import codecs
from ucm_msgs_py.run_encoders import PlantEncoders
from ucm_plants.sim_clock import EXIT_WATCHDOG, SimClock

P_NS = 10_000_000
RUN_ID = 'ucm-test'


@pytest.fixture
def make_clock(sim_clocks):
    def make(window: int, mode: str = 'lockstep'):
        return sim_clocks(
            mode=mode,
            period=P_NS * 1e-9,
            duration=1.0,
            participants=['lattice=lattice/state'],
            followers=['energy=lattice/control'],
            recorder_window=window,
            participant_timeout=2.0,
            run_id=RUN_ID,
        )

    return make


def _state(k: int) -> bytes:
    q = np.zeros(3)
    return PlantEncoders(['m1', 'm2', 'm3'], RUN_ID).state(k * P_NS, q, q, q)


def _feed(clock: SimClock, topic: str, data) -> None:
    sub = next(s for s in clock.subscriptions if s.topic_name == topic)
    sub.callback(data)


def _report(clock: SimClock, state: int, control: int, resets: int | None = None) -> None:
    latest = {'/lattice/state': state * P_NS, '/lattice/control': control * P_NS}
    resets = clock.resets if resets is None else resets
    _feed(clock, '/ucm/record/latest', codecs.latest_msg(resets, latest))


@pytest.mark.parametrize(('window', 'reads_members'), [(50, False), (0, True)])
def test_the_clock_reads_states_and_controls_only_without_a_recorder(
    make_clock, window, reads_members
):
    clock = make_clock(window)
    subscribed = {s.topic_name for s in clock.subscriptions}
    assert ('/lattice/state' in subscribed) == reads_members
    assert ('/lattice/control' in subscribed) == reads_members
    assert ('/ucm/record/latest' in subscribed) == (not reads_members)
    assert clock.infer == (window > 0)
    assert all(p.inferred == (window > 0) for p in clock.participants)


def test_the_recorders_report_gives_each_member_its_stamp_and_the_progress(make_clock):
    clock = make_clock(50)
    plant, controller = clock.participants
    _report(clock, 5, 4)
    assert (plant.last_stamp_ns, controller.last_stamp_ns) == (5 * P_NS, 4 * P_NS)
    assert clock.recorder_progress_ns == 4 * P_NS  # the lowest: what the file holds
    _report(clock, 3, 3)  # older: the members keep their later stamps
    assert (plant.last_stamp_ns, controller.last_stamp_ns) == (5 * P_NS, 4 * P_NS)


def test_a_report_from_before_a_reset_is_ignored(make_clock):
    """The clock made a reset the recorder had not seen yet: its stamps are of the episode
    before, and would let the clock grant ticks nobody has published."""
    clock = make_clock(50)
    clock.resets = 1
    _report(clock, 7, 7, resets=0)
    assert all(p.last_stamp_ns == -1 for p in clock.participants)
    assert clock.recorder_progress_ns == -1
    _report(clock, 0, 0, resets=1)
    assert clock.recorder_progress_ns == 0


@pytest.mark.parametrize(
    ('control', 'silent', 'owed'),
    [(5, 'lattice', 6), (4, 'energy', 5)],  # the plant has control 5 / waits for it
)
def test_the_watchdog_names_the_plant_or_the_controller(make_clock, control, silent, owed):
    """Tick 6 is out, state 6 does not come: the recorder's report tells a plant that has
    control 5 (a dead plant) from one that waits for it (a dead controller)."""
    clock = make_clock(50)
    clock.started, clock.tick = True, 6
    _report(clock, 5, control)
    assert not clock._next_allowed()
    laggard = clock._laggard()
    assert laggard.name == silent
    assert clock._owed_tick(laggard) == owed
    later = time.monotonic() + 3.0
    clock.recorder_heard = later  # its reports kept coming, unchanged
    clock._watchdog(later)
    assert clock.exit_code == EXIT_WATCHDOG
    assert f"participant '{silent}'" in clock.failure and f'(tick {owed})' in clock.failure


def test_a_silent_recorder_is_named_not_the_members(make_clock):
    """Its reports come at least every 0.1 s: without them the members cannot be judged."""
    clock = make_clock(50)
    clock.started, clock.tick = True, 6
    _report(clock, 5, 5)
    clock._watchdog(time.monotonic() + 3.0)
    assert clock.exit_code == EXIT_WATCHDOG
    assert "participant 'recorder' (/ucm/record/latest) silent for" in clock.failure


def test_a_report_of_another_run_ends_the_run(make_clock):
    clock = make_clock(0)  # without a recorder the clock reads the states
    clock.started = True
    other = PlantEncoders(['m1'], 'ucm-other').state(0, np.zeros(1), np.zeros(1), np.zeros(1))
    _feed(clock, '/lattice/state', other)
    assert clock.exit_code == 1 and 'ucm-other' in clock.failure


def test_the_report_round_trips_and_refuses_other_statuses():
    latest = {'/a/lattice/state': 2**62, '/a/lattice/control': -1}
    assert codecs.latest_from_msg(codecs.latest_msg(3, latest)) == (3, latest)
    other = codecs.latest_msg(0, latest)
    other.name = 'something else'
    with pytest.raises(ValueError, match='not a recorder report'):
        codecs.latest_from_msg(other)

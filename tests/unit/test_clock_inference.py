"""The sim clock infers its followers' (controllers') reports in lockstep with a recorder
(docs/ros_graph.md, "Time and the tick protocol" 5., "Watchdog"): a plant's state t_{k+1}
proves control t_k, the recorder's progress every control up to it. The clock's callbacks
are fed the CDR bytes a plant and a recorder send; no other node runs."""

from __future__ import annotations

import numpy as np
import pytest

from ucm_msgs_py import cdr
from ucm_msgs_py.run_encoders import PlantEncoders
from ucm_plants.sim_clock import SimClock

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
            run_id=RUN_ID,
        )

    return make


def _state(k: int) -> bytes:
    q = np.zeros(3)
    return PlantEncoders(['m1', 'm2', 'm3'], RUN_ID).state(k * P_NS, q, q, q)


def _feed(clock: SimClock, topic: str, data: bytes) -> None:
    sub = next(s for s in clock.subscriptions if s.topic_name == topic)
    sub.callback(data)


@pytest.mark.parametrize(('window', 'reads_controls'), [(50, False), (0, True)])
def test_the_clock_reads_the_controls_only_without_a_recorder(make_clock, window, reads_controls):
    clock = make_clock(window)
    subscribed = {s.topic_name for s in clock.subscriptions}
    assert '/lattice/state' in subscribed
    assert ('/lattice/control' in subscribed) == reads_controls
    assert ('/ucm/record/progress' in subscribed) == (window > 0)
    assert clock.infer == (window > 0)


def test_a_state_proves_the_previous_control_and_the_progress_the_rest(make_clock):
    clock = make_clock(50)
    plant, controller = clock.participants
    assert controller.inferred and controller.proven_by == ['lattice']
    _feed(clock, '/lattice/state', _state(5))
    assert plant.last_stamp_ns == 5 * P_NS
    assert controller.last_stamp_ns == 4 * P_NS  # state 5 was integrated with control 4
    _feed(clock, '/ucm/record/progress', cdr.encode_clock(5 * P_NS))
    assert controller.last_stamp_ns == 5 * P_NS  # the recorder has control 5
    _feed(clock, '/ucm/record/progress', cdr.encode_clock(3 * P_NS))  # older: no step back
    assert controller.last_stamp_ns == 5 * P_NS


@pytest.mark.parametrize(
    ('progress_tick', 'silent', 'owed'),
    [(5, 'lattice', 6), (4, 'energy', 5)],  # the plant has control 5 / waits for it
)
def test_the_watchdog_names_the_plant_or_the_controller(make_clock, progress_tick, silent, owed):
    """Tick 6 is out, state 6 does not come: the recorder's progress tells a plant that has
    control 5 (a dead plant) from one that waits for it (a dead controller)."""
    clock = make_clock(50)
    clock.started, clock.tick = True, 6
    _feed(clock, '/lattice/state', _state(5))
    _feed(clock, '/ucm/record/progress', cdr.encode_clock(progress_tick * P_NS))
    assert not clock._next_allowed()
    laggard = clock._laggard()
    assert laggard.name == silent
    assert clock._owed_tick(laggard) == owed


def test_a_report_of_another_run_ends_the_run(make_clock):
    clock = make_clock(50)
    clock.started = True
    other = PlantEncoders(['m1'], 'ucm-other').state(0, np.zeros(1), np.zeros(1), np.zeros(1))
    _feed(clock, '/lattice/state', other)
    assert clock.exit_code == 1 and 'ucm-other' in clock.failure

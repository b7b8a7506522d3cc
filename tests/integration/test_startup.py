"""Start-up of a lockstep run with a recorder: no discovery stall before tick 0
(docs/ros_graph.md, "Start"; `ucm_nodes.dds`).

With Fast DDS's default announcement periods (5 x 0.1 s, then every 3 s) about half of the
runs waited 1.3-2.8 s between "every node built" and tick 0 (a participant that started
after another's initial burst is found at the next periodic announcement); with the ucm
profile that phase is the clock's `settle` (0.3 s) plus polling. Bound 1.5 s: five times
the expected 0.3-0.4 s, half the stall; measured at load average 6-9 on the 2 shared
cores: 0.31-0.39 s.
"""

from __future__ import annotations

from graph_helpers import PERIOD, small_scenario
import pytest

from ucm_bringup.launch import run_graph

pytestmark = pytest.mark.ros

RUNS = 3
BOUND_S = 1.5


def test_lockstep_runs_with_a_recorder_reach_tick_0_without_a_discovery_stall(tmp_path):
    scenario = small_scenario()
    phases = []
    for i in range(RUNS):
        summary = run_graph(
            scenario, mode='lockstep', out=tmp_path / f'start_{i}.mcap', duration=5 * PERIOD,
            control_period=PERIOD, show_progress=False,
        )  # fmt: skip
        assert summary.ok, (summary.failed, summary.reason)
        assert summary.ready_s is not None and summary.first_tick_s >= summary.ready_s
        phases.append((summary.first_tick_s - summary.ready_s, summary.start_s))
    print('built -> tick 0 sent, tick 0 sent -> complete [s]:', phases)
    for match_s, start_s in phases:
        assert match_s < BOUND_S and start_s < BOUND_S, phases

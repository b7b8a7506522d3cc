"""Start-up of a lockstep run with a recorder: no discovery stall before tick 0
(docs/ros_graph.md, "Start"; `ucm_nodes.dds`).

With Fast DDS's default announcement periods (5 x 0.1 s, then every 3 s) about half of the
runs waited 1.3-2.8 s between "every node built" and tick 0 (a participant that started
after another's initial burst is found at the next periodic announcement); with the ucm
profile that phase is the clock's `settle` (0.3 s) plus polling (0.31-0.39 s measured at
load average 6-9 on 2 shared cores; `scripts/bench ros --only startup` measures it). How
long it takes depends on the host, so the test asserts what bounds it: every node process
gets the profile, and the profile announces a new participant often enough (20 x 50 ms,
then every 0.5 s, against 3 s), and runs with a recorder reach tick 0.
"""

from __future__ import annotations

import xml.etree.ElementTree as ElementTree

from graph_helpers import PERIOD, small_scenario
import pytest

from ucm_bringup.launch import node_env, run_graph
from ucm_nodes import dds

pytestmark = pytest.mark.ros

RUNS = 3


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


def test_every_node_gets_the_profile_that_announces_participants_often():
    env = node_env({})
    assert env[dds.PROFILES_VARIABLE] == dds.DDS_PROFILE
    assert node_env({dds.PROFILES_VARIABLE: '/mine.xml'})[dds.PROFILES_VARIABLE] == '/mine.xml'
    ns = {'p': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
    config = ElementTree.parse(dds.DDS_PROFILE).find('.//p:discovery_config', ns)
    initial = config.find('p:initialAnnouncements', ns)
    assert int(initial.find('p:count', ns).text) == 20
    assert int(initial.find('p:period/p:nanosec', ns).text) == 50_000_000
    assert int(config.find('p:leaseAnnouncement/p:nanosec', ns).text) == 500_000_000

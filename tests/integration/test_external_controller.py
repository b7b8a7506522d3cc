"""``ucm run --controller external``: a foreign node drives the plant in lockstep.

examples/pd_controller.py (rclpy only) holds the lattice's mass 51 at a set point: two runs
record bit-identical states and controls, and every control is the PD law of the recorded
state it answers. A foreign control with the wrong names, length, a NaN, a stamp that is not
the state's or a writer the plant cannot match is named and refused; no controller at all
ends the run with one line naming the topic. Every graph is the `ucm_graph` fixture's.
"""

from __future__ import annotations

from pathlib import Path
import runpy
import sys

from graph_helpers import recorded_states
import numpy as np
import pytest

from ucm_bringup.mcap_reader import read_run

pytestmark = pytest.mark.ros

EXAMPLE = Path(__file__).resolve().parents[2] / 'examples' / 'pd_controller.py'
# mass 51 of the homogeneous lattice, released from q51 = 3 m, is the only actuated one
PD_SET = ['control.law=none', 'control.actuators=[51]']
PERIOD = 0.01


def _pd_run(ucm_graph, duration: float) -> dict[str, np.ndarray]:
    graph = ucm_graph('ex1_homogeneous', controller='external', set=PD_SET,
                      duration=duration, control_period=PERIOD, start_paused=False)  # fmt: skip
    graph.popen([sys.executable, str(EXAMPLE)])
    code = graph.wait()
    assert code == 0, graph.output()[-3000:]
    text = graph.output()
    assert f'ROS_DOMAIN_ID={graph.domain_id}' in text and graph.run_id in text
    return recorded_states(graph.recording)


def test_the_pd_example_drives_the_plant_deterministically(ucm_graph):
    duration = 4.0
    a, b = _pd_run(ucm_graph, duration), _pd_run(ucm_graph, duration)
    for key in ('stamp', 'q', 'v', 'effort', 'control_stamp', 'control', 'clock'):
        assert a[key].shape == b[key].shape and np.array_equal(a[key], b[key]), key
    ticks = np.arange(round(duration / PERIOD) + 1) * round(PERIOD * 1e9)
    assert np.array_equal(a['stamp'], ticks) and np.array_equal(a['control_stamp'], ticks)
    # every control is the PD law of the state of its stamp (the same float64 operations)
    pd = runpy.run_path(str(EXAMPLE))
    i = 50  # m51
    law = -pd['KP'] * (a['q'][:, i] - pd['Q_SET']) - pd['KD'] * a['v'][:, i]
    assert np.array_equal(a['control'][:, 0], law)
    # ... held over the next tick by the plant
    assert np.array_equal(a['effort'][1:, i], a['control'][:-1, 0])
    # the mass left q = 3 m and is held near the set point
    assert a['q'][0, i] == 3.0
    assert abs(a['q'][-1, i] - pd['Q_SET']) < 0.1 * abs(a['q'][0, i] - pd['Q_SET'])


# (case, the foreign control's fault, what the plant's one line names)
_FOREIGN = """
import math, sys
import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile
from sensor_msgs.msg import JointState
case = sys.argv[1]
rclpy.init()
node = rclpy.create_node('foreign')
durable = DurabilityPolicy.VOLATILE if case == 'qos' else DurabilityPolicy.TRANSIENT_LOCAL
qos = QoSProfile(depth=100, durability=durable)
pub = node.create_publisher(JointState, 'lattice/control', qos)
def answer(state):
    msg = JointState(header=state.header, name=['m51'], effort=[1.0])
    if case == 'names':
        msg.name = ['m50']
    elif case == 'length':
        msg.effort = [1.0, 2.0]
    elif case == 'nan':
        msg.effort = [math.nan]
    elif case == 'stamp':
        msg.header.stamp.nanosec += 1
    elif case == 'stops' and state.header.stamp.nanosec >= 200_000_000:
        return  # answers the states before t = 0.2 s, then none
    pub.publish(msg)
node.create_subscription(JointState, 'lattice/state', answer, 10)
rclpy.spin(node)
"""
CASES = {
    'names': "`name` must be the actuated coordinates ['m51'], got ['m50']",
    'length': '`effort` has 2 values for 1 names',
    'nan': '`effort` of m51 is nan',
    'stamp': '`header.stamp` must be that of the state it answers, 0 ns',
    'qos': 'offers reliable, volatile; a lockstep control must be published reliable and '
    'transient_local',
}


@pytest.mark.parametrize('case', list(CASES))
def test_a_foreign_control_that_is_wrong_is_named_and_refused(ucm_graph, case):
    graph = ucm_graph('ex1_homogeneous', controller='external', set=PD_SET, duration=1.0,
                      control_period=PERIOD, start_paused=False)  # fmt: skip
    graph.popen([sys.executable, '-c', _FOREIGN, case])
    assert graph.wait() == 1
    verdict = [line for line in graph.output().splitlines() if line.startswith('ucm run: FAILED')]
    assert len(verdict) == 1, graph.output()[-3000:]
    assert '(plant)' in verdict[0] and '/lattice/control' in verdict[0], verdict[0]
    assert CASES[case] in verdict[0], verdict[0]
    assert 'Traceback' not in graph.output()
    # never applied: no state after tick 0 (or, for the QoS, none at all)
    states = read_run(graph.recording).topics.get('/lattice/state', []) if (
        graph.recording.exists()
    ) else []  # fmt: skip
    assert len(states) <= 1


def test_no_controller_ends_the_run_in_one_line_naming_the_topic(ucm_graph):
    graph = ucm_graph('ex1_homogeneous', controller='external', set=PD_SET, duration=1.0,
                      control_period=PERIOD, timeout=3.0, start_paused=False)  # fmt: skip
    assert graph.wait() == 1
    verdict = [line for line in graph.output().splitlines() if line.startswith('ucm run: FAILED')]
    assert len(verdict) == 1, graph.output()[-3000:]
    assert 'no controller answered /lattice/state on /lattice/control within 3 s' in verdict[0]


def test_a_controller_that_stops_answering_is_named_by_the_watchdog(ucm_graph):
    graph = ucm_graph('ex1_homogeneous', controller='external', set=PD_SET, duration=1.0,
                      control_period=PERIOD, timeout=3.0, start_paused=False)  # fmt: skip
    graph.popen([sys.executable, '-c', _FOREIGN, 'stops'])
    assert graph.wait() == 3  # the watchdog
    verdict = [line for line in graph.output().splitlines() if line.startswith('ucm run: FAILED')]
    assert len(verdict) == 1, graph.output()[-3000:]
    assert "participant 'external_controller' (/lattice/control) silent for" in verdict[0]
    assert 'at sim time t = 0.2 s (tick 20)' in verdict[0], verdict[0]
    rec = recorded_states(graph.recording)
    assert rec['control_stamp'][-1] == 190_000_000 and rec['stamp'][-1] == 200_000_000

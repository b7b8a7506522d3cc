"""Relative topic names, namespaces and the one definition of the offered QoS."""

from __future__ import annotations

import os

import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, ReliabilityPolicy

from ucm_bringup.launch import RunConfig, graph_nodes, graph_parameters, shared_graph_nodes
from ucm_dynamics import scenarios
from ucm_msgs_py import qos, topics
from ucm_nodes.params import parse_counts


def test_relative_names_move_with_the_namespace_but_clock():
    assert topics.relative('/lattice/state') == 'lattice/state'
    assert topics.relative('/robot1/lattice/state', '/robot1') == 'lattice/state'
    assert topics.relative('/robot1/lattice/state', 'robot1/') == 'lattice/state'
    assert topics.relative('/robot2/lattice/state', '/robot1') == '/robot2/lattice/state'
    assert topics.relative('/clock', '/robot1') == '/clock'
    assert topics.split_namespace('/a/b/lattice/state') == ('/a/b', '/lattice/state')
    assert topics.split_namespace('/lattice/state') == ('', '/lattice/state')
    assert topics.normalise_namespace('/') == '' and topics.normalise_namespace('r1/') == '/r1'
    with pytest.raises(ValueError, match='`namespace`'):
        topics.normalise_namespace('/1robot')
    assert parse_counts(['lattice/state=3', '/clock=1'], 'w') == {'lattice/state': 3,
                                                                  '/clock': 1}  # fmt: skip
    with pytest.raises(ValueError, match='`w`'):
        parse_counts(['=3'], 'w')


@pytest.mark.parametrize('ns', ['', '/robot1'])
def test_offered_qos_is_the_lockstep_protocols(ns):
    state = qos.offered_qos(topics.state_topic('lattice', ns), 200)
    assert state.durability == DurabilityPolicy.TRANSIENT_LOCAL and state.depth == 200
    assert state.reliability == ReliabilityPolicy.RELIABLE
    assert state.history == HistoryPolicy.KEEP_LAST
    control = qos.offered_qos(topics.control_topic('lattice', ns))
    assert control.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert control.depth == qos.LOSSLESS_DEPTH
    energy = qos.offered_qos(topics.energy_topic('lattice', ns), 64)
    assert energy.durability == DurabilityPolicy.VOLATILE and energy.depth == 64
    assert qos.offered_qos(topics.markers_topic('lattice', ns), 64).depth == 100  # fixed
    assert qos.offered_qos('/clock', 7).durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert qos.offered_qos('/lattice/other') is None
    # the reader's request stays volatile: it matches volatile and transient-local writers
    assert qos.qos_for_topic('/lattice/state').durability == DurabilityPolicy.VOLATILE


@pytest.mark.parametrize(
    'topic',
    ['/clock', '/lattice/state', '/r1/gyros/control', '/beam/wrench', '/lattice/energy',
     '/gyros/constraint_error', '/beam/markers', '/lattice/other'],
)  # fmt: skip
@pytest.mark.parametrize('depth', [None, 1, 64])
def test_a_policy_is_recorded_as_the_profile_the_publisher_offers(topic, depth):
    """The embedded run writes `offered_policy` without rclpy; a node offers `offered_qos`:
    their rosbag2 YAML must be one text (rosbag2 replays with it)."""
    policy, profile = qos.offered_policy(topic, depth), qos.offered_qos(topic, depth)
    if policy is None:
        assert profile is None
        return
    assert qos.rosbag2_qos_yaml(policy) == qos.rosbag2_qos_yaml(profile)
    assert qos.rosbag2_qos_yaml([policy, policy]) == qos.rosbag2_qos_yaml([profile, profile])
    (parsed,) = qos.qos_from_rosbag2_yaml(qos.rosbag2_qos_yaml(policy))
    assert parsed == profile


def test_named_profiles_are_their_policies():
    assert qos.STATE.profile() == qos.STATE_QOS
    assert qos.STATE_QOS is qos.STATE_QOS  # built once
    assert qos.STATIC_QOS.durability == DurabilityPolicy.TRANSIENT_LOCAL
    assert qos.STATIC_QOS.depth == 1
    assert qos.TIME_SOURCE_QOS.reliability == ReliabilityPolicy.BEST_EFFORT
    assert qos.lockstep_qos(qos.STATE_QOS) == qos.LOCKSTEP_STATE_QOS
    with pytest.raises(AttributeError, match='NO_SUCH_QOS'):
        qos.NO_SUCH_QOS  # noqa: B018


def _small():
    return scenarios.load('ex1_homogeneous', {'lattice.n': 11, 'initial.q': {6: 3.0},
                                              'control.actuators': [8, 9]})  # fmt: skip


def test_params_name_topics_relative_to_each_nodes_namespace():
    sc = _small()
    nodes = graph_nodes(sc, record=True, namespace='robot1')
    assert {n.namespace for n in nodes} == {'/robot1'}
    assert nodes[1].publishes[0] == '/robot1/lattice/state'
    params = graph_parameters(sc, nodes, RunConfig(), duration=1.0, control_period=0.01,
                              out=None)  # fmt: skip
    assert set(params) == {'/robot1/ucm_recorder', '/robot1/lattice', '/robot1/energy',
                           '/robot1/sim_clock'}  # fmt: skip
    clock = params['/robot1/sim_clock']
    assert clock['participants'] == ['robot1/lattice=lattice/state']
    assert clock['followers'] == ['robot1/energy=lattice/control']
    # lockstep with a recorder: the state's readers are the controller and the recorder (the
    # clock reads the recorder's per-topic report), the control's the plant and the recorder
    waits = clock['wait_subscribers']
    assert {'lattice/state=2', 'lattice/control=2', '/clock=1'} <= set(waits), waits
    assert params['/robot1/ucm_recorder']['topics'][0] == '/clock'
    assert params['/robot1/ucm_recorder']['clock_from'] == 'lattice/state'


def test_shared_graph_one_clock_in_the_root_for_plants_in_namespaces():
    a, b = _small(), _small()
    nodes = shared_graph_nodes([('robot1', a), ('robot2', b)], record=True)
    labels = [n.label for n in nodes]
    assert labels == ['recorder', 'robot1/plant', 'robot1/controller', 'robot2/plant',
                      'robot2/controller', 'clock']  # fmt: skip
    params = graph_parameters(a, nodes, RunConfig(), duration=1.0, control_period=0.01,
                              out=None)  # fmt: skip
    clock = params['sim_clock']
    assert clock['participants'] == ['robot1/lattice=robot1/lattice/state',
                                     'robot2/lattice=robot2/lattice/state']  # fmt: skip
    assert params['/robot2/lattice']['controlled'] is True
    assert 'robot2/lattice/control' in params['ucm_recorder']['topics']
    with pytest.raises(ValueError, match='distinct'):
        shared_graph_nodes([('r', a), ('/r', b)], record=False)


def test_match_gate_resolves_relative_wait_matched_in_the_nodes_namespace():
    """`wait_matched: [lattice/state=3]` of a node in /robot1 is its /robot1/lattice/state
    writer: the gate waits for it (a name that did not resolve would open the gate at once)."""
    import rclpy
    from rclpy.context import Context
    from sensor_msgs.msg import JointState

    from ucm_nodes.gate import MatchGate

    context = Context()
    rclpy.init(context=context, domain_id=int(os.environ['ROS_DOMAIN_ID']))  # this session's
    try:
        node = rclpy.create_node('lattice', namespace='/robot1', context=context)
        pub = node.create_publisher(JointState, 'lattice/state', 10)
        gate = MatchGate(node, [pub], {'lattice/state': 3, '/clock': 1})
        assert pub.topic_name == '/robot1/lattice/state'
        assert gate.required == {'/robot1/lattice/state': 3} and not gate.opened
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_node_env_sets_the_discovery_range():
    from ucm_bringup.launch import node_env

    assert node_env({}, 'localhost')['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    env = node_env({'FASTRTPS_DEFAULT_PROFILES_FILE': 'mine.xml'}, 'subnet')
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'
    assert env['FASTRTPS_DEFAULT_PROFILES_FILE'] == 'mine.xml'  # the user's profile stays
    with pytest.raises(ValueError, match='`discovery`'):
        node_env({}, 'internet')


@pytest.mark.parametrize(
    ('mode', 'record', 'control_readers'),
    [('lockstep', True, 2), ('lockstep', False, 2), ('realtime', True, 3)],
)
def test_the_clock_reads_the_controls_only_without_a_lockstep_recorder(
    mode, record, control_readers
):
    """Lockstep with a recorder: the clock infers the controls (a state k+1 proves control
    k, the recorder's progress the rest), so the controller waits for 2 matched readers of
    its control (plant, recorder); without a recorder (plant, clock) or in realtime (plant,
    clock, recorder) the clock reads them."""
    sc = _small()
    nodes = graph_nodes(sc, record=record)
    params = graph_parameters(
        sc, nodes, RunConfig(mode=mode), duration=1.0, control_period=0.01, out=None
    )
    assert f'lattice/control={control_readers}' in params['energy']['wait_matched']
    assert params['sim_clock']['followers'] == ['energy=lattice/control']
    assert (params['sim_clock']['recorder_window'] > 0) == (record and mode == 'lockstep')

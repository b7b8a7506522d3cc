"""A good ROS 2 citizen: offered QoS in the recording, namespaces, nodes started by hand.

Physics asserted: a namespaced run, a graph of two plants stepped by one sim clock and a
run of nodes started by hand from `ucm show --ros-params` files each equal the embedded
sample-and-hold run of their scenario bit for bit (docs/ros_graph.md, "Namespaces", "By
hand"); the recorded ``offered_qos_profiles`` are what the live publishers offer.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import subprocess
import threading
import time

from graph_helpers import PERIOD, PYTHON, REPO, SMALL_SET, small_scenario, stop_nodes
import numpy as np
import pytest
import yaml

from ucm_bringup import analysis
from ucm_bringup.embedded import run_embedded
from ucm_bringup.launch import history_depth, run_graph, run_shared_graph
from ucm_bringup.mcap_reader import read_channels, read_run
from ucm_msgs_py import codecs, topics
from ucm_msgs_py.tf import TF

pytestmark = pytest.mark.ros

DURATION = 1.0
#: topics that stay global in a namespace: the one sim clock, the frames in `world`
GLOBAL = {topics.CLOCK, TF}


def embedded_states(scenario, tmp: Path, name: str, duration: float = DURATION):
    """The embedded sample-and-hold run of `scenario` (period PERIOD) as arrays."""
    out = run_embedded(scenario, tmp / f'{name}.mcap', duration=duration, control_period=PERIOD)
    return states_of(out, topics.state_topic(scenario.plant))


def states_of(path: Path, topic: str, control: str | None = None):
    """(stamps [ns], q, v, effort) of `topic` in a recording, and the controls' efforts."""
    run = read_run(path)
    rows = [codecs.state_from_msg(m) for _, m in run.topics[topic]]
    control = control or topic.rsplit('/', 1)[0] + '/control'
    efforts = [codecs.control_from_msg(m)[2] for _, m in run.topics.get(control, [])]
    return (
        np.array([r[0] for r in rows], dtype=np.int64),
        np.array([r[1] for r in rows]),
        np.array([r[2] for r in rows]),
        np.array(efforts),
    )


def assert_same_run(got, expected) -> None:
    for a, b, what in zip(got, expected, ('stamp', 'q', 'v', 'control'), strict=True):
        assert a.shape == b.shape, what
        assert np.array_equal(a, b), what  # bit for bit


def frames_of(path: Path):
    """(stamps [ns], bodies, translations (k, f, 3)) of a recording's ``/tf`` (the frames'
    names without the run id, which differs from run to run)."""
    run = read_run(path)
    stamps, bodies, where = [], set(), []
    for _, msg in run.topics[TF]:
        t = msg.transforms[0].header.stamp
        stamps.append(t.sec * 10**9 + t.nanosec)
        bodies.add(tuple(x.child_frame_id.rpartition('/')[2] for x in msg.transforms))
        where.append(
            [[getattr(x.transform.translation, a) for a in 'xyz'] for x in msg.transforms]
        )
    return np.array(stamps, dtype=np.int64), bodies, np.array(where)


def assert_same_frames(got: Path, expected: Path) -> None:
    """The frames of two recordings of one run, lockstep and embedded: bit for bit."""
    (s0, b0, w0), (s1, b1, w1) = frames_of(got), frames_of(expected)
    assert np.array_equal(s0, s1) and b0 == b1 and len(b0) == 1
    assert w0.shape == w1.shape and np.array_equal(w0, w1)


UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'


class GraphWatcher:
    """A node on the test's domain that samples, while a run is going, who publishes each
    topic with which reliability and durability (what DDS discovery reports). With
    `release`, it resumes a clock that started paused once every topic has a publisher
    whose node is known."""

    def __init__(self, wanted: list[str], release: bool = False):
        import rclpy
        from rclpy.context import Context

        self.rclpy, self.wanted = rclpy, wanted
        self.context = Context()
        rclpy.init(context=self.context, domain_id=int(os.environ['ROS_DOMAIN_ID']))
        self.node = rclpy.create_node('ucm_test_graph_watcher', context=self.context)
        self.seen: dict[str, set] = {}
        self.release = release
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._poll, daemon=True)
        self.thread.start()

    def _poll(self) -> None:
        deadline = time.monotonic() + 90
        while not self.stop.is_set():
            for topic in self.wanted:
                for info in self.node.get_publishers_info_by_topic(topic):
                    q = info.qos_profile
                    entry = (info.node_name, q.reliability.name.lower(), q.durability.name.lower())
                    self.seen.setdefault(topic, set()).add(entry)
            if self.release and (self._all_named() or time.monotonic() > deadline):
                self.release = False
                _clock_ctl('resume')  # every publisher was seen (or time is up: asserts tell)
            time.sleep(0.05)

    def _all_named(self) -> bool:
        """Every wanted topic has a publisher whose node is known: rmw learns a remote
        node's name (ros_discovery_info) after its endpoints, and reports
        ``_NODE_NAME_UNKNOWN_`` until then."""
        return all(
            any(name != UNKNOWN_NODE for name, _, _ in self.seen.get(topic, ()))
            for topic in self.wanted
        )

    def close(self) -> dict[str, set]:
        self.stop.set()
        self.thread.join(5)
        self.node.destroy_node()
        self.rclpy.shutdown(context=self.context)
        return self.seen


def test_recorded_offered_qos_is_what_the_publishers_offer(tmp_path):
    """For a lockstep recording, each channel's ``offered_qos_profiles`` names the QoS of the
    node that publishes it: reliability and durability as the live graph reports them (state,
    control and /clock transient local, the lockstep protocol's), history keep_last with the
    run's ``history_depth`` (markers and parameter changes: their fixed 100)."""
    scenario = small_scenario()
    plant = scenario.plant
    changes = [topics.parameter_changes_topic(node) for node in (plant, 'energy')]
    wanted = [topics.CLOCK, *topics.plant_topics(plant), topics.markers_topic(plant), *changes]
    watcher = GraphWatcher(wanted, release=True)
    try:
        summary = run_graph(
            scenario,
            mode='lockstep',
            out=tmp_path / 'run.mcap',
            duration=DURATION,
            control_period=PERIOD,
            participant_timeout=10.0,
            show_progress=False,
            node_overrides={'sim_clock': {'start_paused': True}},  # until the watcher saw all
        )
    finally:
        seen = watcher.close()
    assert summary.ok, (summary.failed, summary.reason, summary.logs)
    depth = history_depth(scenario, 'lockstep', 50)
    publisher = {topics.CLOCK: 'sim_clock', topics.state_topic(plant): plant,
                 topics.energy_topic(plant): plant, topics.markers_topic(plant): plant,
                 topics.control_topic(plant): 'energy',
                 topics.wrench_topic(plant): 'energy', changes[0]: plant,
                 changes[1]: 'energy'}  # fmt: skip
    channels = read_channels(summary.out)
    assert set(channels) == set(publisher) | {TF}  # /tf: the recorder's own
    for topic, node in publisher.items():
        recorded = yaml.safe_load(channels[topic].metadata['offered_qos_profiles'])
        live = {(r, d) for name, r, d in seen[topic] if name == node}
        assert live, (topic, seen.get(topic))
        assert {(p['reliability'], p['durability']) for p in recorded} == live, topic
        assert all(p['history'] == 'keep_last' for p in recorded), topic
        want_depth = 100 if topic.endswith(('/markers', '/parameter_changes')) else depth
        assert [p['depth'] for p in recorded] == [want_depth], topic
    state_qos = yaml.safe_load(
        channels[topics.state_topic(plant)].metadata['offered_qos_profiles']
    )
    assert state_qos[0]['durability'] == 'transient_local'  # was recorded volatile (issue 12)
    # The embedded run writes the same policies (no publishers there: the definitions).
    emb = run_embedded(scenario, tmp_path / 'emb.mcap', duration=DURATION, control_period=PERIOD)
    for topic, channel in read_channels(emb).items():
        policies = yaml.safe_load(channel.metadata['offered_qos_profiles'])
        ros = yaml.safe_load(channels[topic].metadata['offered_qos_profiles'])
        assert [(p['reliability'], p['durability']) for p in policies] == [
            (p['reliability'], p['durability']) for p in ros
        ], topic


def test_two_plants_in_namespaces_share_one_clock_and_each_equals_its_embedded_run(tmp_path):
    """Two lattices with different targets (H* = 50 J and 40 J) in /robot1 and /robot2, one
    sim clock stepping both in lockstep, one recorder: every topic but /clock is namespaced,
    and each plant's recording equals its own embedded sample-and-hold run bit for bit."""
    a = small_scenario(**{'control.h_star': 50.0})
    b = small_scenario(**{'control.h_star': 40.0, 'initial.q': {5: 2.5}})
    summary = run_shared_graph(
        [('robot1', a), ('/robot2', b)],
        mode='lockstep',
        out=tmp_path / 'shared.mcap',
        duration=DURATION,
        control_period=PERIOD,
        participant_timeout=10.0,
        show_progress=False,
    )
    assert summary.ok, (summary.failed, summary.reason, summary.logs)
    channels = set(read_channels(summary.out))
    for ns in ('/robot1', '/robot2'):
        assert {f'{ns}/lattice/{s}' for s in ('state', 'control', 'wrench', 'energy')} <= channels
    assert all(t in GLOBAL or t.startswith(('/robot1/', '/robot2/')) for t in channels)
    got_a = states_of(summary.out, '/robot1/lattice/state')
    got_b = states_of(summary.out, '/robot2/lattice/state')
    assert got_a[0].size == round(DURATION / PERIOD) + 1
    assert_same_run(got_a, embedded_states(a, tmp_path, 'a'))
    assert_same_run(got_b, embedded_states(b, tmp_path, 'b'))
    assert not np.array_equal(got_a[1], got_b[1])  # two different runs, not one twice


def _ucm(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(REPO / 'scripts' / 'ucm'), *args],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=cwd,
        env=dict(os.environ),
    )


def _describe(node_name: str, names: list[str]):
    """describe_parameters and get_parameters of a live node, from this process."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter_client import AsyncParameterClient

    context = Context()
    rclpy.init(context=context, domain_id=int(os.environ['ROS_DOMAIN_ID']))
    node = rclpy.create_node('ucm_test_param_client', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        client = AsyncParameterClient(node, node_name)
        assert client.wait_for_services(timeout_sec=20), f'no parameter services of {node_name}'
        out = []
        for future in (client.describe_parameters(names), client.get_parameters(names)):
            executor.spin_until_future_complete(future, timeout_sec=20)
            out.append(future.result())
        return out
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)


def test_nodes_started_by_hand_from_ros_params_files_in_a_namespace(tmp_path):
    """`ucm show NAME --ros-params DIR` writes one params file per node; the four nodes
    started by hand (`python -m ... --ros-args -r __ns:=/robot1 --params-file F`) run the
    scenario in /robot1: the plant's parameters read back through a parameter client (float
    ranges round-trip exactly), the recording is namespaced, `ucm analyze`'s loader reads
    it, and it equals the embedded sample-and-hold run bit for bit."""
    sets = [*SMALL_SET, f'run.duration={DURATION}', f'run.control_period={PERIOD}']
    show = _ucm('show', 'ex1_homogeneous', '--ros-params', str(tmp_path / 'p'),
                *[x for s in sets for x in ('--set', s)], cwd=tmp_path)  # fmt: skip
    assert show.returncode == 0, show.stderr
    commands = [line.split() for line in show.stdout.splitlines() if line.startswith('python')]
    modules = ['ucm_bringup.record', 'ucm_plants.lattice', 'ucm_controllers.energy',
               'ucm_plants.sim_clock']  # fmt: skip
    assert [c[2] for c in commands] == modules
    for name in ('ucm_recorder', 'lattice', 'energy', 'sim_clock'):
        doc = yaml.safe_load((tmp_path / 'p' / f'{name}.yaml').read_text())
        assert list(doc) == [f'/**/{name}'] and 'ros__parameters' in doc[f'/**/{name}']
    env = dict(os.environ, PYTHONUNBUFFERED='1')
    env.setdefault(
        'FASTRTPS_DEFAULT_PROFILES_FILE',
        str(REPO / 'ros_ws/src/ucm_nodes/ucm_nodes/dds_profile.xml'),
    )
    procs = []
    try:
        for cmd in commands:
            cmd = [PYTHON, *cmd[1:4], '-r', '__ns:=/robot1', *cmd[4:]]
            procs.append(subprocess.Popen(cmd, cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                                          stderr=subprocess.STDOUT, text=True))  # fmt: skip
        clock = procs[-1]
        out, _ = clock.communicate(timeout=120)
        assert clock.returncode == 0, out
        assert 'ucm_clock done ticks=100' in out
        described, values = _describe('/robot1/lattice', ['integrator.rtol', 'lattice.n'])
        rtol = described.descriptors[0].floating_point_range[0]
        assert (rtol.from_value, rtol.to_value) == (0.0, 1.0)  # the schema's bounds, exactly
        assert values.values[1].integer_value == 11
    finally:
        stop_nodes(procs)
    recording = tmp_path / 'run.mcap'
    channels = read_channels(recording)
    assert {'/clock', '/robot1/lattice/state', '/robot1/lattice/control'} <= set(channels)
    scenario = small_scenario()
    expected = embedded_states(scenario, tmp_path, 'emb')
    assert_same_run(states_of(recording, '/robot1/lattice/state'), expected)
    assert_same_frames(recording, tmp_path / 'emb.mcap')
    rec = analysis.load_recording(recording)  # analysis reads a namespaced recording
    assert np.array_equal(rec.q, expected[1]) and rec.control.shape == expected[3].shape
    assert rec.metadata['ucm_run']['scenario'] == 'ex1_homogeneous'


def _clock_ctl(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([PYTHON, '-m', 'ucm_plants.clock_ctl', *args], capture_output=True,
                          text=True, timeout=60, env=dict(os.environ))  # fmt: skip


def _wait_for_clock_state(code: int, deadline: float) -> bool:
    """Poll `clock_ctl state` until the clock reports SimulationState `code`."""
    while time.monotonic() < deadline:
        state = _clock_ctl('state')
        if state.returncode == 0 and f'"state": {code}' in state.stdout:
            return True
        time.sleep(0.2)
    return False


def _operated_run(scenario, out: Path, operate, clock_parameters: dict):
    """`run_graph` of `scenario` in lockstep while `operate()` drives the clock from a
    thread (`clock_ctl`); the run's summary."""
    worker = threading.Thread(target=operate, daemon=True)
    worker.start()
    summary = run_graph(
        scenario,
        mode='lockstep',
        out=out,
        duration=DURATION,
        control_period=PERIOD,
        participant_timeout=10.0,
        show_progress=False,
        node_overrides={'sim_clock': clock_parameters},
    )
    worker.join(30)
    return summary


def test_reset_while_paused_restarts_from_the_initial_state(tmp_path):
    """Run until t = 0.5 s (the clock pauses), `clock_ctl reset` (refused while playing),
    resume: the plant restarts from its initial state at t = 0 and runs to the end. The
    recording holds both episodes, each equal to the embedded sample-and-hold run (the first
    its prefix) bit for bit, with the reset marker between them and log times increasing."""
    scenario = small_scenario()
    answers: list[tuple[str, int, str]] = []

    def operate() -> None:
        deadline = time.monotonic() + 120
        while _wait_for_clock_state(2, deadline):  # paused at 0.5 s
            answer = _result(_clock_ctl('reset'))
            answers.append(('reset', *answer))
            if answer[0] == 0:
                answers.append(('resume', *_result(_clock_ctl('resume'))))
                # playing again (or ended): refused
                answers.append(('reset while playing', *_result(_clock_ctl('reset'))))
                return
            time.sleep(0.2)
        _clock_ctl('resume')  # never paused: let the run end (the asserts name it)

    summary = _operated_run(scenario, tmp_path / 'reset.mcap', operate, {'pause_at': 0.5})
    assert summary.ok, (summary.failed, summary.reason, answers, summary.logs)
    assert [a[:2] for a in answers if a[0] == 'resume'] == [('resume', 0)], answers
    playing = [a for a in answers if a[0] == 'reset while playing']
    assert len(playing) == 1 and playing[0][1] != 0, answers
    assert any(w in playing[0][2] for w in ('pause first', 'ended', 'not available')), answers
    stamps, q, v, u = states_of(summary.out, topics.state_topic('lattice'))
    restart = int(np.flatnonzero(np.diff(stamps) < 0)[0]) + 1
    assert stamps[restart] == 0 and np.all(np.diff(stamps[restart:]) > 0)
    expected = embedded_states(scenario, tmp_path, 'emb')
    first = (stamps[:restart], q[:restart], v[:restart], u[:restart])
    second = (stamps[restart:], q[restart:], v[restart:], u[restart:])
    assert first[0].size == 51  # paused at the first tick >= 0.5 s, reset there
    assert_same_run(first, tuple(x[:restart] for x in expected))
    assert_same_run(second, expected)  # back to the initial state, then the whole run
    run = read_run(summary.out)
    marker = run.topics['/ucm/sim/reset']
    assert len(marker) == 1 and codecs.clock_from_msg(marker[0][1]) == 51 * round(PERIOD * 1e9)
    logs = [log for log, _ in run.topics[topics.state_topic('lattice')]]
    assert np.all(np.diff(logs) > 0)  # the log time continues across the reset
    # the frames follow: one /tf per state, logged with it, both episodes as embedded
    assert [log for log, _ in run.topics[TF]] == logs
    tf_stamps, _, where = frames_of(summary.out)
    _, _, embedded_where = frames_of(tmp_path / 'emb.mcap')
    assert np.array_equal(tf_stamps, stamps)
    assert np.array_equal(where[:restart], embedded_where[:restart])
    assert np.array_equal(where[restart:], embedded_where)
    counts = read_run(summary.out).metadata['ucm_recorder_counts']
    assert json.loads(counts['resets']) == [51 * round(PERIOD * 1e9)]


def test_a_reset_at_tick_0_succeeds_and_the_run_goes_on(tmp_path):
    """Started paused, one step (tick 0 only), `clock_ctl reset`: success with "already at
    t = 0" (it stalled the run before: the plant ignored the second /clock = 0), then resume
    runs to the end, equal to the embedded run bit for bit, with no reset marker."""
    scenario = small_scenario()
    answers: list[tuple[str, int, str]] = []

    def operate() -> None:
        deadline = time.monotonic() + 120
        _wait_for_clock_state(0, deadline)  # stopped, paused before tick 0
        answers.append(('step', *_result(_clock_ctl('step'))))
        _wait_for_clock_state(2, deadline)  # paused at tick 0
        for _ in range(50):  # until every report of tick 0 is in
            answer = _result(_clock_ctl('reset'))
            if 'try again' not in answer[1]:
                break
            time.sleep(0.2)
        answers.append(('reset', *answer))
        answers.append(('resume', *_result(_clock_ctl('resume'))))

    summary = _operated_run(scenario, tmp_path / 'reset0.mcap', operate, {'start_paused': True})
    assert summary.ok, (summary.failed, summary.reason, answers, summary.logs)
    reset = [a for a in answers if a[0] == 'reset']
    assert reset and reset[0][1] == 0 and 'already at t = 0' in reset[0][2], answers
    expected = embedded_states(scenario, tmp_path, 'emb')
    assert_same_run(states_of(summary.out, topics.state_topic('lattice')), expected)
    assert_same_frames(summary.out, tmp_path / 'emb.mcap')
    assert '/ucm/sim/reset' not in read_channels(summary.out)


def _result(done: subprocess.CompletedProcess) -> tuple[int, str]:
    return done.returncode, done.stdout + done.stderr


def test_ucm_run_namespace_moves_the_run_and_analyze_reads_it(tmp_path):
    """`ucm run --namespace robot1` (processes): every topic but /clock under /robot1, the
    recording equals the embedded run bit for bit, `ucm analyze` reads it; a bad namespace is
    refused with one line before anything starts."""
    sets = [x for s in SMALL_SET for x in ('--set', s)]
    out = tmp_path / 'ns.mcap'
    run = _ucm('run', 'ex1_homogeneous', '--mode', 'lockstep', '--namespace', 'robot1',
               '--duration', str(DURATION), '--control-period', str(PERIOD), '--out', str(out),
               *sets, cwd=tmp_path)  # fmt: skip
    assert run.returncode == 0, run.stderr[-3000:]
    channels = set(read_channels(out))
    assert topics.CLOCK in channels and '/robot1/lattice/state' in channels
    assert all(t in GLOBAL or t.startswith('/robot1/') for t in channels), channels
    expected = embedded_states(small_scenario(), tmp_path, 'emb')
    assert_same_run(states_of(out, '/robot1/lattice/state'), expected)
    assert_same_frames(out, tmp_path / 'emb.mcap')
    analyze = _ucm('analyze', str(out), '--json', cwd=tmp_path)
    assert analyze.returncode == 0, analyze.stderr
    bad = _ucm('run', 'ex1_homogeneous', '--namespace', '9lives', '--out',
               str(tmp_path / 'bad.mcap'), *sets, cwd=tmp_path)  # fmt: skip
    assert bad.returncode == 2 and '`namespace`' in bad.stderr, bad.stderr
    assert not (tmp_path / 'bad.mcap').exists()

"""Issue 11, item 5: a bad control ends the run with the topic, the field and the value.

The issue's probe: a control with the wrong length or names raised ValueError in a callback
and the plant exited; NaN efforts hung the plant inside the integrator; either way the run
ended "participant 'lattice' ... silent for 5.0 s". Here a control that carries this run's
id (so it passes the run check) but bad content reaches the plant during a live run.
"""

from __future__ import annotations

from array import array

import pytest
from reliability_helpers import (
    finish,
    read_until,
    rogue_node,
    small_run_args,
    start_ucm,
    wait_for_tick,
    wait_matched,
)
from sensor_msgs.msg import JointState

from ucm_msgs_py import qos, topics

pytestmark = [pytest.mark.reliability, pytest.mark.ros]


def _control(run_id: str, names, effort) -> JointState:
    msg = JointState()
    msg.header.stamp.sec = 0
    msg.header.frame_id = run_id
    msg.name = list(names)
    msg.effort = array('d', effort)
    msg.position = array('d', [0.0] * len(effort))
    msg.velocity = array('d', [0.0] * len(effort))
    return msg


@pytest.mark.parametrize(
    ('names', 'effort', 'needles'),
    [
        (['m1', 'm2'], [1.0, 2.0], ['`name` must be the actuated coordinates', "['m1', 'm2']"]),
        (['m8', 'm9'], [1.0], ['`effort` has 1 values for 2 names']),
        (['m8', 'm9'], [float('nan'), 0.0], ['`effort` of m8 is nan']),
    ],
)
def test_a_bad_control_ends_the_run_naming_topic_field_and_value(tmp_path, names, effort, needles):
    proc = start_ucm(*small_run_args(tmp_path / 'run.mcap', 3000.0))  # --timeout stays 5 s
    seen: list[str] = []
    try:
        run_id = read_until(proc, r'run id (ucm-[0-9a-f]+)', 60, seen).group(1)
        wait_for_tick(proc, 20, 120, seen)
        with rogue_node() as node:
            pub = node.create_publisher(
                JointState, topics.control_topic('lattice'), qos.LOCKSTEP_CONTROL_QOS
            )
            wait_matched(pub, 2)
            pub.publish(_control(run_id, names, effort))
            err = finish(proc, 60, seen)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1, err[-2000:]
    verdict = [line for line in err.splitlines() if line.startswith('ucm: run failed')]
    assert verdict, err[-2000:]
    assert verdict[0].startswith('ucm: run failed (plant): plant (ucm_plants.lattice) exited')
    assert 'ControlError: /lattice/control (stamp 0 ns)' in verdict[0]
    for needle in needles:
        assert needle in verdict[0], verdict[0]
    assert 'silent for' not in verdict[0]  # the plant's own verdict, not the watchdog's
    # and the plant said it in one line: no `[FATAL] ... Exception in 'subscriptions'
    # callback` and stack from the executor before it (issue 23, item 13)
    said = verdict[0].split('exited with code 1: ', 1)[1]
    assert f'[plant] {said}' in err.splitlines(), err[-2000:]
    assert not any(s in err for s in ('[FATAL]', 'Error occurred at', 'File "')), err[-3000:]


def test_control_bytes_that_are_no_joint_state_end_the_run_in_one_line(tmp_path):
    """The plant reads its control raw (`cdr.Decoder`): bytes a JointState publisher sent
    that are not a JointState end the run naming the topic, never a traceback or a hang."""
    proc = start_ucm(*small_run_args(tmp_path / 'run.mcap', 3000.0))
    seen: list[str] = []
    try:
        read_until(proc, r'run id (ucm-[0-9a-f]+)', 60, seen)
        wait_for_tick(proc, 20, 120, seen)
        with rogue_node() as node:
            pub = node.create_publisher(
                JointState, topics.control_topic('lattice'), qos.LOCKSTEP_CONTROL_QOS
            )
            wait_matched(pub, 2)
            pub.publish(b'\x00\x01\x00\x00 not a JointState')
            err = finish(proc, 60, seen)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1, err[-2000:]
    verdict = [line for line in err.splitlines() if line.startswith('ucm: run failed')]
    # the plant (not a JointState) or the clock, which reads the controls' stamps and run
    # ids raw too (not this run's), names the topic first: either way one line, exit 1
    assert verdict and '/lattice/control' in verdict[0], err[-2000:]
    assert 'not a JointState' in verdict[0] or 'a message of another run' in verdict[0]
    assert 'Traceback' not in err


def test_a_bad_control_in_a_single_process_run_names_the_plant_in_one_line(tmp_path):
    """``--single-process``: the plant's refusal ends the run naming it, exit 1, no
    ``[FATAL]`` and stack from the executor (issue 23, item 13)."""
    proc = start_ucm(*small_run_args(tmp_path / 'run.mcap', 3000.0, '--single-process'))
    seen: list[str] = []
    try:
        run_id = read_until(proc, r'run id (ucm-[0-9a-f]+)', 60, seen).group(1)
        wait_for_tick(proc, 20, 120, seen)
        with rogue_node() as node:
            pub = node.create_publisher(
                JointState, topics.control_topic('lattice'), qos.LOCKSTEP_CONTROL_QOS
            )
            wait_matched(pub, 2)
            pub.publish(_control(run_id, ['m8', 'm9'], [float('nan'), 0.0]))
            err = finish(proc, 60, seen)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1, err[-2000:]
    verdict = [line for line in err.splitlines() if line.startswith('ucm: ')]
    assert verdict == [
        'ucm: run failed (plant): plant: ControlError: /lattice/control (stamp 0 ns): '
        '`effort` of m8 is nan'
    ], err[-2000:]
    assert not any(s in err for s in ('[FATAL]', 'Error occurred at', 'File "')), err[-3000:]

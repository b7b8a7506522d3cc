"""The embedded run's block writer (`SampleWriter.write_block`, the plant's outputs over k
samples) writes byte for byte what the per-sample writer (`SampleWriter.write`, the outputs
over one sample, as the nodes call them) writes; the MarkerArray CDR encoder agrees with
rclpy."""

from collections import defaultdict

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from visualization_msgs.msg import MarkerArray

from ucm_bringup import embedded
from ucm_bringup.embedded import SampleWriter
from ucm_bringup.mcap_reader import iter_raw
from ucm_bringup.mcap_writer import RunWriter
from ucm_dynamics import plants, scenarios
from ucm_dynamics.outputs import energy_table
from ucm_msgs_py import markers

SCENARIOS = ['ex1_homogeneous', 'gyro_ex2_incidence', 'beam_ctrl_ex2_pin_two_nodes']


def _samples(sc, k, seed):
    rng = np.random.default_rng(seed)
    n = sc.q0.size
    t = np.sort(rng.uniform(0.0, 3.0, k))
    q = sc.q0 + 1e-2 * rng.normal(size=(k, n))
    v = sc.v0 + 1e-1 * rng.normal(size=(k, n))
    return t, q, v


def _by_topic(path):
    out = defaultdict(list)
    for topic, _type, log, _publish, raw in iter_raw(path):
        out[topic].append((log, bytes(raw)))
    return dict(out)


@pytest.mark.parametrize('name', SCENARIOS)
@pytest.mark.parametrize('k', [1, 7, 64])
def test_block_equals_sample_by_sample(name, k, tmp_path, monkeypatch):
    monkeypatch.setattr(embedded, 'BLOCK', 5)  # blocks longer than BLOCK are split
    sc = scenarios.load(name)
    t, q, v = _samples(sc, k, seed=k)
    drawn = np.zeros(k, dtype=bool)
    drawn[:: max(1, k // 3)] = True
    one, many = tmp_path / 'one.mcap', tmp_path / 'many.mcap'
    with RunWriter(one) as writer:
        w = SampleWriter(sc, writer, 'run7')
        for i in range(k):
            w.write(t[i], q[i], v[i], np.asarray(sc.law(t[i], q[i], v[i]), float), drawn[i])
    with RunWriter(many) as writer:
        SampleWriter(sc, writer, 'run7').write_block(t, q, v, None, drawn)
    expected, got = _by_topic(one), _by_topic(many)
    assert sorted(got) == sorted(expected)
    for topic in expected:
        assert got[topic] == expected[topic], topic


@pytest.mark.parametrize('name', ['ex1_homogeneous', 'ex6_mixed', 'ex3_inhomogeneous'])
@pytest.mark.parametrize('k', [1, 2, 3, 100, 257])
def test_lattice_batch_energies_and_law_are_the_single_state_values(name, k):
    sc = scenarios.load(name)
    t, q, v = _samples(sc, k, seed=100 + k)
    energies = sc.spec.outputs.energies
    labels, values = energy_table(energies(sc, t, q, v))
    law = plants.batch_law(sc, t, q, v)
    # with the energies already computed (the block writer's path) the law is the same
    reused = plants.batch_law(sc, t, q, v, energies(sc, t, q, v))
    assert reused.tobytes() == law.tobytes()
    for i in range(k):
        one_labels, one = energy_table(energies(sc, t[i : i + 1], q[i : i + 1], v[i : i + 1]))
        assert labels == one_labels
        assert values[i].tobytes() == one[0].tobytes()
        assert law[i].tobytes() == np.asarray(sc.law(t[i], q[i], v[i]), float).tobytes()


def test_drawn_samples_follow_marker_frame():
    rng = np.random.default_rng(3)
    t = np.sort(rng.uniform(0.0, 5.0, 200))
    for rate in (0.0, 2.0, 30.0):
        last, expected = -1, []
        for ti in t:
            frame = plants.marker_frame(ti, rate)
            expected.append(frame is not None and frame > last)
            if expected[-1]:
                last = frame
        mask, new_last = plants.drawn_samples(t[:120], rate, -1)
        mask2, _ = plants.drawn_samples(t[120:], rate, new_last)
        assert np.concatenate([mask, mask2]).tolist() == expected


@pytest.mark.parametrize('name', [*SCENARIOS, 'beam_8_verlet'])
def test_marker_cdr_is_what_rclpy_serializes(name):
    sc = scenarios.load(name)
    rng = np.random.default_rng(5)
    q = sc.q0 + 1e-2 * rng.normal(size=sc.q0.size)
    v = sc.v0 + rng.normal(size=sc.q0.size)
    u = rng.normal(size=sc.q0.size)
    shapes = sc.spec.outputs.markers(sc, 0.3, q, v, u)
    msg = markers.marker_array(shapes, 1_234_567_891)
    theirs = serialize_message(msg)
    ours = markers.encode_marker_array(shapes, 1_234_567_891)
    assert len(ours) == len(theirs)
    assert deserialize_message(ours, MarkerArray) == deserialize_message(theirs, MarkerArray)
    # rclpy leaves padding uninitialised: every byte that differs is one of our zero pads
    differ = [i for i, (a, b) in enumerate(zip(ours, theirs, strict=True)) if a != b]
    assert all(ours[i] == 0 for i in differ)


def test_block_thread_writes_what_the_direct_calls_write(tmp_path):
    """Blocks through `BlockThread` (the compiled runs' worker) give the same file content
    as the same blocks written in line, whatever the worker's timing."""
    sc = scenarios.load('ex1_homogeneous')
    segments = [_samples(sc, k, seed=k) for k in (3, 40, 1, 17)]
    start = 0.0
    for t, _q, _v in segments:  # consecutive segments, as an integration hands them out
        t += start - t[0] + 0.01
        start = t[-1]
    direct, threaded = tmp_path / 'direct.mcap', tmp_path / 'threaded.mcap'
    with RunWriter(direct) as writer:
        w = SampleWriter(sc, writer, 'run7')
        for t, q, v in segments:
            w.write_block(t, q, v, None, t > 1.0)
    with RunWriter(threaded) as writer:
        blocks = embedded.BlockThread(
            SampleWriter(sc, writer, 'run7').write_block, embedded.SignalGuard(writer)
        )
        for t, q, v in segments:
            buffer_q, buffer_v = q.copy(), v.copy()
            blocks.submit(t, buffer_q, buffer_v, t > 1.0)
            buffer_q[:], buffer_v[:] = np.nan, np.nan  # the integrator reuses its buffer
        blocks.close()
    assert _by_topic(threaded) == _by_topic(direct)


def test_block_thread_raises_a_block_error_at_the_next_block(tmp_path):
    calls = []

    def write_block(t, q, v, u, drawn):
        calls.append(t.size)
        if t.size == 2:
            raise ValueError('`q` must be finite')

    with RunWriter(tmp_path / 'run.mcap') as writer:
        blocks = embedded.BlockThread(write_block, embedded.SignalGuard(writer))
        blocks.submit(np.zeros(2), np.zeros((2, 1)), np.zeros((2, 1)), None)
        with pytest.raises(ValueError, match='`q` must be finite'):
            blocks.submit(np.zeros(3), np.zeros((3, 1)), np.zeros((3, 1)), None)
        blocks.close()
        assert calls == [2]  # the block after the failed one was never written
        blocks = embedded.BlockThread(write_block, embedded.SignalGuard(writer))
        blocks.submit(np.zeros(2), np.zeros((2, 1)), np.zeros((2, 1)), None)
        blocks.close(draining=True)  # the run's own error wins: the block's is not raised
        assert calls == [2, 2]

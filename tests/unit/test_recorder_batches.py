"""The recorder's batch path against its one-message rules: `Decimator.keep_many` against
`Decimator.keep` one stamp at a time, `stamps_from_rows` against `codecs.stamp_from_cdr`
(docs/ros_graph.md, "Recorder throughput")."""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.serialization import serialize_message

from ucm_bringup.record import Decimator, stamps_from_rows
from ucm_msgs_py import codecs

_NS = 1_000_000_000


def _stamp_sequences():
    rng = np.random.default_rng(11)
    period = 10_000_000
    # a lockstep run: ticks of 1 ms, each stamp once or twice (wrenches of one tick)
    ticks = np.repeat(np.arange(300) * 1_000_000, rng.integers(1, 3, 300))
    yield 'ticks', period, ticks
    # sim time going back (a reset), equal stamps, stamps on bucket edges
    back = np.concatenate([ticks[:150], ticks[:80], [0, 0, period, period - 1, period]])
    yield 'reset', period, back
    # random: many equal stamps and jumps both ways inside and across buckets
    yield 'random', period, rng.integers(0, 8 * period, 2000) // 3_000_000 * 3_000_000
    yield 'one bucket', period, np.full(50, 7)


@pytest.mark.parametrize(('name', 'period', 'stamps'), list(_stamp_sequences()))
def test_keep_many_keeps_what_keep_keeps_in_any_batches(name, period, stamps):
    one = Decimator(period)
    expected = np.array([one.keep(int(s)) for s in stamps])
    assert 0 < expected.sum() < len(stamps) or name == 'one bucket'
    rng = np.random.default_rng(len(stamps))
    for _ in range(5):  # batches of random sizes (1 .. 60), state carried across them
        many = Decimator(period)
        cuts = np.cumsum(rng.integers(1, 61, len(stamps)))
        cuts = cuts[cuts < len(stamps)]
        got = np.concatenate(
            [many.keep_many(part.astype(np.int64)) for part in np.split(stamps, cuts)]
        )
        np.testing.assert_array_equal(got, expected)
        assert (many.kept, many.dropped) == (one.kept, one.dropped)
        assert (many._bucket, many._stamp) == (one._bucket, one._stamp)


def test_keep_many_of_nothing_changes_nothing():
    d = Decimator(5)
    d.keep(12)
    assert d.keep_many(np.zeros(0, np.int64)).size == 0
    assert (d.kept, d.dropped, d._bucket, d._stamp) == (1, 0, 2, 12)


@pytest.mark.parametrize('big_endian', [False, True])
def test_stamps_of_rows_are_what_stamp_from_cdr_reads(big_endian):
    rng = np.random.default_rng(3)
    stamps = [0, 1, _NS - 1, _NS, *rng.integers(0, (2**31 - 1) * _NS, 20).tolist()]
    names = ['m1', 'm2']
    rows = []
    for stamp in stamps:
        data = bytearray(
            serialize_message(codecs.state_msg(names, np.ones(2), np.ones(2), None, stamp, 'r'))
        )
        if big_endian:  # the stamp's fields as a big-endian writer puts them
            data[1] = 0
            sec, nsec = divmod(stamp, _NS)
            data[4:12] = sec.to_bytes(4, 'big') + nsec.to_bytes(4, 'big')
        rows.append(np.frombuffer(bytes(data), np.uint8))
        assert codecs.stamp_from_cdr(bytes(data)) == stamp
    got = stamps_from_rows(np.stack(rows))
    assert got.dtype == np.int64 and got.tolist() == stamps

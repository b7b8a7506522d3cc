"""Issue 11, item 6: a crashed recorder's data is found and read.

The issue's probe: kill -9 of the recorder left ``run.mcap.part`` (4 808 messages readable
with a streaming reader) that the output never mentioned and that ``ucm analyze``,
mcap_ros2 and rosbags refused. Now the launcher names the file and ``ucm analyze`` /
``ucm recover`` read what it holds.
"""

from __future__ import annotations

import os
from pathlib import Path
import re
import signal

import numpy as np
import pytest
from reliability_helpers import (
    PERIOD,
    assert_same_run,
    child_pids,
    finish,
    reference,
    small_run_args,
    start_ucm,
    ucm,
    wait_for_tick,
)
from run_watch import ClockWatch

from ucm_bringup import analysis

pytestmark = [pytest.mark.reliability, pytest.mark.ros]


def test_the_partial_recording_of_a_killed_recorder_is_named_and_recovered(tmp_path):
    out = tmp_path / 'run.mcap'
    proc = start_ucm(*small_run_args(out, 300.0, '--timeout', '10'))
    seen: list[str] = []
    try:
        # ~1.5 kB per tick: a few 1 MiB chunks are on disk by tick 2500
        wait_for_tick(proc, 2500, 300, seen)
        (recorder,) = child_pids(proc.pid, 'ucm_bringup.record')
        os.kill(recorder, signal.SIGKILL)
        err = finish(proc, 60, seen)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1, err[-2000:]
    assert 'ucm: run failed (recorder): recorder (ucm_bringup.record) was killed by SIGKILL' in err
    found = re.search(r'the partial data is in (\S+\.mcap\.part): `ucm recover ', err)
    assert found, err[-2000:]
    part = Path(found.group(1))
    assert part.parent == tmp_path and part.stat().st_size > 100_000
    assert not out.exists()

    analyzed = ucm('analyze', part, '--json')
    assert analyzed.returncode == 0, analyzed.stderr
    said = re.search(r'is not finalised: recovered (\d+) messages \(.*/lattice/state: (\d+)',
                     analyzed.stderr)  # fmt: skip
    assert said, analyzed.stderr
    assert int(said.group(2)) > 500

    recovered = ucm('recover', part)
    assert recovered.returncode == 0, recovered.stderr
    copy = Path(str(part)[: -len('.part')])
    assert f'wrote {copy}' in recovered.stdout
    rec = analysis.load_recording(copy)
    assert rec.t.size == int(said.group(2))
    assert np.array_equal(np.round(rec.t / PERIOD), np.arange(rec.t.size))  # a gapless prefix
    assert_same_run(rec, reference(rec.t[-1] + PERIOD, tmp_path), prefix=True)
    assert rec.metadata['ucm_run']['scenario'] == 'ex1_homogeneous'

    from rosbags.highlevel import AnyReader  # an independent reader accepts the copy

    with AnyReader([copy]) as reader:
        states = [c for c in reader.connections if c.topic == '/lattice/state']
        assert sum(1 for _ in reader.messages(connections=states)) == rec.t.size


@pytest.mark.parametrize('fraction', [0.3, 0.7])
def test_a_cut_recording_gives_back_a_prefix_of_what_was_written(tmp_path, fraction):
    """A copy cut anywhere (a full disk, a power cut): every complete record is salvaged,
    the cut chunk as far as its compressed bytes go, and the source is never written."""
    from ucm_bringup import mcap_recovery
    from ucm_bringup.embedded import run_embedded
    from ucm_dynamics import scenarios

    sc = scenarios.load('ex1_homogeneous', {'run.duration': 8.0})
    full = run_embedded(sc, tmp_path / 'full.mcap')
    data = full.read_bytes()
    cut = tmp_path / 'cut.mcap.part'
    cut.write_bytes(data[: int(len(data) * fraction)])
    report = mcap_recovery.salvage(cut, tmp_path / 'cut.mcap')
    assert cut.read_bytes() == data[: int(len(data) * fraction)]
    assert not report.complete and 'ends inside a record' in report.stopped
    whole = analysis.load_recording(full)
    rec = analysis.load_recording(tmp_path / 'cut.mcap')
    assert 0 < rec.t.size < whole.t.size
    assert np.array_equal(rec.t, whole.t[: rec.t.size])
    assert np.array_equal(rec.q, whole.q[: rec.t.size])
    assert report.per_topic['/lattice/state'] == rec.t.size
    # the cut chunk's decompressible prefix (whole zstd blocks) is said, and counted
    assert re.search(r'; \d+ records of it recovered', report.stopped), report.stopped


def test_a_recorder_killed_before_its_first_chunk_says_nothing_was_recorded(tmp_path):
    """The issue's probe (a beam recorder killed at tick 68): the open chunk lives in the
    recorder's memory until it is full, so the file held no state and was removed without a
    word. The run now says so: nothing was recorded, and no file is left."""
    out = tmp_path / 'run.mcap'
    proc = start_ucm(*small_run_args(out, 300.0, '--timeout', '10', '--start-paused'))
    seen: list[str] = []
    try:
        # ~1.5 kB per tick: at tick 50 the first 1 MiB chunk is open
        with ClockWatch(PERIOD, proc=proc) as watch:
            watch.run_until(50)
        (recorder,) = child_pids(proc.pid, 'ucm_bringup.record')
        os.kill(recorder, signal.SIGKILL)
        err = finish(proc, 60, seen)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 1, err[-2000:]
    (line,) = [x for x in err.splitlines() if x.startswith('ucm: run failed')]
    assert line.startswith(
        'ucm: run failed (recorder): recorder (ucm_bringup.record) was killed by SIGKILL'
    ), line
    assert line.endswith(
        '; it died before writing its first chunk (held in its memory): nothing was recorded'
    ), line
    assert list(tmp_path.iterdir()) == []

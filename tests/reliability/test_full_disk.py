"""Issue 23, part 2: a full disk mid-run.

The probe: the small lattice scenario for 300 s of sim time (~12 MB) under a file size limit
of 1.5 MB (``RLIMIT_FSIZE`` on the whole ``ucm run``: a write past it fails with EFBIG, as
one on a full disk fails with ENOSPC; the Fast DDS shared-memory segments, ~0.55 MB, and the
parameter files fit under it). Lockstep gave a recorder traceback and ``exited with code 1:
OSError: [Errno 27] File too large``; embedded ``ucm: error: [Errno 27] File too large``;
both left a ``.part`` cut inside a record. Now one line names the ``.part``, how much it
holds and how to salvage it, and the ``.part`` ends at its last complete record.
"""

from __future__ import annotations

from pathlib import Path
import re
import resource

import numpy as np
import pytest
from reliability_helpers import PERIOD, assert_same_run, reference, small_run_args, ucm

from ucm_bringup import analysis

pytestmark = [pytest.mark.reliability, pytest.mark.ros]

LIMIT = 1_500_000  # bytes: above the DDS segments, far below the run's recording
FAILED = re.compile(
    r'^ucm: run failed \(recorder\): file too large writing (?P<part>\S+\.mcap\.part) after '
    r'(?P<mb>[\d.]+) MB \(sim time t = 0 \.\. (?P<end>[\d.]+) s recorded\): the partial data '
    r'is in (?P=part): `ucm recover (?P=part)` salvages it \(`ucm analyze` reads it as it is\)$',
    re.MULTILINE,
)


def _limit_file_size() -> None:
    """In the child: files may grow to `LIMIT` bytes (Python ignores SIGXFSZ: EFBIG)."""
    resource.setrlimit(resource.RLIMIT_FSIZE, (LIMIT, LIMIT))


@pytest.mark.parametrize('mode', ['lockstep', 'embedded'])
def test_a_full_disk_mid_run_is_one_line_and_the_part_is_salvaged(tmp_path, mode):
    out = tmp_path / 'run.mcap'
    run = ucm(*small_run_args(out, 300.0, '--mode', mode), timeout=600,
              preexec_fn=_limit_file_size)  # fmt: skip
    err = run.stderr
    assert run.returncode == 1, err[-3000:]
    assert 'Traceback' not in err and 'could not finalise' not in err, err[-3000:]
    failed = [line for line in err.splitlines() if line.startswith('ucm:')]
    assert len(failed) == 1, failed
    said = FAILED.search(err)
    assert said, failed
    part = Path(said['part'])
    assert part.parent == tmp_path and not out.exists()
    size = part.stat().st_size
    assert size <= LIMIT and said['mb'] == f'{size / 1e6:.1f}'

    recovered = ucm('recover', part)
    assert recovered.returncode == 0, recovered.stderr
    assert 'then end of file' in recovered.stdout, recovered.stdout  # cut at a whole record
    rec = analysis.load_recording(Path(str(part)[: -len('.part')]))
    assert rec.t.size > 1000
    assert said['end'] == f'{rec.t[-1]:.6g}'
    assert np.array_equal(np.round(rec.t / PERIOD), np.arange(rec.t.size))  # a gapless prefix
    assert_same_run(rec, reference(rec.t[-1] + PERIOD, tmp_path), prefix=True)

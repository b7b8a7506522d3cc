"""README's "Each node also runs alone": its block runs as written in one shell that sourced
nothing before (``source scripts/env.sh`` in the block makes ``python`` the venv's), on a
clone's layout, and records the run the four nodes make by hand."""

from __future__ import annotations

import os
from pathlib import Path
import re
import subprocess

from test_readme import CLONE_PARTS, ROOT

from ucm_bringup.analysis import load_recording


def by_hand_block() -> str:
    """The README's shell block that starts the nodes with ``python -m``."""
    blocks = re.findall(r'```sh\n(.*?)```', (ROOT / 'README.md').read_text(), re.S)
    found = [block for block in blocks if 'python -m ' in block]
    assert len(found) == 1, found
    return found[0]


def _plain_env() -> dict[str, str]:
    """This environment without the venv: its bin off PATH, no VIRTUAL_ENV (a new shell)."""
    env = {k: v for k, v in os.environ.items() if k != 'VIRTUAL_ENV'}
    venv_bin = str(ROOT / '.venv' / 'bin')
    env['PATH'] = os.pathsep.join(p for p in env['PATH'].split(os.pathsep) if p != venv_bin)
    return env


def test_the_by_hand_block_runs_as_written(tmp_path: Path):
    for part in CLONE_PARTS:
        (tmp_path / part).symlink_to(ROOT / part)
    block = by_hand_block()
    assert 'source scripts/env.sh' in block
    proc = subprocess.run(
        ['bash', '-c', block], cwd=tmp_path, env=_plain_env(), capture_output=True, text=True,
        timeout=900,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    run = load_recording(tmp_path / 'run.mcap')
    scenario = run.scenario()
    assert scenario.name == 'ex1_homogeneous'
    assert run.t[-1] == scenario.duration

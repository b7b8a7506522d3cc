"""The README's commands run as written, in order, twice, in a directory laid out like a
fresh clone: a newcomer who follows it top to bottom (and then again) never stumbles."""

from __future__ import annotations

import os
from pathlib import Path
import re
import subprocess

import pytest

ROOT = Path(__file__).resolve().parents[2]
#: what a clone holds that the commands use; linked, so the clone shares this checkout's venv
CLONE_PARTS = ('scripts', 'ros_ws', 'requirements.txt', '.venv', 'docs')


def readme_commands() -> list[str]:
    """Every ``scripts/...`` line of the README's shell blocks, in order (the test suite
    itself, ``scripts/test``, is this very run)."""
    blocks = re.findall(r'```sh\n(.*?)```', (ROOT / 'README.md').read_text(), re.S)
    lines = [line.strip() for block in blocks for line in block.splitlines()]
    return [
        line
        for line in lines
        if line.startswith('scripts/') and not line.startswith('scripts/test')
    ]


@pytest.fixture
def clone(tmp_path: Path) -> Path:
    for part in CLONE_PARTS:
        (tmp_path / part).symlink_to(ROOT / part)
    (tmp_path / 'README.md').write_text((ROOT / 'README.md').read_text())
    return tmp_path


def test_every_readme_command_runs_in_order_twice(clone):
    commands = readme_commands()
    assert len(commands) >= 10, commands
    env = dict(os.environ)  # UCM_READY_TIMEOUT from tests/conftest.py
    for round_ in (1, 2):
        for command in commands:
            proc = subprocess.run(
                ['bash', '-c', command], cwd=clone, env=env, capture_output=True, text=True,
                timeout=900,
            )  # fmt: skip
            assert proc.returncode == 0, f'round {round_}: {command}\n{proc.stderr[-2000:]}'
    # the second round's default names are new files beside the first round's
    runs = sorted(p.name for p in (clone / 'runs').glob('ex1_homogeneous_lockstep*.mcap'))
    assert runs == [
        'ex1_homogeneous_lockstep-2.mcap',
        'ex1_homogeneous_lockstep-3.mcap',
        'ex1_homogeneous_lockstep-4.mcap',
        'ex1_homogeneous_lockstep.mcap',
    ], runs

"""Plants from other packages (entry-point group ``ucm.plants``): a package whose plant does
not load is a one-line error naming it, and the built-in plants still work."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from ucm_dynamics import plants


@pytest.fixture
def broken_site(tmp_path, monkeypatch):
    """An installed package (a .dist-info on the import path) whose plant module is missing."""
    info = tmp_path / 'ucm_broken_plant-0.1.dist-info'
    info.mkdir()
    (info / 'METADATA').write_text('Metadata-Version: 2.1\nName: ucm-broken-plant\nVersion: 0.1\n')
    (info / 'entry_points.txt').write_text('[ucm.plants]\nbroken = ucm_broken_plant.plant\n')
    monkeypatch.syspath_prepend(str(tmp_path))
    return tmp_path


def test_a_broken_plant_package_is_one_line_naming_it(broken_site):
    assert 'broken' in plants.names()
    with pytest.raises(plants.PlantPackageError) as error:
        plants.get('broken')
    message = str(error.value)
    assert 'package ucm_broken_plant' in message and '\n' not in message
    assert plants.get('lattice').name == 'lattice'  # the built-in plants still work


def test_the_cli_refuses_a_broken_plant_in_one_line(broken_site, tmp_path):
    scenario = tmp_path / 'b.yaml'
    scenario.write_text('plant: broken\n')
    env = {
        **os.environ,
        'PYTHONPATH': os.pathsep.join([str(broken_site), os.environ.get('PYTHONPATH', '')]),
    }
    proc = subprocess.run(
        [sys.executable, '-m', 'ucm_bringup.cli', 'run', str(scenario), '--mode', 'embedded',
         '--out', str(tmp_path / 'b.mcap')],
        capture_output=True, text=True, env=env, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and 'ucm_broken_plant' in lines[0], proc.stderr
    assert not (tmp_path / 'b.mcap').exists()

"""The plant seam: generic modules never name a plant; every registered plant is complete.

Adding a plant must be a folder plus one registry line (docs/adding_a_plant.md), so the
generic layers (simulate, embedded runs, analysis, CLI, launcher, scenarios core, node
bases) may not branch on a plant's name.
"""

from pathlib import Path
import re

import pytest

from ucm_dynamics import plants, scenarios

SRC = Path(__file__).resolve().parents[2] / 'ros_ws' / 'src'
GENERIC = [
    'ucm_dynamics/ucm_dynamics/simulate.py',
    'ucm_dynamics/ucm_dynamics/band_kernels.py',
    'ucm_dynamics/ucm_dynamics/band_storage.py',
    'ucm_dynamics/ucm_dynamics/ahead_of_time.py',
    'ucm_dynamics/ucm_dynamics/plants.py',
    'ucm_dynamics/ucm_dynamics/outputs.py',
    'ucm_dynamics/ucm_dynamics/analysis.py',
    'ucm_dynamics/ucm_dynamics/recording.py',
    'ucm_dynamics/ucm_dynamics/scenarios/__init__.py',
    'ucm_dynamics/ucm_dynamics/scenarios/schema.py',
    'ucm_bringup/ucm_bringup/embedded.py',
    'ucm_bringup/ucm_bringup/analysis.py',
    'ucm_bringup/ucm_bringup/cli.py',
    'ucm_bringup/ucm_bringup/launch.py',
    'ucm_bringup/ucm_bringup/run_metadata.py',
    'ucm_plants/ucm_plants/plant_node.py',
    'ucm_controllers/ucm_controllers/controller_node.py',
    *sorted(str(p.relative_to(SRC)) for p in (SRC / 'ucm_nodes' / 'ucm_nodes').glob('*.py')),
]


def _plant_words() -> set[str]:
    """Plant names and plant-specific modules ('energy' alone is also the generic
    /<plant>/energy topic, so a controller counts by its module path)."""
    words = set(plants.names()) | {'gyro', 'gyros', 'beam', 'lattice'}
    for name in plants.names():
        spec = plants.get(name)
        words |= {re.escape(c.module) for c in spec.controllers.values()}
        words.add(re.escape(spec.node_module))
    return words


@pytest.mark.parametrize('relative', GENERIC)
def test_generic_module_names_no_plant(relative):
    text = (SRC / relative).read_text()
    if relative.endswith('plants.py'):  # the registry's one line per plant
        text = re.sub(r'_ENTRIES: dict\[str, str\] = \{.*?\n\}', '', text, flags=re.S)
    found = sorted(w for w in _plant_words() if re.search(rf'\b{w}\b', text, re.IGNORECASE))
    assert not found, f'{relative} names {found}'


@pytest.mark.parametrize('name', plants.names())
def test_every_plant_entry_is_complete(name):
    spec = plants.get(name)
    assert spec.name == name
    fields = [f.name for f in spec.fields]
    assert len(fields) == len(set(fields)), 'duplicate field'
    for common in ('name', 'plant', 'control.law', 'integrator.method', 'run.duration',
                   'run.record_period', 'run.control_period'):  # fmt: skip
        assert common in fields
    for law, controller in spec.controllers.items():
        assert law in next(f for f in spec.fields if f.name == 'control.law').choices
        __import__(controller.module)  # the entry point exists
    __import__(spec.node_module)


def test_unknown_plant_is_a_one_line_error():
    with pytest.raises(scenarios.ScenarioError, match='`plant` must be one of'):
        scenarios.resolve({'plant': 'pendulum'})

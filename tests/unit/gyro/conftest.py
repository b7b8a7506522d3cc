"""Gyro test helpers: the built-in gyro scenarios through `build_parts` (spec §3.6).

The generic loader does not know the plant yet, so the YAML files are read directly and
the plant fields missing from them are filled with the schema defaults.
"""

from __future__ import annotations

import copy
from importlib import resources

import pytest
import yaml

from ucm_dynamics.gyro import scenario

EXAMPLES = ('gyro_ex1_sine_chain', 'gyro_ex2_incidence', 'gyro_ex3_toda_nonsleeping')


def read_example(name: str) -> dict:
    """The YAML mapping of a built-in gyro scenario, plant fields defaulted."""
    text = (resources.files('ucm_dynamics.scenarios') / 'builtin' / f'{name}.yaml').read_text()
    data = yaml.safe_load(text)
    for field in scenario.FIELDS:
        node = data
        parts = field.name.split('.')
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node.setdefault(parts[-1], copy.deepcopy(field.default))
    return data


def with_changes(data: dict, **changes) -> dict:
    """A deep copy of ``data`` with dotted-name fields replaced (``gyros__form=...``)."""
    data = copy.deepcopy(data)
    for dotted, value in changes.items():
        parts = dotted.split('__')
        node = data
        for part in parts[:-1]:
            node = node[part]
        node[parts[-1]] = value
    return data


@pytest.fixture(params=EXAMPLES)
def example_name(request) -> str:
    return request.param

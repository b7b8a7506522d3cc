"""docs/scenarios.md documents every schema field of every plant (the page must not fall
behind the code)."""

from pathlib import Path

import pytest

from ucm_dynamics import plants


@pytest.mark.parametrize('plant', plants.names())
def test_every_field_is_documented(plant):
    page = (Path(__file__).resolve().parents[2] / 'docs' / 'scenarios.md').read_text()
    for field in plants.get(plant).fields:
        assert f'`{field.name}`' in page, field.name


def test_the_tables_are_generated_from_the_schema():
    from ucm_dynamics.scenarios import docs

    page = (Path(__file__).resolve().parents[2] / 'docs' / 'scenarios.md').read_text()
    assert docs.tables_in_step(page) == [], 'run python -m ucm_dynamics.scenarios.docs'

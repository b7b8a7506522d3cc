"""docs/scenarios.md documents every schema field (the page must not fall behind the code)."""

from pathlib import Path

from ucm_dynamics.scenarios.schema import FIELDS


def test_every_field_is_documented():
    page = (Path(__file__).resolve().parents[2] / 'docs' / 'scenarios.md').read_text()
    for fields in FIELDS.values():
        for field in fields:
            assert f'`{field.name}`' in page, field.name

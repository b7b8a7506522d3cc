"""The table of ``ucm reproduce`` is consistent data (no run): every row names an example
and a known check, says where its reference is, and every example has rows and a scenario;
a row's status follows its check."""

from pathlib import Path
import re

import pytest

from ucm_bringup.reproduce import checks
from ucm_bringup.reproduce.report import HEADER_END
from ucm_bringup.reproduce.runner import Outcome
from ucm_bringup.reproduce.table import EXAMPLES, GROUPS, REPRODUCTIONS, ROWS
from ucm_dynamics import plants, scenarios

REPO = Path(__file__).resolve().parents[2]
NAMES = {e.name: e for e in EXAMPLES}
KINDS = {'abs': 2, 'rel': 2, 'below': 2, 'above': 2, 'never': 1}


def test_examples_are_unique_and_load_with_their_overrides():
    assert len(NAMES) == len(EXAMPLES)
    for example in EXAMPLES:
        assert example.group in GROUPS
        assert example.kind in ('run', 'lyapunov')
        assert example.quick is None or 0 < example.quick <= example.full
        sc = scenarios.load(example.scenario, {**dict(example.overrides), 'run.duration': 1.0})
        assert sc.name == example.scenario


@pytest.mark.parametrize('row', ROWS, ids=lambda r: f'{r.example}:{r.value}')
def test_row_is_complete(row):
    assert row.example in NAMES and (not row.other or row.other in NAMES)
    assert row.source in ('thesis', 'spec') and row.where.startswith(row.source)
    assert row.check[0] in KINDS and len(row.check) == KINDS[row.check[0]]
    if row.check[0] in ('abs', 'rel'):
        assert isinstance(row.reference, float | int) and row.check[1] > 0
    assert row.quantity and row.unit and row.why
    assert row.combine in ('', 'ratio', 'tip_difference')


def test_the_table_is_the_plants_parts_in_registry_order():
    """Each plant brings its examples and rows (its `PlantSpec.reproduction`); the table is
    their concatenation, an example's group is its plant, and what an example names (its
    probes, its plots' thesis figures) its plant's part has."""
    parts = {n: plants.get(n).reproduction for n in plants.names()}
    parts = {n: p for n, p in parts.items() if p is not None}
    assert tuple(parts) == GROUPS and parts == REPRODUCTIONS
    assert tuple(row for part in parts.values() for row in part.rows) == ROWS
    assert [(e.group, e.name) for e in EXAMPLES] == [
        (n, e.name) for n, part in parts.items() for e in part.examples
    ]
    for example in EXAMPLES:
        part = parts[example.group]
        assert {probe[0] for probe in example.probes} <= set(part.probes), example.name
        assert set(example.plots) <= set(part.plot_figures), example.name
        assert part.title


def test_every_example_has_a_row():
    used = {r.example for r in ROWS} | {r.other for r in ROWS if r.other}
    assert set(NAMES) <= used


def test_status_follows_the_check():
    row = next(r for r in ROWS if r.value == 'H0_J' and r.check == ('abs', 1e-4))
    good = {row.example: Outcome(row.example, 1.0, numbers={'H0_J': row.reference + 5e-5})}
    bad = {row.example: Outcome(row.example, 1.0, numbers={'H0_J': row.reference + 2e-4})}
    failed = {row.example: Outcome(row.example, 1.0, error='ScenarioError: broken')}
    assert checks.evaluate(row, good, quick=True).status == 'pass'
    assert checks.evaluate(row, bad, quick=True).status == 'differs'
    result = checks.evaluate(row, failed, quick=True)
    assert result.status == 'failed' and 'broken' in result.note
    assert checks.evaluate(row, {}, quick=True).status == 'skipped'


def test_never_and_bounds():
    assert checks.holds(('never',), None, '')
    assert not checks.holds(('never',), 3.0, '')
    assert checks.holds(('below', 1e-9), 1e-10, '') and not checks.holds(('below', 1e-9), 1e-8, '')
    assert checks.holds(('above', 1.0), 2.0, '') and not checks.holds(('above', 1.0), None, '')
    assert checks.lookup({'a': [1.0, 2.0]}, 'a[1]') == 2.0


def test_the_committed_full_report_has_the_rows_of_the_table():
    """docs/reproduction/report.md is the table's --full run: the same rows in the same order,
    none differing, failed or skipped, with its date, commit and machine (rerun
    ``scripts/ucm reproduce --full --workers 2 --out docs/reproduction --force`` after a
    change of the table)."""
    text = (REPO / 'docs' / 'reproduction' / 'report.md').read_text()
    header = text.split(HEADER_END, 1)[0]
    assert re.search(r'- date: \d{4}-\d\d-\d\d .*; commit [0-9a-f]{12}', header)
    assert '- machine: ' in header and 'Mode `full`' in text
    rows = [line for line in text.splitlines() if re.match(r'\| \d+ \|', line)]
    cells = [re.split(r'(?<!\\)\|', line.strip().strip('|')) for line in rows]
    got = [(c[1].strip(), c[2].strip().replace('\\|', '|')) for c in cells]
    assert got == [(r.example, f'{r.quantity} [{r.unit}]') for r in ROWS]
    statuses = {c[6].strip().split(':', 1)[0] for c in cells}
    assert statuses <= {'pass', 'not reproducible'}, statuses
    for name in re.findall(r'\]\(figures/([^)]+)\)', text):
        assert (REPO / 'docs' / 'reproduction' / 'figures' / name).is_file(), name

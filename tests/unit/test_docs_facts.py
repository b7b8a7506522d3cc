"""Facts the docs state that the code defines: they are read back from the docs and
compared with the code, so that the two cannot drift (QoS offers, topic types, the specs a
clone has)."""

from __future__ import annotations

from pathlib import Path
import re

import pytest

from ucm_msgs_py import qos, topics

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / 'docs'
#: placeholders of the docs' topic tables -> a concrete name of each
EXAMPLE = {'[/ns]': '', '<plant>': 'lattice', '<controller>': 'energy', '<node>': 'lattice'}


def _table(text: str, header: str) -> list[list[str]]:
    """The rows of the Markdown table whose header line is `header` (cells stripped)."""
    lines = text.splitlines()
    start = lines.index(header) + 2
    rows = []
    for line in lines[start:]:
        if not line.startswith('|'):
            break
        rows.append([cell.strip() for cell in line.strip('|').split('|')])
    return rows


def _topic(cell: str) -> str:
    name = cell.strip('`')
    for placeholder, value in EXAMPLE.items():
        name = name.replace(placeholder, value)
    return name


def _policy_text(policy: qos.QosPolicy) -> str:
    reliability = policy.reliability.replace('_', ' ')
    return f'{reliability}, keep_last {policy.depth}, {policy.durability}'


MESSAGES = (DOCS / 'messages.md').read_text()
QOS_ROWS = _table(MESSAGES, '| topic | offered policy | why |')
TYPE_ROWS = _table(MESSAGES, '| topic | type | content |')


@pytest.mark.parametrize('row', QOS_ROWS, ids=[r[0] for r in QOS_ROWS])
def test_messages_md_qos_is_what_publishers_offer(row):
    topic, stated = _topic(row[0]), row[1]
    assert stated == _policy_text(qos.offered_policy(topic)), f'{row[0]}: docs say {stated!r}'


def test_messages_md_qos_table_covers_every_offered_topic():
    documented = {_topic(r[0]).split('/')[-1] for r in QOS_ROWS}
    offered = (set(qos._SUFFIX_OFFERED) - {'parameter_changes'}) | {'clock'}
    assert offered <= documented, sorted(offered - documented)


@pytest.mark.parametrize('row', TYPE_ROWS, ids=[r[0] for r in TYPE_ROWS])
def test_messages_md_topic_types_are_the_code_s(row):
    topic = _topic(row[0].replace(' (service)', ''))
    if topic.startswith('/ucm/record/'):  # the recorder's own names: defined, typed by use
        recorder = {topics.RECORD_PROGRESS, topics.RECORD_LATEST, topics.RECORD_STOP_SERVICE}
        assert topic.lstrip('/') in recorder, row[0]
        return
    assert topics.type_for_topic(topic) == row[1].strip('`'), row[0]


@pytest.mark.parametrize('page', [*sorted(p.name for p in DOCS.glob('*.md')), '../README.md'])
def test_docs_point_only_inside_the_clone(page):
    """A clone has no ``../shared``: the specs a user needs are in docs/spec/."""
    text = (DOCS / page).read_text()
    assert '../shared/' not in text, f'{page} points outside the clone'
    for link in re.findall(r'\]\(((?:\.\./)?docs/spec/[^)#]+|spec/[^)#]+)', text):
        assert ((DOCS / page).parent / link).resolve().exists(), f'{page}: {link}'

"""Keep ``docs/scenarios.md`` in step with the schema: each plant's table is generated.

``python -m ucm_dynamics.scenarios.docs docs/scenarios.md`` rewrites the table between the
markers ``<!-- schema:<plant> -->`` and ``<!-- /schema:<plant> -->`` of every registered
plant (a missing plant gets a new section at the end); `tables_in_step` is what the test
checks.
"""

from __future__ import annotations

from pathlib import Path
import re
import sys

from ucm_dynamics import plants
from ucm_dynamics.scenarios.schema import markdown_table


def _block(plant: str) -> str:
    table = markdown_table(plants.get(plant).fields)
    return f'<!-- schema:{plant} -->\n{table}\n<!-- /schema:{plant} -->'


def _pattern(plant: str) -> re.Pattern:
    return re.compile(rf'<!-- schema:{plant} -->.*?<!-- /schema:{plant} -->', re.S)


def update(text: str) -> str:
    """`text` with every plant's schema table regenerated."""
    for plant in plants.names():
        if _pattern(plant).search(text):
            text = _pattern(plant).sub(lambda m, p=plant: _block(p), text)
        else:
            text = text.rstrip('\n') + f'\n\n## `plant: {plant}`\n\n{_block(plant)}\n'
    return text


def tables_in_step(text: str) -> list[str]:
    """Plants whose table in `text` differs from the schema (empty: all in step)."""
    return [p for p in plants.names() if _block(p) not in text]


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print('usage: python -m ucm_dynamics.scenarios.docs docs/scenarios.md', file=sys.stderr)
        return 2
    path = Path(argv[0])
    path.write_text(update(path.read_text()))
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""report.md (PNGs beside it, in figures/) and report.html (one file, the PNGs embedded as
base64) from the row results and the figures.

The run's header (date, commit, machine, load, wall times) sits between `HEADER_START` and
`HEADER_END`; everything else depends on the numbers only, so two runs of the same examples
give the same report below the header whatever the number of workers.
"""

from __future__ import annotations

import base64
from collections import Counter
from dataclasses import dataclass
import html
import math
from pathlib import Path

from ucm_bringup.reproduce.checks import Result
from ucm_bringup.reproduce.figures import Figure
from ucm_bringup.reproduce.table import EXAMPLES, GROUPS, REPRODUCTIONS

HEADER_START = '<!-- run header: date, commit, machine, timings -->'
HEADER_END = '<!-- end of run header -->'
FIGURES = 'figures'
STATUSES = ('pass', 'differs', 'not reproducible', 'failed', 'skipped')
LEGEND = (
    "**pass**: the check holds. **differs**: it does not. **not reproducible**: the thesis's "
    "number cannot be had (the note says why; ucm's value is shown). **failed**: the example "
    "raised (its error). **skipped**: a `--full` number (the thesis's horizon) in a `--quick` "
    'report. Values come from `ucm analyze --json` keys (or `ucm lyapunov --json`) of the '
    'command in the last column; `spec` references are docs/spec/ targets where the thesis is '
    'random, unreadable or wrong.'
)


@dataclass(frozen=True)
class RunInfo:
    """The run's header lines (markdown), and the mode."""

    lines: list[str]
    mode: str


def fmt(value) -> str:
    """A number as the report prints it (6 significant digits; lists joined)."""
    if value is None:
        return 'not reached'
    if isinstance(value, list | tuple):
        return ', '.join(fmt(v) for v in value)
    if isinstance(value, bool):
        return str(value)
    if isinstance(value, int | float):
        if not math.isfinite(value):
            return str(value)
        return f'{value:.6g}'
    return str(value)


def tolerance(check: tuple) -> str:
    kind = check[0]
    if kind == 'abs':
        return f'± {check[1]:g}'
    if kind == 'rel':
        return f'± {100 * check[1]:g} %'
    if kind == 'below':
        return f'≤ {check[1]:g}'
    if kind == 'above':
        return f'≥ {check[1]:g}'
    return 'never reached'


def cells(index: int, result: Result) -> list[str]:
    row = result.row
    status = result.status + (f': {result.note}' if result.note else '')
    reference = fmt(row.reference) if not isinstance(row.reference, str) else row.reference
    return [
        str(index),
        row.example,
        f'{row.quantity} [{row.unit}]',
        f'{reference} ({row.where})',
        '–' if result.status in ('failed', 'skipped') else fmt(result.value),
        f'{tolerance(row.check)} ({row.why})',
        status,
        result.command,
    ]


HEAD = ('#', 'example', 'quantity [unit]', 'thesis / spec (where)', 'ucm', 'tolerance (why)',
        'status', 'command')  # fmt: skip


def counts(results: list[Result]) -> str:
    c = Counter(r.status for r in results)
    return ', '.join(f'{c[s]} {s}' for s in STATUSES if c[s])


def _groups(results: list[Result], figures: list[Figure]):
    """(group, [(index, result)], [figure]) in `GROUPS` order (the registry's), numbering
    rows 1.. overall."""
    group_of = {e.name: e.group for e in EXAMPLES}
    numbered = list(enumerate(results, start=1))
    for group in GROUPS:
        rows = [(i, r) for i, r in numbered if group_of[r.row.example] == group]
        figs = [f for f in figures if f.group == group]
        if rows or figs:
            yield group, rows, figs


def _md_cell(text: str) -> str:
    return text.replace('|', '\\|').replace('\n', ' ')


def markdown(info: RunInfo, results: list[Result], figures: list[Figure]) -> str:
    lines = ['# ucm reproduce: the thesis re-run, number by number', '', HEADER_START]
    lines += [*info.lines, HEADER_END, '']
    lines += [f'Mode `{info.mode}`: {len(results)} rows, {counts(results)}.', '', LEGEND, '']
    for group, rows, figs in _groups(results, figures):
        lines += [f'## {REPRODUCTIONS[group].title}', '']
        if rows:
            lines.append('| ' + ' | '.join(HEAD) + ' |')
            lines.append('|' + '---|' * len(HEAD))
            for index, result in rows:
                texts = cells(index, result)
                texts[-1] = f'`{texts[-1]}`'
                lines.append('| ' + ' | '.join(_md_cell(c) for c in texts) + ' |')
            lines.append('')
        for fig in figs:
            lines += [f'![{fig.name}]({FIGURES}/{fig.name})', '', f'*{_md_cell(fig.caption)}*', '']
    return '\n'.join(lines)


CSS = """
body { font-family: sans-serif; margin: 1.5em; max-width: 110em; }
table { border-collapse: collapse; font-size: 0.85em; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.4em; vertical-align: top; }
th { background: #eee; }
td code { font-size: 0.85em; word-break: break-all; }
tr.pass td.status { background: #d8f5d8; }
tr.differs td.status, tr.failed td.status { background: #f8d0d0; }
tr.not-reproducible td.status { background: #f5ecc8; }
tr.skipped td.status { background: #e8e8e8; }
figure { margin: 1em 0; }
figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.85em; color: #333; max-width: 80em; }
.header { background: #f6f6f6; padding: 0.5em 1em; font-size: 0.85em; }
"""


def _inline(text: str) -> str:
    """Escaped text with `code` spans and **bold** (the markdown the report uses)."""
    parts = html.escape(text).split('`')
    out = ''.join(f'<code>{p}</code>' if i % 2 else p for i, p in enumerate(parts))
    bold = out.split('**')
    return ''.join(f'<b>{p}</b>' if i % 2 else p for i, p in enumerate(bold))


def html_page(info: RunInfo, results: list[Result], figures: list[Figure]) -> str:
    out = ['<!DOCTYPE html>', '<html lang="en"><head><meta charset="utf-8">',
           '<title>ucm reproduce</title>', f'<style>{CSS}</style></head><body>',
           '<h1>ucm reproduce: the thesis re-run, number by number</h1>',
           '<div class="header">']  # fmt: skip
    out += [f'<div>{_inline(line.lstrip("- "))}</div>' for line in info.lines if line.strip()]
    out.append('</div>')
    out.append(f'<p>Mode <code>{info.mode}</code>: {len(results)} rows, {counts(results)}.</p>')
    out.append(f'<p>{_inline(LEGEND)}</p>')
    for group, rows, figs in _groups(results, figures):
        out.append(f'<h2>{html.escape(REPRODUCTIONS[group].title)}</h2>')
        if rows:
            out.append(f'<table class="rows" data-group="{group}"><thead><tr>')
            out += [f'<th>{html.escape(h)}</th>' for h in HEAD]
            out.append('</tr></thead><tbody>')
            for index, result in rows:
                texts = cells(index, result)
                css = result.status.replace(' ', '-')
                out.append(f'<tr class="{css}" data-row="{index}">')
                for k, cell in enumerate(texts):
                    text = f'<code>{html.escape(cell)}</code>' if k == 7 else html.escape(cell)
                    klass = ' class="status"' if k == 6 else ''
                    out.append(f'<td{klass}>{text}</td>')
                out.append('</tr>')
            out.append('</tbody></table>')
        for fig in figs:
            data = base64.b64encode(fig.png).decode('ascii')
            out.append(f'<figure><img alt="{html.escape(fig.name)}" '
                       f'src="data:image/png;base64,{data}">'
                       f'<figcaption>{_inline(fig.caption)}</figcaption></figure>')  # fmt: skip
    out.append('</body></html>')
    return '\n'.join(out)


def write(directory: Path, info: RunInfo, results: list[Result], figures: list[Figure]) -> None:
    """report.md, figures/*.png and report.html into `directory` (a staging directory)."""
    (directory / FIGURES).mkdir(parents=True, exist_ok=True)
    for fig in figures:
        (directory / FIGURES / fig.name).write_bytes(fig.png)
    (directory / 'report.md').write_text(markdown(info, results, figures) + '\n')
    (directory / 'report.html').write_text(html_page(info, results, figures) + '\n')

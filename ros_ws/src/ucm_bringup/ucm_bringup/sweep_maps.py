"""The maps of a finished sweep (``ucm sweep --plot DIR``): one PNG per numeric metric.

A grid over two keys draws a heat map (first key down, second across, each cell its value,
failed or lost points crossed out); over one key, a line, or, when its values are pairs of
numbers (``control.actuators=[1,11],[1,21],...``), a heat map over the pair's first and
second entry (the cells no pair has left blank); a random sweep, the metric
against its key (one key) or the points over both keys coloured by the metric (two keys).
Metrics that are the same at every point (the scenario's H*, the sample count) and the
columns of where a point ran (`ucm_bringup.sweep.PLACE_COLUMNS`) are not drawn; a
list-valued metric is drawn by its largest entry.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ucm_bringup import sweep

#: the most keys a map shows
MAX_KEYS = 2


def _pyplot():
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    return plt


def metric_values(frame, name: str) -> np.ndarray | None:
    """A metric column as floats (a list's largest entry; NaN where missing), or None if
    it is not numeric or the same everywhere."""
    values = []
    for value in frame[name]:
        if value is None:
            value = math.nan
        elif isinstance(value, list | tuple | np.ndarray):
            numbers = [x for x in value if _kind_number(x) and math.isfinite(x)]
            value = max(numbers) if numbers else math.nan
        if not _kind_number(value):
            return None
        values.append(float(value))
    array = np.array(values)
    finite = array[np.isfinite(array)]
    if finite.size == 0 or np.all(finite == finite[0]):
        return None
    return array


def _metrics(frame, plan: sweep.Plan) -> dict[str, np.ndarray]:
    skip = {'point', *plan.keys, *sweep.ROW_COLUMNS}
    out = {}
    for name in frame.columns:
        if name not in skip:
            values = metric_values(frame, name)
            if values is not None:
                out[name] = values
    return out


def draw(directory: str | Path) -> list[Path]:
    """Draw the maps of the sweep in `directory` into ``directory/maps``; their paths."""
    directory = Path(directory)
    plan = sweep.load_plan(directory)
    frame = sweep.read_results(directory)
    if len(plan.keys) > MAX_KEYS:
        raise ValueError(
            f'the sweep in {directory} has {len(plan.keys)} keys; a map shows one or two '
            '(read results.nc or results.parquet for the rest)'
        )
    failed = (frame['status'] != 'ok').to_numpy()
    maps = directory / 'maps'
    maps.mkdir(exist_ok=True)
    plt = _pyplot()
    written = []
    for name, values in _metrics(frame, plan).items():
        fig, ax = plt.subplots(figsize=(6.4, 4.8))
        if plan.kind == 'grid' and len(plan.keys) == 2:
            _heat_map(fig, ax, plan, values, failed, name)
        elif plan.kind == 'grid' and _pairs(plan.axes[0][1]):
            _pair_map(fig, ax, plan, values, failed, name)
        elif plan.kind == 'grid':
            _line(ax, plan, values, failed, name)
        else:
            _scatter(fig, ax, plan, frame, values, name)
        ax.set_title(f'{plan.scenario}: {name}', fontsize=10)
        fig.tight_layout()
        path = maps / f'{name}.png'
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written


def _labels(values) -> list[str]:
    return [sweep._text(v) if isinstance(v, list) else f'{v:g}' if isinstance(v, float)
            else str(v) for v in values]  # fmt: skip


def _heat_map(fig, ax, plan: sweep.Plan, values: np.ndarray, failed: np.ndarray, name: str):
    (row_key, rows), (col_key, cols) = plan.axes
    grid = values.reshape(len(rows), len(cols))
    image = ax.imshow(np.ma.masked_invalid(grid), origin='lower', aspect='auto', cmap='viridis')
    fig.colorbar(image, ax=ax, label=name)
    ax.set_xticks(range(len(cols)), _labels(cols), rotation=45, ha='right', fontsize=8)
    ax.set_yticks(range(len(rows)), _labels(rows), fontsize=8)
    ax.set_xlabel(col_key)
    ax.set_ylabel(row_key)
    bad = failed.reshape(grid.shape)
    for i, j in zip(*np.nonzero(bad), strict=True):
        ax.plot(j, i, 'rx', markersize=10)
    if grid.size <= 64:  # small maps carry their numbers
        for (i, j), value in np.ndenumerate(grid):
            if math.isfinite(value):
                ax.text(j, i, f'{value:.3g}', ha='center', va='center', fontsize=7, color='w')


def _pairs(values) -> bool:
    """Whether every value is a pair of numbers."""
    return all(
        isinstance(v, list) and len(v) == 2 and all(_kind_number(x) for x in v) for v in values
    )


def _kind_number(x) -> bool:
    return isinstance(x, int | float | np.number) and not isinstance(x, bool | np.bool_)


def _pair_map(fig, ax, plan: sweep.Plan, values: np.ndarray, failed: np.ndarray, name: str):
    ((key, pairs),) = plan.axes
    rows = sorted({p[0] for p in pairs})
    cols = sorted({p[1] for p in pairs})
    grid = np.full((len(rows), len(cols)), np.nan)
    for (a, b), value, bad in zip(pairs, values, failed, strict=True):
        i, j = rows.index(a), cols.index(b)
        grid[i, j] = value
        if bad:
            ax.plot(j, i, 'rx', markersize=10)
    image = ax.imshow(np.ma.masked_invalid(grid), origin='lower', aspect='auto', cmap='viridis')
    fig.colorbar(image, ax=ax, label=name)
    ax.set_xticks(range(len(cols)), _labels(cols), fontsize=8)
    ax.set_yticks(range(len(rows)), _labels(rows), fontsize=8)
    ax.set_xlabel(f'{key}[1]')
    ax.set_ylabel(f'{key}[0]')


def _line(ax, plan: sweep.Plan, values: np.ndarray, failed: np.ndarray, name: str):
    ((key, axis),) = plan.axes
    numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in axis)
    x = np.array(axis, float) if numeric else np.arange(len(axis))
    ax.plot(x, values, 'o-')
    if failed.any():
        ax.plot(x[failed], np.zeros(failed.sum()), 'rx', label='failed or lost')
        ax.legend()
    if not numeric:
        ax.set_xticks(x, _labels(axis), rotation=45, ha='right', fontsize=8)
    ax.set_xlabel(key)
    ax.set_ylabel(name)
    ax.grid(alpha=0.3)


def _scatter(fig, ax, plan: sweep.Plan, frame, values: np.ndarray, name: str):
    x = frame[plan.keys[0]].to_numpy(float)
    if len(plan.keys) == 1:
        ax.plot(x, values, 'o')
        ax.set_ylabel(name)
    else:
        points = ax.scatter(x, frame[plan.keys[1]].to_numpy(float), c=values, cmap='viridis')
        fig.colorbar(points, ax=ax, label=name)
        ax.set_ylabel(plan.keys[1])
    ax.set_xlabel(plan.keys[0])
    ax.grid(alpha=0.3)

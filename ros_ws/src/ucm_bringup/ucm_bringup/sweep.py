"""``ucm sweep``: a parameter study, each point an embedded run, on dask.distributed.

A sweep is a scenario and a list of points, each a mapping of scenario fields to values
(``--set`` overrides on top of the sweep's own): the cartesian product of ``--grid
KEY=V1,V2,...`` axes (`grid_points`), or ``--samples N`` points drawn uniformly from
``--random KEY=LO:HI`` ranges with a recorded seed (`random_points`). Keys and values are
checked before anything starts (`make_plan`: a key that is no field of the plant names the
closest one; a value outside its field's range is refused as ``--set`` refuses it).

Each point (`run_point`) builds the scenario, runs it embedded
(`ucm_bringup.embedded.run_embedded`) into a temporary MCAP, summarises the recording
exactly as ``ucm analyze --json`` does (`ucm_bringup.analysis.json_summary`) and deletes it
(``keep_runs``: ``DIR/runs/point_NNNNN.mcap`` instead). A point whose build or run raises
(a bad combination of values, an unstable run) is a row with status ``failed`` and its error.

The points are tasks of a dask.distributed cluster (`cluster_client`): a `LocalCluster` of
worker processes on 127.0.0.1, or the scheduler at an address. A worker that dies takes its
point to another (the scheduler retries it, ``distributed.scheduler.allowed-failures``
times; after that the point is a row with status ``lost``). The client appends each
finished point's row to ``DIR/points.jsonl`` (one JSON line, flushed: floats as their
round-trip repr, so the line holds the very bits; a line cut short by a crash is ignored);
when every point has its row, the table (`write_results`): ``DIR/results.parquet`` and
``DIR/results.nc``. ``DIR/sweep.yaml`` holds the plan (`Plan`), so that `run_sweep` on a
directory runs only the points without a row or whose worker was lost (``--resume``).

A row: ``point``, the keys' values (a list as its JSON text), ``status`` (ok, failed,
lost), ``error``, ``wall_s`` (build, run and summary, in the worker [s]), ``worker`` (its
address), ``worker_rss_MB`` (its resident memory after the point), then every metric of
``ucm analyze --json`` (a metric that is ``null`` there, e.g. a time never reached, is NaN).
The numbers of a point depend on the point only: the same sweep gives the same table on
any number of workers, bit for bit except ``wall_s``, ``worker`` and ``worker_rss_MB``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
import contextlib
from dataclasses import asdict, dataclass
import itertools
import json
import math
import os
from pathlib import Path
import secrets
import sys
import tempfile
import time
from typing import Any, TextIO

import numpy as np

#: the columns every row has before the keys' values and the metrics
ROW_COLUMNS = ('status', 'error', 'wall_s', 'worker', 'worker_rss_MB')
#: columns that depend on where and when a point ran, not on the point
PLACE_COLUMNS = ('wall_s', 'worker', 'worker_rss_MB')
PLAN_FILE = 'sweep.yaml'
POINTS_FILE = 'points.jsonl'
RUNS = 'runs'
RESULTS_PARQUET = 'results.parquet'
RESULTS_NC = 'results.nc'


# -- the plan ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Plan:
    """What a sweep runs: every point of `scenario` with the `base` overrides.

    ``raw`` is the scenario's mapping as read (`ucm_dynamics.scenarios.read_raw`): the
    workers build from it, so a scenario file need not exist where they run. ``kind`` is
    ``'grid'`` (``axes``: each key and its values, the points their cartesian product in C
    order) or ``'random'`` (``ranges``: each key's ``[lo, hi]``, ``seed`` of the draw).
    """

    scenario: str
    raw: dict
    base: dict
    kind: str
    keys: tuple[str, ...]
    points: tuple[dict, ...]
    axes: tuple[tuple[str, tuple], ...] = ()
    ranges: tuple[tuple[str, float, float], ...] = ()
    seed: int | None = None

    @property
    def name(self) -> str:
        """The scenario's name (its ``name`` field, else the file's stem)."""
        return str(self.raw.get('name') or Path(self.scenario).stem)

    def overrides(self, index: int) -> dict:
        """The ``--set`` overrides of point `index`."""
        return {**self.base, **self.points[index]}

    def label(self, index: int) -> str:
        """``key=value ...`` of point `index`, for a progress line."""
        return ' '.join(f'{k}={_text(v)}' for k, v in self.points[index].items())

    def to_yaml(self) -> str:
        """The plan as YAML (floats as their round-trip repr; a map keyed by mass numbers
        keeps its integer keys, as in a scenario file)."""
        import yaml

        return yaml.safe_dump(_lists(asdict(self)), sort_keys=True, width=99)

    @classmethod
    def from_yaml(cls, text: str) -> Plan:
        from ucm_dynamics import scenarios

        data = scenarios.parse_yaml(text, PLAN_FILE)
        return cls(
            scenario=data['scenario'],
            raw=data['raw'],
            base=data['base'],
            kind=data['kind'],
            keys=tuple(data['keys']),
            points=tuple(data['points']),
            axes=tuple((k, tuple(v)) for k, v in data['axes']),
            ranges=tuple((k, lo, hi) for k, lo, hi in data['ranges']),
            seed=data['seed'],
        )

    def same_sweep(self, other: Plan) -> bool:
        """Whether `other` runs the very points of this plan."""
        return self.to_yaml() == other.to_yaml()


def _lists(value: Any) -> Any:
    """`value` with every tuple a list (what YAML writes)."""
    if isinstance(value, dict):
        return {k: _lists(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_lists(v) for v in value]
    return value


def _text(value: Any) -> str:
    """A key's value as a table label: a scalar as it is written, a list as JSON."""
    return value if isinstance(value, str) else json.dumps(value)


def _split_values(text: str) -> list[str]:
    """`text` split at the commas outside brackets (``[1,2],[3,4]`` is two values)."""
    parts, depth, start = [], 0, 0
    for i, char in enumerate(text):
        depth += char in '[{'
        depth -= char in ']}'
        if char == ',' and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    parts.append(text[start:])
    return [p.strip() for p in parts]


def parse_grid(text: str) -> tuple[str, list]:
    """``KEY=V1,V2,...`` -> ``(key, [values])``, each value read as ``--set`` reads it (YAML
    1.2; a list in brackets is one value)."""
    from ucm_dynamics import scenarios

    key, sep, values = text.partition('=')
    key = key.strip()
    if not sep or not key or not values.strip():
        raise ValueError(f'`--grid` takes KEY=V1,V2,...; got {text!r}')
    parsed = []
    for item in _split_values(values):
        if not item:
            raise ValueError(f'`--grid {key}`: an empty value in {values!r}')
        parsed.append(scenarios.parse_yaml(item, f'`--grid {key}`: {item!r}'))
    seen = [json.dumps(v, sort_keys=True) for v in parsed]
    if len(set(seen)) < len(seen):
        twice = next(v for v in seen if seen.count(v) > 1)
        raise ValueError(f'`--grid {key}`: the value {twice} is given twice')
    return key, parsed


def parse_random(text: str) -> tuple[str, float, float]:
    """``KEY=LO:HI`` -> ``(key, lo, hi)``, finite numbers with lo < hi."""
    key, sep, span = text.partition('=')
    key = key.strip()
    lo_text, colon, hi_text = span.partition(':')
    try:
        lo, hi = float(lo_text), float(hi_text)
    except ValueError:
        lo = hi = math.nan
    if not (sep and key and colon and math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError(f'`--random` takes KEY=LO:HI with finite numbers LO < HI; got {text!r}')
    return key, lo, hi


def check_keys(plant: str, keys: Sequence[str], flag: str) -> dict:
    """The schema fields of `keys` (`flag` names the option in a refusal): each a field of
    `plant`, given once; an unknown one names the closest field."""
    from ucm_dynamics import plants, scenarios

    fields = {f.name: f for f in plants.get(plant).fields}
    for key in keys:
        if key not in fields:
            hint = scenarios.did_you_mean(key, fields)
            raise ValueError(
                f'`{flag} {key}`: not a field of the {plant} scenarios{hint} '
                '(see docs/scenarios.md)'
            )
    twice = [k for k in keys if list(keys).count(k) > 1]
    if twice:
        raise ValueError(f'`{flag} {twice[0]}` is given twice')
    return {key: fields[key] for key in keys}


def grid_points(axes: Sequence[tuple[str, Sequence]]) -> list[dict]:
    """The cartesian product of the axes, the last key varying fastest (C order)."""
    keys = [key for key, _ in axes]
    return [
        dict(zip(keys, values, strict=True)) for values in itertools.product(*(v for _, v in axes))
    ]


def random_points(ranges: Sequence[tuple[str, float, float]], kinds: dict, samples: int,
                  seed: int) -> list[dict]:  # fmt: skip
    """`samples` points drawn uniformly from each ``(key, lo, hi)`` with
    ``numpy.random.default_rng(seed)``, key after key: floats in [lo, hi), an integer field
    (`kinds` says which) integers in [ceil(lo), floor(hi)]."""
    rng = np.random.default_rng(seed)
    columns = {}
    for key, lo, hi in ranges:
        if kinds[key] == 'int':
            low, high = math.ceil(lo), math.floor(hi)
            if low > high:
                raise ValueError(f'`--random {key}`: no integer in [{lo:g}, {hi:g}]')
            columns[key] = [int(x) for x in rng.integers(low, high + 1, samples)]
        else:
            columns[key] = [float(x) for x in rng.uniform(lo, hi, samples)]
    return [{key: columns[key][i] for key, _, _ in ranges} for i in range(samples)]


def make_plan(
    scenario: str,
    grid: Sequence[str] = (),
    random: Sequence[str] = (),
    samples: int | None = None,
    seed: int | None = None,
    sets: Sequence[str] = (),
    duration: float | None = None,
) -> Plan:
    """Check the sweep's arguments and list its points; one-line ValueError on bad input.

    ``sets`` and ``duration`` apply to every point (``--set``, ``--duration``). Every point's
    overrides are resolved against the scenario's schema here (a value out of its field's
    range is refused before anything runs); what only the plant's build can tell (e.g. a
    combination of values) fails that point when it runs.
    """
    from ucm_dynamics import scenarios

    if bool(grid) == bool(random):
        raise ValueError('a sweep takes `--grid KEY=V1,V2,...` or `--random KEY=LO:HI`, one kind')
    if random and (samples is None or samples < 1):
        raise ValueError('`--random` needs `--samples N` with N >= 1')
    if grid and (samples is not None or seed is not None):
        raise ValueError('`--samples` and `--seed` apply to `--random` only')
    raw = scenarios.read_raw(scenario)
    base = scenarios.parse_overrides(sets)
    if duration is not None:
        base['run.duration'] = duration
    plant = scenarios.load(scenario, base).plant
    if grid:
        axes = tuple((key, tuple(values)) for key, values in map(parse_grid, grid))
        keys = tuple(key for key, _ in axes)
        check_keys(plant, keys, '--grid')
        plan = Plan(scenario, raw, base, 'grid', keys, tuple(grid_points(axes)), axes=axes)
    else:
        ranges = tuple(map(parse_random, random))
        keys = tuple(key for key, _, _ in ranges)
        fields = check_keys(plant, keys, '--random')
        for key, field in fields.items():
            if field.kind not in ('int', 'float', 'optional_float'):
                raise ValueError(f'`--random {key}`: a number field only ({key} is {field.kind})')
        seed = secrets.randbits(31) if seed is None else seed
        kinds = {key: field.kind for key, field in fields.items()}
        points = random_points(ranges, kinds, samples, seed)
        plan = Plan(scenario, raw, base, 'random', keys, tuple(points), ranges=ranges, seed=seed)
    overlap = set(keys) & set(base)
    if overlap:
        raise ValueError(f'`{sorted(overlap)[0]}` is both swept and set (`--set`, `--duration`)')
    for index in range(len(plan.points)):
        try:
            scenarios.resolve(raw, plan.overrides(index))
        except scenarios.ScenarioError as exc:
            raise ValueError(f'point {index} ({plan.label(index)}): {exc}') from None
    return plan


# -- one point (in a worker) ------------------------------------------------------------
def _worker_name() -> str:
    """The dask worker's address, or ``pid N`` outside a worker."""
    with contextlib.suppress(ImportError, ValueError):
        from distributed import get_worker

        return get_worker().address
    return f'pid {os.getpid()}'


def _rss_mb() -> float:
    """Resident memory of this process [MB] (0 where /proc is missing)."""
    with contextlib.suppress(OSError, ValueError, IndexError):
        pages = int(Path('/proc/self/statm').read_text().split()[1])
        return pages * os.sysconf('SC_PAGE_SIZE') / 1e6
    return 0.0


def run_point(raw: dict, overrides: dict, keep: str | None = None, index: int = 0) -> dict:
    """Build, run embedded and summarise one point: its row without the keys' values.

    `keep`: a directory where the recording stays as ``point_<index>.mcap`` (default: a
    temporary file, deleted). Any error of the build, the run or the summary is the row's
    (status ``failed``), never raised.
    """
    from ucm_bringup import analysis
    from ucm_bringup.embedded import run_embedded
    from ucm_dynamics import scenarios

    start = time.perf_counter()
    row: dict[str, Any] = {'status': 'ok', 'error': ''}
    metrics: dict[str, Any] = {}
    with tempfile.TemporaryDirectory(prefix='ucm_sweep_') as tmp:
        out = Path(keep) / f'point_{index:05d}.mcap' if keep else Path(tmp) / 'point.mcap'
        try:
            sc = scenarios.build(scenarios.resolve(raw, overrides))
            run_embedded(sc, out, command=f'ucm sweep point {index}')
            rec = analysis.load_recording(out)
            metrics = analysis.json_summary(analysis.summarize(rec))
        except Exception as exc:  # the point's failure is its row
            row.update(status='failed', error=' '.join(str(exc).split()) or type(exc).__name__)
    row.update(wall_s=time.perf_counter() - start, worker=_worker_name(), worker_rss_MB=_rss_mb())
    return {**row, **metrics}


def lost_row(exc: BaseException) -> dict:
    """The row of a point whose task ended without a row (its workers died)."""
    text = ' '.join(str(exc).split())
    return {'status': 'lost', 'error': f'{type(exc).__name__}: {text}', 'wall_s': math.nan,
            'worker': '', 'worker_rss_MB': math.nan}  # fmt: skip


# -- rows and the table -----------------------------------------------------------------
def _plain(value: Any) -> Any:
    """A numpy scalar or array in a row as the Python number or list JSON writes."""
    if isinstance(value, np.generic | np.ndarray):
        return value.tolist()
    raise TypeError(f'{type(value).__name__} is not a row value')


def append_row(directory: Path, index: int, row: dict) -> None:
    """Append point `index`'s row to ``points.jsonl`` as one line, flushed to the file."""
    line = json.dumps({'point': index, **row}, default=_plain)
    with open(Path(directory) / POINTS_FILE, 'a', encoding='utf-8') as file:
        file.write(line + '\n')


def end_line(directory: Path) -> None:
    """End ``points.jsonl`` with a newline if a crash cut its last line short, so that the
    next row starts its own line."""
    path = Path(directory) / POINTS_FILE
    if path.is_file() and path.stat().st_size:
        with open(path, 'rb+') as file:
            file.seek(-1, os.SEEK_END)
            if file.read(1) != b'\n':
                file.write(b'\n')


def read_rows(directory: Path) -> dict[int, dict]:
    """Point index -> its last row in ``points.jsonl`` (a line cut short is skipped)."""
    path = Path(directory) / POINTS_FILE
    rows: dict[int, dict] = {}
    if not path.is_file():
        return rows
    for line in path.read_text(encoding='utf-8').splitlines():
        with contextlib.suppress(ValueError, KeyError, TypeError):
            row = json.loads(line)
            rows[int(row.pop('point'))] = row
    return rows


def pending(plan: Plan, directory: Path) -> list[int]:
    """The points of `plan` without a row in `directory`, or whose row is ``lost``."""
    done = read_rows(directory)
    return [i for i in range(len(plan.points)) if done.get(i, {}).get('status', 'lost') == 'lost']


def _kind(value: Any) -> str:
    if isinstance(value, bool):
        return 'bool'
    if isinstance(value, int | float):
        return 'number'
    if isinstance(value, list | tuple):
        return 'list'
    return 'text'


def _column(values: list) -> Any:
    """One table column from Python values (None: missing): int64 when all are integers,
    float64 (NaN for missing) when all are numbers, lists as lists, anything else as text
    (a non-text value as its JSON)."""
    import pyarrow as pa

    kinds = {_kind(v) for v in values if v is not None}
    if kinds == {'number'}:
        if None not in values and all(isinstance(v, int) for v in values):
            return pa.array(values, pa.int64())
        return pa.array([math.nan if v is None else float(v) for v in values], pa.float64())
    if kinds == {'bool'} and None not in values:
        return pa.array(values, pa.bool_())
    if kinds == {'list'}:
        return pa.array([None if v is None else list(v) for v in values])
    return pa.array(
        [None if v is None else v if isinstance(v, str) else json.dumps(v) for v in values],
        pa.string(),
    )


def _columns(rows: list[dict], order: Sequence[str] = ()) -> dict:
    """Column name -> `_column` over `rows`: `order` first, then the rest sorted."""
    names = list(order) + sorted({k for row in rows for k in row} - set(order))
    return {name: _column([row.get(name) for row in rows]) for name in names}


def table(plan: Plan, rows: dict[int, dict]):
    """The sweep's table (a pyarrow Table), one row per point in order: ``point``, the
    keys' values, `ROW_COLUMNS`, then the metrics."""
    import pyarrow as pa

    full = []
    for index, point in enumerate(plan.points):
        row = {k: v for k, v in rows[index].items() if k != 'point'}
        full.append({'point': index, **{k: _text(v) if isinstance(v, list) else v
                                        for k, v in point.items()}, **row})  # fmt: skip
    return pa.table(_columns(full, ('point', *plan.keys, *ROW_COLUMNS)))


def dataset(plan: Plan, results) -> Any:
    """The table as an xarray Dataset: a grid's keys are its dimensions (coordinates: the
    values, a list as its JSON text), a random sweep's points the dimension ``point``
    (the keys are variables along it); a list-valued metric adds a dimension
    ``<metric>_index``; text columns are strings ('' for missing)."""
    import xarray as xr

    if plan.kind == 'grid':
        dims = plan.keys
        shape = tuple(len(values) for _, values in plan.axes)
        coords = {key: [_text(v) if isinstance(v, list) else v for v in values]
                  for key, values in plan.axes}  # fmt: skip
        skip = set(plan.keys)
    else:
        dims, shape, coords, skip = ('point',), (len(plan.points),), {}, set()
    variables = {}
    for name in results.column_names:
        if name in skip:
            continue
        values = results.column(name).to_pylist()
        variables[name] = _variable(name, values, dims, shape)
    attrs = {'scenario': plan.scenario, 'kind': plan.kind, 'keys': ' '.join(plan.keys)}
    if plan.seed is not None:
        attrs['seed'] = plan.seed
    ds = xr.Dataset(variables, coords=coords, attrs=attrs)
    if plan.kind == 'random':
        ds = ds.assign_coords(point=np.arange(len(plan.points)))
    return ds


def _variable(name: str, values: list, dims: tuple, shape: tuple) -> tuple:
    """``(dims, array)`` of one column over the sweep's dimensions."""
    kinds = {_kind(v) for v in values if v is not None}
    if kinds == {'list'} and len({len(v) for v in values if v is not None}) == 1:
        width = len(next(v for v in values if v is not None))
        filled = [v if v is not None else [None] * width for v in values]
        if {_kind(x) for v in filled for x in v if x is not None} <= {'number'}:
            array = np.array([[math.nan if x is None else x for x in v] for v in filled], float)
            return (*dims, f'{name}_index'), array.reshape(*shape, width)
    if kinds <= {'number'} and kinds:
        return dims, np.array([math.nan if v is None else v for v in values]).reshape(shape)
    if kinds == {'bool'} and None not in values:
        return dims, np.array(values, bool).reshape(shape)
    text = ['' if v is None else v if isinstance(v, str) else json.dumps(v) for v in values]
    return dims, np.array(text, dtype=object).reshape(shape)


def write_results(plan: Plan, directory: Path) -> list[Path] | None:
    """``results.parquet`` and ``results.nc`` from the rows (each written aside and
    renamed); None while a point has no row."""
    import pyarrow.parquet as pq

    rows = read_rows(directory)
    if any(i not in rows for i in range(len(plan.points))):
        return None
    results = table(plan, rows)
    parquet, nc = directory / RESULTS_PARQUET, directory / RESULTS_NC
    pq.write_table(results, parquet.with_name(parquet.name + '.tmp'))
    dataset(plan, results).to_netcdf(nc.with_name(nc.name + '.tmp'), engine='scipy')
    for path in (parquet, nc):
        os.replace(path.with_name(path.name + '.tmp'), path)
    return [parquet, nc]


def read_results(directory: Path):
    """``results.parquet`` of a finished sweep as a pandas DataFrame."""
    import pandas as pd

    path = Path(directory) / RESULTS_PARQUET
    if not path.is_file():
        raise ValueError(f'{path} does not exist: the sweep in {directory} has not finished')
    return pd.read_parquet(path)


def load_plan(directory: Path) -> Plan:
    """The plan of the sweep in `directory` (one-line ValueError if there is none)."""
    path = Path(directory) / PLAN_FILE
    if not path.is_file():
        raise ValueError(f'{directory} holds no sweep ({PLAN_FILE} is missing)')
    try:
        return Plan.from_yaml(path.read_text())
    except (ValueError, KeyError, TypeError) as exc:
        raise ValueError(f'{path} is not a sweep plan ({exc})') from None


def start(plan: Plan, directory: Path, force: bool) -> None:
    """Make `directory` the sweep's: refused if it holds files (a sweep only with `force`,
    which removes that sweep's files; anything else is never removed); writes the plan."""
    import shutil

    directory = Path(directory)
    if directory.exists() and not directory.is_dir():
        raise ValueError(f'`--out` {directory} is not a directory')
    if directory.is_dir() and any(directory.iterdir()):
        if not (directory / PLAN_FILE).is_file():
            raise ValueError(f'`--out` {directory} holds files and no sweep: not replaced')
        if not force:
            raise ValueError(
                f'`--out` {directory} holds a sweep: `--resume {directory}` goes on with it, '
                '`--force` replaces it'
            )
        shutil.rmtree(directory / RUNS, ignore_errors=True)
        for name in (POINTS_FILE, RESULTS_PARQUET, RESULTS_NC, PLAN_FILE):
            (directory / name).unlink(missing_ok=True)
    directory.mkdir(parents=True, exist_ok=True)
    aside = directory / (PLAN_FILE + '.tmp')
    aside.write_text(plan.to_yaml())
    os.replace(aside, directory / PLAN_FILE)


# -- the cluster ------------------------------------------------------------------------
def local_cluster(workers: int):
    """A `LocalCluster` of `workers` processes, one thread each, everything (scheduler,
    workers, their HTTP routes) on 127.0.0.1 at free ports; warnings and errors logged.

    The workers' statistical profiler is off: it samples the running task's stack every
    10 ms, CPU that the points need (docs/studies.md, "What a point costs").
    """
    import logging

    import dask
    from distributed import LocalCluster

    with dask.config.set({'distributed.worker.profile.enabled': False}):
        return LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            host='127.0.0.1',
            dashboard_address='127.0.0.1:0',
            silence_logs=logging.WARNING,
        )


@contextlib.contextmanager
def cluster_client(workers: int | None = None, scheduler: str | None = None):
    """A dask.distributed Client: of the scheduler at `scheduler`, else of a `local_cluster`
    of `workers` processes (default: the cores this process may use)."""
    from distributed import Client

    if scheduler:
        with Client(scheduler, timeout=30) as client:
            yield client
        return
    with (
        local_cluster(workers or len(os.sched_getaffinity(0))) as cluster,
        Client(cluster) as client,
    ):
        yield client


@dataclass
class Outcome:
    """What `run_sweep` did: points run now, their statuses, and the files of the table
    (None while points are missing)."""

    ran: int
    counts: dict
    written: list[Path] | None


def run_sweep(
    plan: Plan,
    directory: Path,
    client,
    keep_runs: bool = False,
    log: TextIO | None = sys.stderr,
    on_row: Callable[[int, dict], None] | None = None,
) -> Outcome:
    """Run the `pending` points of the sweep in `directory` (its plan: `start`) on `client`,
    each row appended to ``points.jsonl`` as it arrives (`on_row(index, row)` after), a progress
    line each on `log`; then the table (`write_results`)."""
    from distributed import as_completed

    directory = Path(directory)
    end_line(directory)
    todo = pending(plan, directory)
    keep = None
    if keep_runs:
        keep = str((directory / RUNS).absolute())
        Path(keep).mkdir(parents=True, exist_ok=True)
    token = secrets.token_hex(4)
    futures = {
        client.submit(
            run_point,
            plan.raw,
            plan.overrides(i),
            keep,
            i,
            key=f'ucm-point-{i}-{token}',
            pure=False,
        ): i
        for i in todo
    }
    counts: dict[str, int] = {}
    try:
        for done, future in enumerate(as_completed(futures), 1):
            index = futures[future]
            try:
                row = future.result()
            except Exception as exc:  # its workers died (KilledWorker) or the scheduler did
                row = lost_row(exc)
            append_row(directory, index, row)
            future.release()
            counts[row['status']] = counts.get(row['status'], 0) + 1
            if log is not None:
                print(_progress_line(plan, index, row, done, len(todo)), file=log, flush=True)
            if on_row is not None:
                on_row(index, row)
    finally:
        client.cancel(list(futures))
    return Outcome(len(todo), counts, write_results(plan, directory))


def _progress_line(plan: Plan, index: int, row: dict, done: int, total: int) -> str:
    what = row['status'] if row['status'] == 'ok' else f'{row["status"]}: {row["error"]}'
    where = f' on {row["worker"]}' if row['worker'] else ''
    return (
        f'[ucm] sweep {done}/{total}: point {index} ({plan.label(index)}) {what}, '
        f'{row["wall_s"]:.2f} s{where}'
    )


def serial_rows(plan: Plan, indices: Iterable[int] | None = None) -> dict[int, dict]:
    """The rows of the points (default all) run one after the other in this process."""
    indices = range(len(plan.points)) if indices is None else indices
    return {i: run_point(plan.raw, plan.overrides(i), None, i) for i in indices}

"""Run the examples of `table.EXAMPLES`: each through the code of ``ucm run`` / ``ucm analyze``
(or ``ucm lyapunov``), on a process pool; the numbers, plots and series each one gives.

A ``run`` example builds its scenario (`ucm_dynamics.scenarios.load` with the example's
``--set`` overrides and duration), runs it with `ucm_bringup.embedded.run_embedded` into a
temporary MCAP, reads it back with `ucm_bringup.analysis.load_recording` and summarises it
with `ucm_bringup.analysis.summarize` / `json_summary` (the ``ucm analyze --json`` keys),
then adds the example's probes and its plant's series (`probes`) and draws the plant's own plots
(`ucm_bringup.analysis.make_plots`). A ``lyapunov`` example is `ucm_bringup.spectra.spectra`.
Each example runs alone in a worker process and returns an `Outcome` (plain data), so the
report depends on the examples only, not on the number of workers or their order (an
`Outcome` is `ucm_dynamics.reproduction.Outcome`: the plants' overlays read it).

``UCM_REPRODUCE_SCENARIO=EXAMPLE=PATH[,EXAMPLE=PATH...]`` points an example at another
scenario file (the failure test uses it to make one example fail for real).
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor, as_completed
import multiprocessing
import os
from pathlib import Path
import tempfile
import time
import traceback

from ucm_bringup.reproduce import probes
from ucm_bringup.reproduce.table import Example
from ucm_dynamics.reproduction import Outcome

#: the environment variable that points examples at other scenarios (tests)
SCENARIO_ENV = 'UCM_REPRODUCE_SCENARIO'


def scenario_of(example: Example) -> str:
    """The example's scenario, or the file `SCENARIO_ENV` points it at."""
    for item in os.environ.get(SCENARIO_ENV, '').split(','):
        name, _, path = item.partition('=')
        if name.strip() == example.name and path.strip():
            return path.strip()
    return example.scenario


def _load(example: Example, duration: float):
    from ucm_dynamics import scenarios

    overrides = dict(example.overrides)
    overrides['run.duration'] = duration
    return scenarios.load(scenario_of(example), overrides)


def _run(example: Example, duration: float, outcome: Outcome) -> None:
    from ucm_bringup import analysis
    from ucm_bringup.embedded import run_embedded

    sc = _load(example, duration)
    with tempfile.TemporaryDirectory(prefix='ucm_reproduce_') as tmp:
        out = Path(tmp) / f'{example.name}.mcap'
        run_embedded(sc, out, command=example.command(duration))
        rec = analysis.load_recording(out)
    outcome.numbers.update(analysis.json_summary(analysis.summarize(rec)))
    for probe in example.probes:
        outcome.numbers.update(probes.measure(example, probe, rec))
    outcome.series.update(probes.series(rec))
    with tempfile.TemporaryDirectory(prefix='ucm_reproduce_plots_') as tmp:
        for path in analysis.make_plots(rec, tmp):
            if path.name in example.plots:
                outcome.plots[path.name] = path.read_bytes()


def _lyapunov(example: Example, duration: float, outcome: Outcome) -> None:
    from ucm_bringup import spectra

    sc = _load(example, duration)
    for row in spectra.spectra(sc, duration):
        outcome.numbers[f'{row["system"]}.exponents'] = row['exponents']
        outcome.numbers[f'{row["system"]}.sum'] = row['sum']
        outcome.numbers[f'{row["system"]}.divergence_error'] = row['divergence_error']


def run_example(example: Example, quick: bool) -> Outcome:
    """Run one example (in a worker); any error is the outcome's, never raised."""
    duration = example.duration(quick)
    outcome = Outcome(example.name, duration)
    start = time.perf_counter()
    try:
        if example.kind == 'lyapunov':
            _lyapunov(example, duration, outcome)
        else:
            _run(example, duration, outcome)
    except Exception as exc:  # the example's failure is its rows'
        text = ' '.join(str(exc).split()) or type(exc).__name__
        outcome.error = f'{type(exc).__name__}: {text}'
        outcome.numbers.clear()
        if os.environ.get('UCM_REPRODUCE_TRACEBACK'):
            traceback.print_exc()
    outcome.wall_s = time.perf_counter() - start
    return outcome


class _Pool(ProcessPoolExecutor):
    """A process pool whose workers end with it when it is left by an exception (Ctrl-C,
    SIGTERM): a running example is not waited for."""

    def __init__(self, workers: int, context) -> None:
        super().__init__(max_workers=workers, mp_context=context)

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None:
            for process in list((self._processes or {}).values()):
                process.kill()  # SIGTERM would only stop its current run
            self.shutdown(wait=False, cancel_futures=True)
            return False
        return super().__exit__(exc_type, exc, tb)


def run_all(
    examples: list[Example], quick: bool, workers: int, log=None, scheduler: str | None = None
) -> dict[str, Outcome]:
    """Every example, the longest first, on a pool of `workers` processes (spawned: a clean
    interpreter each), or as tasks of the dask scheduler at `scheduler` (the engine of
    ``ucm sweep``: `ucm_bringup.sweep.cluster_client`); ``{name: Outcome}`` in the order of
    `examples`."""
    order = sorted(examples, key=lambda e: -e.cost_of(quick))
    results: dict[str, Outcome] = {}
    if scheduler:
        from distributed import as_completed as completed

        from ucm_bringup.sweep import cluster_client

        with cluster_client(scheduler=scheduler) as client:
            futures = {client.submit(run_example, e, quick, pure=False): e for e in order}
            for future in completed(futures):
                _collect(futures[future], future, quick, results, log)
    else:
        with _Pool(workers, multiprocessing.get_context('spawn')) as pool:
            futures = {pool.submit(run_example, e, quick): e for e in order}
            for future in as_completed(futures):
                _collect(futures[future], future, quick, results, log)
    return {e.name: results[e.name] for e in examples}


def _collect(example: Example, future, quick: bool, results: dict, log) -> None:
    """The finished `future`'s Outcome into `results` (a lost worker: a failed row)."""
    try:
        outcome = future.result()
    except Exception as exc:  # the worker died (a crash, out of memory)
        outcome = Outcome(example.name, example.duration(quick),
                          error=f'worker lost: {type(exc).__name__}: {exc}')  # fmt: skip
    results[example.name] = outcome
    if log is not None:
        state = 'failed: ' + outcome.error if outcome.error else 'done'
        print(f'[ucm] reproduce: {example.name} {state} ({outcome.wall_s:.1f} s)',
              file=log, flush=True)  # fmt: skip

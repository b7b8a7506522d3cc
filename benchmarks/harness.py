"""What the closed-loop benchmarks share: CPU timing, right-hand-side rates, run comparison.

`bench_lattice.py` and `bench_gyros.py` measure the same three things for their plant: the
right-hand side of the closed loop (a plain numpy baseline, our model, our compiled kernel),
then a whole run (solve_ivp on the baseline, our scipy path, our compiled DOP853), and
whether the runs agree. The machine is shared: wall and CPU time are both reported with the
load average at the start; ratios use CPU time.
"""

from __future__ import annotations

from collections.abc import Callable
import json
import os
import platform
import sys
import time

import numpy as np

#: labels of the three runs, in table order
RUN_LABELS = {
    'baseline': 'baseline solve_ivp + numpy rhs',
    'model': 'ours: simulate_continuous (scipy DOP853 stepped)',
    'compiled': 'ours: compiled DOP853',
}


def timed(fn: Callable[[], object]) -> tuple[object, float, float]:
    """``(fn(), wall [s], cpu [s])``."""
    wall, cpu = time.perf_counter(), time.process_time()
    result = fn()
    return result, time.perf_counter() - wall, time.process_time() - cpu


def best_of(fn: Callable[[], object], rounds: int) -> tuple[object, float, float]:
    """The `timed` round with the least CPU time."""
    return min((timed(fn) for _ in range(rounds)), key=lambda r: r[2])


def rhs_rates(
    rhs: dict[str, Callable[[float, np.ndarray], np.ndarray]],
    kernel_loop: Callable[[int], None],
    states: np.ndarray,
    times: np.ndarray,
    repeats: int,
    loop_repeats: int,
    rounds: int = 3,
) -> dict[str, float]:
    """Best-of-`rounds` evaluations per second (CPU time) of each right-hand side.

    Every `rhs` (one must be ``'baseline'``) is first checked to compute the same closed
    loop as the baseline at ``(times[0], states[0])``; ``kernel_loop(r)`` evaluates the
    compiled kernel ``r`` times over all `states` inside compiled code (what the compiled
    integrator sees) and is reported as ``'compiled (in kernel)'``.
    """
    reference = rhs['baseline'](times[0], states[0])
    for fn in rhs.values():
        np.testing.assert_allclose(fn(times[0], states[0]), reference, rtol=1e-12, atol=1e-12)
    kernel_loop(1)  # compile / load from the cache
    rates = {}
    for name, fn in rhs.items():

        def calls(fn=fn):
            for _ in range(repeats):
                for t, x in zip(times, states, strict=True):
                    fn(t, x)

        rates[name] = repeats * len(states) / best_of(calls, rounds)[2]
    cpu = best_of(lambda: kernel_loop(loop_repeats), rounds)[2]
    rates['compiled (in kernel)'] = loop_repeats * len(states) / cpu
    return rates


def compare_runs(
    runs: dict[str, dict],
    columns: dict[str, Callable[[dict, dict], float]],
) -> dict[str, dict]:
    """Per run: wall, CPU, nfev, speed-ups against ``runs['baseline']`` and `columns`.

    Each run is a dict with ``wall``, ``cpu``, ``nfev`` and ``t`` (the record times, which
    must equal the baseline's); ``columns[key](run, baseline)`` gives the plant's accuracy
    numbers (e.g. the tail error, the difference to the baseline).
    """
    reference = runs['baseline']
    out = {}
    for name, run in runs.items():
        assert np.array_equal(run['t'], reference['t'])
        out[name] = {
            'wall_s': run['wall'],
            'cpu_s': run['cpu'],
            'nfev': run['nfev'],
            'speedup_vs_baseline_cpu': reference['cpu'] / run['cpu'],
            'speedup_vs_baseline_wall': reference['wall'] / run['wall'],
        }
        out[name].update({key: float(fn(run, reference)) for key, fn in columns.items()})
    return out


def result_header(scenario: str, duration: float, tail_window: list, first_wall: float) -> dict:
    """The fields every closed-loop bench result starts with."""
    return {
        'scenario': scenario,
        'duration_s': duration,
        'tail_window_s': tail_window,
        'load_average': os.getloadavg(),
        'machine': platform.processor() or platform.machine(),
        'first_call_wall_s': first_wall,
    }


def table(
    result: dict,
    title: str,
    rhs_title: str,
    run_title: str,
    columns: dict[str, tuple[str, int]],
    verdict: str,
) -> str:
    """The printed form of a closed-loop bench `result`.

    `columns` maps a run key to ``(heading, width)``, printed in ``.2e``.
    """
    lines = [
        f'{title}; load average {result["load_average"][0]:.2f} at start; first compiled '
        f'call {result["first_call_wall_s"]:.2f} s (compile or cache load)',
        '',
        f'{rhs_title}, CPU time:',
        f'  {"rhs":<26}{"evals/s":>14}{"vs baseline":>14}',
    ]
    ratios = result['rhs_ratio_vs_baseline']
    for name, rate in result['rhs_evals_per_s'].items():
        lines.append(f'  {name:<26}{rate:>14,.0f}{ratios[name]:>13.1f}x')
    width = max(len(label) for label in RUN_LABELS.values()) + 2
    lines += [
        '',
        run_title,
        f'  {"run":<{width}}{"wall s":>9}{"cpu s":>9}{"speedup":>9}{"nfev":>9}'
        + ''.join(f'{heading:>{w}}' for heading, w in columns.values()),
    ]
    for name, run in result['runs'].items():
        lines.append(
            f'  {RUN_LABELS[name]:<{width}}{run["wall_s"]:>9.3f}{run["cpu_s"]:>9.3f}'
            f'{run["speedup_vs_baseline_cpu"]:>8.1f}x{run["nfev"]:>9d}'
            + ''.join(f'{run[key]:>{w}.2e}' for key, (_, w) in columns.items())
        )
    lines += ['', f'runs {"agree" if result["agree"] else "DISAGREE"} ({verdict})']
    return '\n'.join(lines)


def emit(result: dict, as_json: bool, text: Callable[[dict], str]) -> int:
    """Print `result` (JSON or `text`); exit status 0 when the runs agree."""
    if as_json:
        json.dump(result, sys.stdout, indent=2)
        print()
    else:
        print(text(result))
    return 0 if result['agree'] else 1


def model_rhs(model, law) -> Callable[[float, np.ndarray], np.ndarray]:
    """Our model and law as ``integrate`` wraps them for scipy: ``x = (q, q')``."""
    n = model.n

    def rhs(t, x):
        q, v = x[:n], x[n:]
        return np.concatenate((v, model.accel(t, q, v, law(t, q, v))))

    return rhs


def run_baseline(rhs, q0, v0, duration, record_period, rtol, atol) -> dict:
    """``solve_ivp(DOP853, t_eval=record times)`` on `rhs`: wall, cpu, nfev, t, q, v."""
    from scipy.integrate import solve_ivp

    from ucm_dynamics.integrators import record_times

    times = record_times(0.0, duration, record_period)
    x0 = np.concatenate((q0, v0))

    def go():
        return solve_ivp(
            rhs, (0.0, duration), x0, method='DOP853', t_eval=times, rtol=rtol, atol=atol
        )

    sol, wall, cpu = timed(go)
    n = len(q0)
    t, q, v = sol.t, sol.y[:n].T, sol.y[n:].T
    return {'wall': wall, 'cpu': cpu, 'nfev': int(sol.nfev), 't': t, 'q': q, 'v': v}


def run_model(model, law, q0, v0, duration, integrator, record_period) -> dict:
    """Our scipy path, `simulate_continuous` without a fast simulator, keeping every sample."""
    from ucm_dynamics.integrators import record_times
    from ucm_dynamics.simulate import simulate_continuous

    rows = []

    def recorder(t, q, v, u):  # keep the samples, as the embedded run hands them on
        rows.append(np.concatenate((q, v)))

    stats, wall, cpu = timed(
        lambda: simulate_continuous(
            model, law, q0, v0, duration, integrator, record_period, recorder
        )
    )
    x, n = np.array(rows), len(q0)
    t = record_times(0.0, duration, record_period)
    return {'wall': wall, 'cpu': cpu, 'nfev': stats.nfev, 't': t, 'q': x[:, :n], 'v': x[:, n:]}

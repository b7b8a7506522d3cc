"""Benchmark of the lattice right-hand side and the Ex. 1 run against a plain baseline.

Usage: ``scripts/bench lattice [--quick] [--json] [--duration T]``.

What it measures (issue 2, lattice spec §2.3–2.6, §5.1), all in the same run:

1. Right-hand-side evaluations per second of the Ex. 1 closed loop (101-mass Toda lattice,
   closed-form energy control on m75, m76), state ``x = (q, q')``:

   - *baseline*: a plain numpy rhs (written out below: padded ``np.diff`` stretches,
     Toda tension ``a expm1(b x)``, ``-α0 (H - H*) m_i v_i`` on the actuated masses);
   - *model*: ours, ``Lattice.accel(t, q, v, law(t, q, v))`` as ``integrate`` calls it;
   - *compiled*: ``ucm_dynamics.lattice.compiled`` — once called from Python one state at
     a time, once in a compiled loop (what the compiled integrator sees).

2. The full Ex. 1 run (default 500 s, DOP853 rtol 1e-10 atol 1e-13, record every
   0.01 s): baseline ``solve_ivp(method='DOP853', t_eval=...)`` with the plain rhs, our
   ``simulate_continuous`` (scipy's DOP853 driven step by step), and the compiled DOP853.
   The three must agree: max |H - 150| over the last fifth of the run ([400, 500] s in
   the full run; spec: 4.5e-7 for the scipy path).

The machine is shared: both wall-clock and CPU times are reported, with the load
average at the start; ratios use CPU time.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

from numba import njit
import numpy as np
from scipy.integrate import solve_ivp

from ucm_dynamics import scenarios
from ucm_dynamics.integrators import record_times
from ucm_dynamics.lattice import compiled
from ucm_dynamics.simulate import simulate_continuous

SCENARIO = 'ex1_homogeneous'
RTOL, ATOL, RECORD_PERIOD = 1e-10, 1e-13, 0.01
SPEC_TAIL_ERROR = 4.5e-7  # max |H - H*| over [400, 500] s of the scipy path (spec §5.1)


def baseline_rhs(masses, a, b, h_star, alpha0, actuators):
    """The straightforward numpy closed loop of a fixed-fixed Toda lattice."""
    n = masses.size

    def rhs(t, x):
        q, v = x[:n], x[n:]
        stretch = np.diff(np.concatenate(([0.0], q, [0.0])))
        e = np.expm1(b * stretch)
        tension = a * e
        energy = 0.5 * np.dot(masses, v * v) + np.sum(a / b * e - a * stretch)
        control = np.zeros(n)
        control[actuators] = -alpha0 * (energy - h_star) * masses[actuators] * v[actuators]
        return np.concatenate((v, (tension[1:] - tension[:-1] + control) / masses))

    return rhs


def model_rhs(sc):
    """Our model and law as ``integrate`` wraps them for scipy."""
    n = sc.model.n

    def rhs(t, x):
        q, v = x[:n], x[n:]
        return np.concatenate((v, sc.model.accel(t, q, v, sc.law(t, q, v))))

    return rhs


def compiled_rhs(sc):
    params = compiled.kernel_params(sc.model, sc.law)
    out = np.empty(2 * sc.model.n)

    def rhs(t, x):
        compiled._rhs(params, x, out)
        return out

    return rhs


@njit(cache=True)
def _rhs_loop(params, states, out, repeats):
    for _ in range(repeats):
        for k in range(states.shape[0]):
            compiled._rhs(params, states[k], out)


def _timed(fn):
    wall, cpu = time.perf_counter(), time.process_time()
    result = fn()
    return result, time.perf_counter() - wall, time.process_time() - cpu


def rhs_rates(sc, states: np.ndarray, repeats: int, rounds: int) -> dict:
    """Best-of-``rounds`` evaluations per second (CPU time) of each right-hand side."""
    m = sc.model
    rhs = {
        'baseline': baseline_rhs(
            m.masses, m.a, m.b, sc.law.h_star, sc.law.alpha0, sc.law.actuators
        ),
        'model': model_rhs(sc),
        'compiled (python call)': compiled_rhs(sc),
    }
    for fn in rhs.values():  # the three compute the same closed loop
        np.testing.assert_allclose(fn(0.0, states[0]), rhs['baseline'](0.0, states[0]), rtol=1e-12)
    params = compiled.kernel_params(m, sc.law)
    out = np.empty(states.shape[1])
    _rhs_loop(params, states, out, 1)  # compile / load from cache
    rates = {}
    for name, fn in rhs.items():

        def calls(fn=fn):
            for _ in range(repeats):
                for x in states:
                    fn(0.0, x)

        best = min(_timed(calls)[2] for _ in range(rounds))
        rates[name] = repeats * len(states) / best
    loop_repeats = 50 * repeats
    best = min(
        _timed(lambda: _rhs_loop(params, states, out, loop_repeats))[2] for _ in range(rounds)
    )
    rates['compiled (in kernel)'] = loop_repeats * len(states) / best
    return rates


def _tail_error(t: np.ndarray, h: np.ndarray, h_star: float) -> float:
    tail = t >= 0.8 * t[-1] - 1e-9
    return float(np.abs(h[tail] - h_star).max())


def run_baseline(sc, duration: float) -> dict:
    m = sc.model
    rhs = baseline_rhs(m.masses, m.a, m.b, sc.law.h_star, sc.law.alpha0, sc.law.actuators)
    times = record_times(0.0, duration, RECORD_PERIOD)
    x0 = np.concatenate((sc.q0, sc.v0))

    def go():
        return solve_ivp(
            rhs, (0.0, duration), x0, method='DOP853', t_eval=times, rtol=RTOL, atol=ATOL
        )

    sol, wall, cpu = _timed(go)
    n = m.n
    h = compiled.energies(m, sol.y[:n].T, sol.y[n:].T)
    return {'wall': wall, 'cpu': cpu, 'nfev': int(sol.nfev), 't': sol.t, 'h': h}


def run_model(sc, duration: float) -> dict:
    rows = []

    def recorder(t, q, v, u):  # keep the samples, as the embedded run hands them on
        rows.append(np.concatenate((q, v)))

    stats, wall, cpu = _timed(
        lambda: simulate_continuous(
            sc.model,
            sc.law,
            sc.q0,
            sc.v0,
            duration,
            sc.integrator,
            RECORD_PERIOD,
            recorder,
            compiled=False,
        )
    )
    x = np.array(rows)
    n = sc.model.n
    h = compiled.energies(sc.model, x[:, :n], x[:, n:])
    t = record_times(0.0, duration, RECORD_PERIOD)
    return {'wall': wall, 'cpu': cpu, 'nfev': stats.nfev, 't': t, 'h': h}


def run_compiled(sc, duration: float, rounds: int) -> dict:
    def go():
        return compiled.simulate_energy_control_dop853(
            sc.model, sc.law, sc.q0, sc.v0, duration, RTOL, ATOL, RECORD_PERIOD
        )

    results = [_timed(go) for _ in range(rounds)]
    (t, q, v, nfev), wall, cpu = min(results, key=lambda r: r[2])
    h = compiled.energies(sc.model, q, v)
    return {'wall': wall, 'cpu': cpu, 'nfev': nfev, 't': t, 'h': h}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog='scripts/bench lattice', description=__doc__.split('\n')[0]
    )
    parser.add_argument('--quick', action='store_true', help='50 s horizon, fewer repeats')
    parser.add_argument('--duration', type=float, default=None, help='Ex. 1 horizon [s]')
    parser.add_argument('--json', action='store_true', help='print the results as JSON')
    args = parser.parse_args(argv)
    duration = args.duration or (50.0 if args.quick else 500.0)
    if not duration > 0:
        parser.error('`--duration` must be positive [s]')
    load = os.getloadavg()
    sc = scenarios.load(SCENARIO)

    _, first_wall, _ = _timed(
        lambda: compiled.simulate_energy_control_dop853(
            sc.model, sc.law, sc.q0, sc.v0, 0.1, RTOL, ATOL, RECORD_PERIOD
        )
    )
    rng = np.random.default_rng(0)
    states = np.concatenate(
        (rng.uniform(-1, 1, (64, sc.model.n)), rng.uniform(-2, 2, (64, sc.model.n))), axis=1
    )
    rates = rhs_rates(sc, states, repeats=4 if args.quick else 20, rounds=3)

    runs = {
        'baseline': run_baseline(sc, duration),
        'model': run_model(sc, duration),
        'compiled': run_compiled(sc, duration, rounds=3),
    }
    h_star = sc.law.h_star
    reference = runs['baseline']
    result = {
        'scenario': SCENARIO,
        'duration_s': duration,
        'tail_window_s': [0.8 * duration, duration],
        'load_average': load,
        'machine': platform.processor() or platform.machine(),
        'first_call_wall_s': first_wall,
        'rhs_evals_per_s': rates,
        'rhs_ratio_vs_baseline': {k: r / rates['baseline'] for k, r in rates.items()},
        'runs': {},
    }
    for name, run in runs.items():
        assert np.array_equal(run['t'], reference['t'])
        result['runs'][name] = {
            'wall_s': run['wall'],
            'cpu_s': run['cpu'],
            'nfev': run['nfev'],
            'speedup_vs_baseline_cpu': reference['cpu'] / run['cpu'],
            'speedup_vs_baseline_wall': reference['wall'] / run['wall'],
            'h_end': float(run['h'][-1]),
            'max_abs_h_minus_hstar_tail': _tail_error(run['t'], run['h'], h_star),
            'max_abs_h_diff_vs_baseline': float(np.abs(run['h'] - reference['h']).max()),
        }
    tails = [r['max_abs_h_minus_hstar_tail'] for r in result['runs'].values()]
    # agreement: every run's tail error at the tolerance level (well below 1e-6 relative)
    result['agree'] = bool(max(tails) < 1e-6 * h_star)
    if args.json:
        json.dump(result, sys.stdout, indent=2)
        print()
    else:
        print(_table(result))
    return 0 if result['agree'] else 1


def _table(r: dict) -> str:
    lines = [
        f'lattice bench: {r["scenario"]} (101 masses, Toda, energy control m75, m76); '
        f'load average {r["load_average"][0]:.2f} at start; first compiled call '
        f'{r["first_call_wall_s"]:.2f} s (compile or cache load)',
        '',
        'right-hand side (x = (q, v), 202 states), CPU time:',
        f'  {"rhs":<26}{"evals/s":>14}{"vs baseline":>14}',
    ]
    for name, rate in r['rhs_evals_per_s'].items():
        lines.append(f'  {name:<26}{rate:>14,.0f}{r["rhs_ratio_vs_baseline"][name]:>13.1f}x')
    lo, hi = r['tail_window_s']
    lines += [
        '',
        f'Ex. 1 run, {r["duration_s"]:g} s, DOP853 rtol {RTOL:g} atol {ATOL:g}, record every '
        f'{RECORD_PERIOD:g} s:',
        f'  {"run":<34}{"wall s":>9}{"cpu s":>9}{"speedup":>9}{"nfev":>9}'
        f'{"max|H-150| [" + f"{lo:g}, {hi:g}]":>22}{"max|dH| vs base":>17}',
    ]
    labels = {
        'baseline': 'baseline solve_ivp + numpy rhs',
        'model': 'ours: simulate_continuous(compiled=False)',
        'compiled': 'ours: compiled DOP853',
    }
    for name, run in r['runs'].items():
        lines.append(
            f'  {labels[name]:<34}{run["wall_s"]:>9.3f}{run["cpu_s"]:>9.3f}'
            f'{run["speedup_vs_baseline_cpu"]:>8.1f}x{run["nfev"]:>9d}'
            f'{run["max_abs_h_minus_hstar_tail"]:>22.2e}{run["max_abs_h_diff_vs_baseline"]:>17.2e}'
        )
    verdict = 'agree' if r['agree'] else 'DISAGREE'
    lines += [
        '',
        f'runs {verdict} (tail error < 1e-6 relative; spec for the scipy path over [400, 500]: '
        f'{SPEC_TAIL_ERROR:g})',
    ]
    return '\n'.join(lines)


if __name__ == '__main__':
    sys.exit(main())

"""Benchmark of the gyro closed loop: Ex. 1 embedded against a plain baseline.

Usage: ``scripts/bench gyros [--quick] [--json] [--duration T]``.

What it measures (issue 8, spec lattice_and_gyros.md §3.1-3.6, §5.5), all in the same run:

1. Right-hand-side evaluations per second of the Ex. 1 closed loop (Table 4.1: sleeping
   master + 4 slaves in a sine chain, closed-form synchronisation c = 1, k = 2), state
   ``x = (θ, θ')``:

   - *baseline*: a plain numpy rhs (written out below: the smooth sleeping term
     ``α^2 sin(θ/2) / (2 cos^3(θ/2))``, damping, gravity, forcing, ``κ sin Δ`` chain torques,
     ``F_c,i = c e_i' + k e_i + a_m - a_i``);
   - *model*: ours, ``GyroSystem.accel(t, q, v, law(t, q, v))`` as ``integrate`` calls it;
   - *compiled*: ``ucm_dynamics.gyro.compiled`` — called from Python one state at a time,
     and in a compiled loop (what the compiled integrator sees).

2. The Ex. 1 run (default 200 s, DOP853 rtol 1e-9 atol 1e-12, record every 0.01 s):
   baseline ``solve_ivp(method='DOP853', t_eval=...)`` with the plain rhs, our
   ``simulate_continuous(compiled=False)`` (scipy's DOP853 driven step by step), and
   ``gyro.compiled.simulate_fast``. All three must agree: max |e_i| over the last 70 % of
   the run at the tolerance level (< 1e-11; spec §5.5: 1.6e-13 over [60, 200]).

The machine is shared: wall-clock and CPU times are both reported, with the load average at
the start; ratios use CPU time.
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

from ucm_dynamics.gyro import compiled
from ucm_dynamics.gyro.scenario import FIELDS, build_parts
from ucm_dynamics.integrators import IntegratorConfig, record_times
from ucm_dynamics.simulate import simulate_continuous

SCENARIO = 'gyro_ex1_sine_chain'
RTOL, ATOL, RECORD_PERIOD = 1e-9, 1e-12, 0.01
SPEC_TAIL_ERROR = 1.6e-13  # max |e| over [60, 200] s (spec §5.5, master IC [-1, 0.5])


def load_example():
    """The built-in Ex. 1 through the plant's builder (plant fields defaulted)."""
    from importlib import resources

    import yaml

    text = (resources.files('ucm_dynamics.scenarios') / 'builtin' / f'{SCENARIO}.yaml').read_text()
    data = yaml.safe_load(text)
    for field in FIELDS:
        node = data
        parts = field.name.split('.')
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node.setdefault(parts[-1], field.default)
    return build_parts(data)


def baseline_rhs(system, c_gain, k_gain):
    """The straightforward numpy closed loop of a sleeping master + sine-chain slaves."""
    gyros = system.group.gyros
    alpha2 = gyros.alpha**2
    beta, c, e, f, omega, inertia = (
        gyros.beta,
        gyros.c,
        gyros.e,
        gyros.f,
        gyros.omega,
        gyros.inertia,
    )
    kappa = np.array([b.params[0] for b in system.coupling.bonds])
    n = system.n

    def rhs(t, x):
        q, v = x[:n], x[n:]
        half = 0.5 * q
        cos_half = np.cos(half)
        a = (
            -alpha2 * np.sin(half) / (2.0 * cos_half**3)
            - c * v
            - e * v**3
            + beta * np.sin(q)
            - f * np.sin(q) * np.sin(omega * t)
        )
        torque = kappa * np.sin(q[2:] - q[1:-1])  # slave i+1 on slave i
        a[1:-1] += torque / inertia[1:-1]
        a[2:] -= torque / inertia[2:]
        u = c_gain * (v[0] - v) + k_gain * (q[0] - q) + (a[0] - a)
        u[0] = 0.0
        return np.concatenate((v, a + u))

    return rhs


def model_rhs(system, law):
    n = system.n

    def rhs(t, x):
        q, v = x[:n], x[n:]
        return np.concatenate((v, system.accel(t, q, v, law(t, q, v))))

    return rhs


def compiled_rhs(system, law):
    params = compiled.kernel_params(system, law)
    out = np.empty(2 * system.n)

    def rhs(t, x):
        compiled._closed_loop(params, t, x, out)
        return out

    return rhs


@njit(cache=True)
def _rhs_loop(params, states, out, repeats):
    for _ in range(repeats):
        for k in range(states.shape[0]):
            compiled._closed_loop(params, 0.37 * k, states[k], out)


def _timed(fn):
    wall, cpu = time.perf_counter(), time.process_time()
    result = fn()
    return result, time.perf_counter() - wall, time.process_time() - cpu


def rhs_rates(system, law, states: np.ndarray, repeats: int, rounds: int) -> dict:
    """Best-of-``rounds`` evaluations per second (CPU time) of each right-hand side."""
    rhs = {
        'baseline': baseline_rhs(system, law.c, law.k),
        'model': model_rhs(system, law),
        'compiled (python call)': compiled_rhs(system, law),
    }
    for fn in rhs.values():  # the three compute the same closed loop
        reference = rhs['baseline'](0.3, states[0])
        np.testing.assert_allclose(fn(0.3, states[0]), reference, rtol=1e-12, atol=1e-12)
    params = compiled.kernel_params(system, law)
    out = np.empty(states.shape[1])
    _rhs_loop(params, states, out, 1)  # compile / load from cache
    rates = {}
    for name, fn in rhs.items():

        def calls(fn=fn):
            for _ in range(repeats):
                for k, x in enumerate(states):
                    fn(0.37 * k, x)

        best = min(_timed(calls)[2] for _ in range(rounds))
        rates[name] = repeats * len(states) / best
    loop_repeats = 200 * repeats
    best = min(
        _timed(lambda: _rhs_loop(params, states, out, loop_repeats))[2] for _ in range(rounds)
    )
    rates['compiled (in kernel)'] = loop_repeats * len(states) / best
    return rates


def _tail_error(t: np.ndarray, q: np.ndarray) -> float:
    tail = t >= 0.3 * t[-1] - 1e-9
    return float(np.abs(q[tail, :1] - q[tail, 1:]).max())


def run_baseline(system, law, q0, v0, duration: float) -> dict:
    rhs = baseline_rhs(system, law.c, law.k)
    times = record_times(0.0, duration, RECORD_PERIOD)

    def go():
        return solve_ivp(
            rhs,
            (0.0, duration),
            np.concatenate((q0, v0)),
            method='DOP853',
            t_eval=times,
            rtol=RTOL,
            atol=ATOL,
        )

    sol, wall, cpu = _timed(go)
    return {'wall': wall, 'cpu': cpu, 'nfev': int(sol.nfev), 't': sol.t, 'q': sol.y[: system.n].T}


def run_model(system, law, q0, v0, duration: float) -> dict:
    rows = []

    def recorder(t, q, v, u):  # keep the samples, as the embedded run hands them on
        rows.append(q.copy())

    stats, wall, cpu = _timed(
        lambda: simulate_continuous(
            system,
            law,
            q0,
            v0,
            duration,
            IntegratorConfig('DOP853', rtol=RTOL, atol=ATOL),
            RECORD_PERIOD,
            recorder,
            compiled=False,
        )
    )
    t = record_times(0.0, duration, RECORD_PERIOD)
    return {'wall': wall, 'cpu': cpu, 'nfev': stats.nfev, 't': t, 'q': np.array(rows)}


def run_compiled(system, law, q0, v0, duration: float, rounds: int) -> dict:
    def go():
        return compiled.simulate_fast(system, law, q0, v0, duration, RTOL, ATOL, RECORD_PERIOD)

    results = [_timed(go) for _ in range(rounds)]
    (t, q, _, nfev), wall, cpu = min(results, key=lambda r: r[2])
    return {'wall': wall, 'cpu': cpu, 'nfev': nfev, 't': t, 'q': q}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog='scripts/bench gyros', description=__doc__.split('\n')[0]
    )
    parser.add_argument('--quick', action='store_true', help='50 s horizon, fewer repeats')
    parser.add_argument('--duration', type=float, default=None, help='Ex. 1 horizon [s]')
    parser.add_argument('--json', action='store_true', help='print the results as JSON')
    args = parser.parse_args(argv)
    duration = args.duration or (50.0 if args.quick else 200.0)
    if not duration > 0:
        parser.error('`--duration` must be positive [s]')
    load = os.getloadavg()
    system, q0, v0, law, _, _ = load_example()

    _, first_wall, _ = _timed(
        lambda: compiled.simulate_fast(system, law, q0, v0, 0.1, RTOL, ATOL, RECORD_PERIOD)
    )
    rng = np.random.default_rng(0)
    states = np.concatenate(
        (rng.uniform(-1.2, 1.2, (64, system.n)), rng.uniform(-2, 2, (64, system.n))), axis=1
    )
    rates = rhs_rates(system, law, states, repeats=5 if args.quick else 25, rounds=3)

    runs = {
        'baseline': run_baseline(system, law, q0, v0, duration),
        'model': run_model(system, law, q0, v0, duration),
        'compiled': run_compiled(system, law, q0, v0, duration, rounds=3),
    }
    reference = runs['baseline']
    result = {
        'scenario': SCENARIO,
        'duration_s': duration,
        'tail_window_s': [0.3 * duration, duration],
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
            'max_abs_e_tail': _tail_error(run['t'], run['q']),
            'max_abs_q_diff_vs_baseline': float(np.abs(run['q'] - reference['q']).max()),
        }
    tails = [r['max_abs_e_tail'] for r in result['runs'].values()]
    result['agree'] = bool(max(tails) < 1e-11)
    if args.json:
        json.dump(result, sys.stdout, indent=2)
        print()
    else:
        print(_table(result))
    return 0 if result['agree'] else 1


def _table(r: dict) -> str:
    lines = [
        f'gyro bench: {r["scenario"]} (sleeping master + 4 slaves, sine chain, sync c=1 k=2); '
        f'load average {r["load_average"][0]:.2f} at start; first compiled call '
        f'{r["first_call_wall_s"]:.2f} s (compile or cache load)',
        '',
        "right-hand side (x = (θ, θ'), 10 states), CPU time:",
        f'  {"rhs":<26}{"evals/s":>14}{"vs baseline":>14}',
    ]
    for name, rate in r['rhs_evals_per_s'].items():
        lines.append(f'  {name:<26}{rate:>14,.0f}{r["rhs_ratio_vs_baseline"][name]:>13.1f}x')
    lo, hi = r['tail_window_s']
    lines += [
        '',
        f'Ex. 1 run, {r["duration_s"]:g} s, DOP853 rtol {RTOL:g} atol {ATOL:g}, record every '
        f'{RECORD_PERIOD:g} s:',
        f'  {"run":<42}{"wall s":>9}{"cpu s":>9}{"speedup":>9}{"nfev":>9}'
        f'{"max|e| [" + f"{lo:g}, {hi:g}]":>20}{"max|dq| vs base":>17}',
    ]
    labels = {
        'baseline': 'baseline solve_ivp + numpy rhs',
        'model': 'ours: simulate_continuous(compiled=False)',
        'compiled': 'ours: gyro.compiled.simulate_fast',
    }
    for name, run in r['runs'].items():
        lines.append(
            f'  {labels[name]:<42}{run["wall_s"]:>9.3f}{run["cpu_s"]:>9.3f}'
            f'{run["speedup_vs_baseline_cpu"]:>8.1f}x{run["nfev"]:>9d}'
            f'{run["max_abs_e_tail"]:>20.2e}{run["max_abs_q_diff_vs_baseline"]:>17.2e}'
        )
    verdict = 'agree' if r['agree'] else 'DISAGREE'
    lines += [
        '',
        f'runs {verdict} (sync error at the tolerance level, < 1e-11; spec over [60, 200]: '
        f'{SPEC_TAIL_ERROR:g})',
    ]
    return '\n'.join(lines)


if __name__ == '__main__':
    sys.exit(main())

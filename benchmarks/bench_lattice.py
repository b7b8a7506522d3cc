"""Benchmark of the lattice right-hand side and the Ex. 1 run against a plain baseline.

Usage: ``scripts/bench lattice [--quick] [--json] [--duration T] [--sampled-only]
[--ticks K]``.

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

3. Sample-and-hold (issue 10): one control interval ``[t_k, t_k + P]``, P = 0.01 s, with
   the held force, as a lockstep plant node and ``ucm run --mode embedded
   --control-period P`` integrate it (`simulate.advance_held`). K intervals of the
   scenario's closed loop (Ex. 1 and the gyro Ex. 1, default K = 200 from t = 0), each
   integrated from the same state by scipy (``integrators.step_interval``: solve_ivp
   DOP853 from Python, the path before issue 10) and by the compiled interval
   (`compiled_dop853.IntervalStepper`, what ``advance_held`` dispatches to now); the law's
   own cost per tick alongside. The two must agree: same nfev per interval, states equal
   to 1e-12 relative.

The machine is shared: both wall-clock and CPU times are reported, with the load
average at the start; ratios use CPU time.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys

import harness
from numba import njit
import numpy as np

from ucm_dynamics import scenarios
from ucm_dynamics.integrators import step_interval
from ucm_dynamics.lattice import compiled
from ucm_dynamics.simulate import (
    advance_held,
    held_accel,
    held_stepper,
    period_ns,
    prepare_held,
    tick_time,
)

SCENARIO = 'ex1_homogeneous'
RTOL, ATOL, RECORD_PERIOD = 1e-10, 1e-13, 0.01
SPEC_TAIL_ERROR = 4.5e-7  # max |H - H*| over [400, 500] s of the scipy path (spec §5.1)
SAMPLED_SCENARIOS = ('ex1_homogeneous', 'gyro_ex1_sine_chain')
CONTROL_PERIOD = 0.01
SAMPLED_AGREEMENT = 1e-12  # relative, per interval: the same steps, round-off apart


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


def kernel_loop(sc, states: np.ndarray):
    """``loop(r)``: the compiled rhs ``r`` times over `states`, inside compiled code."""
    params = compiled.kernel_params(sc.model, sc.law)
    out = np.empty(states.shape[1])
    return lambda repeats: _rhs_loop(params, states, out, repeats)


def energy(sc, run: dict) -> np.ndarray:
    return sc.model.energies(run['q'], run['v'])['total']


def run_compiled(sc, duration: float, rounds: int) -> dict:
    def go():
        return compiled.simulate_energy_control_dop853(
            sc.model, sc.law, sc.q0, sc.v0, duration, RTOL, ATOL, RECORD_PERIOD
        )

    (t, q, v, nfev), wall, cpu = harness.best_of(go, rounds)
    return {'wall': wall, 'cpu': cpu, 'nfev': nfev, 't': t, 'q': q, 'v': v}


def sampled_intervals(sc, ticks: int, period: float) -> list[tuple]:
    """``(t0, t1, u, q, v)`` of the first `ticks` sample-and-hold intervals of the
    scenario's closed loop (states from the scipy path, force from the law at t0)."""
    p_ns = period_ns(period)
    q, v = np.array(sc.q0, dtype=float), np.array(sc.v0, dtype=float)
    rows = []
    for k in range(ticks):
        t0, t1 = tick_time(k, p_ns), tick_time(k + 1, p_ns)
        u = np.asarray(sc.law(t0, q, v), dtype=float)
        rows.append((t0, t1, u, q, v))
        q, v, _ = step_interval(held_accel(sc.model, u), t0, t1, q, v, sc.integrator)
    return rows


def sample_and_hold(name: str, ticks: int, rounds: int) -> dict:
    """Per-interval cost of the scipy and the compiled held interval, the same intervals."""
    sc = scenarios.load(name)
    model, config = sc.model, sc.integrator
    _, first_wall, _ = harness.timed(lambda: prepare_held(model, config))
    if held_stepper(model, config) is None:
        raise RuntimeError(f'{name}: no compiled held interval registered')
    rows = sampled_intervals(sc, ticks, CONTROL_PERIOD)

    def scipy_path():
        return [step_interval(held_accel(model, u), t0, t1, q, v, config)
                for t0, t1, u, q, v in rows]  # fmt: skip

    def compiled_path():
        return [advance_held(model, u, t0, t1, q, v, config) for t0, t1, u, q, v in rows]

    def law():
        return [sc.law(t0, q, v) for t0, _, _, q, v in rows]

    timings = {}
    outputs = {}
    for label, fn, r in (('scipy', scipy_path, rounds), ('compiled', compiled_path, 3 * rounds),
                         ('law', law, 3 * rounds)):  # fmt: skip
        outputs[label], wall, cpu = harness.best_of(fn, r)
        timings[label] = {'wall_us': 1e6 * wall / ticks, 'cpu_us': 1e6 * cpu / ticks}
    gap = 0.0
    for (qa, va, _), (qb, vb, _) in zip(outputs['compiled'], outputs['scipy'], strict=True):
        a, b = np.concatenate((qa, va)), np.concatenate((qb, vb))
        gap = max(gap, float(np.max(np.abs(a - b)) / np.max(np.abs(b))))
    nfev = [(a[2], b[2]) for a, b in zip(outputs['compiled'], outputs['scipy'], strict=True)]
    return {
        'scenario': name,
        'states': 2 * len(sc.q0),
        'control_period_s': CONTROL_PERIOD,
        'intervals': ticks,
        'prepare_wall_s': first_wall,
        'per_interval': timings,
        'speedup_cpu': timings['scipy']['cpu_us'] / timings['compiled']['cpu_us'],
        'speedup_wall': timings['scipy']['wall_us'] / timings['compiled']['wall_us'],
        'nfev_per_interval': float(np.mean([a for a, _ in nfev])),
        'nfev_equal': all(a == b for a, b in nfev),
        'max_rel_gap': gap,
        'agree': bool(all(a == b for a, b in nfev) and gap <= SAMPLED_AGREEMENT),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog='scripts/bench lattice', description=__doc__.split('\n')[0]
    )
    parser.add_argument('--quick', action='store_true', help='50 s horizon, fewer repeats')
    parser.add_argument('--duration', type=float, default=None, help='Ex. 1 horizon [s]')
    parser.add_argument('--json', action='store_true', help='print the results as JSON')
    parser.add_argument(
        '--sampled-only', action='store_true', help='only the sample-and-hold intervals'
    )
    parser.add_argument(
        '--ticks', type=int, default=None, help='sample-and-hold intervals timed (200; quick 100)'
    )
    args = parser.parse_args(argv)
    duration = args.duration or (50.0 if args.quick else 500.0)
    if not duration > 0:
        parser.error('`--duration` must be positive [s]')
    if args.ticks is None:
        args.ticks = 100 if args.quick else 200
    if args.ticks < 1:
        parser.error('`--ticks` must be a positive number of intervals')
    rounds = 2 if args.quick else 3
    if args.sampled_only:
        result = {'load_average': os.getloadavg(), 'machine': platform.machine()}
        result['sampled'] = [
            sample_and_hold(name, args.ticks, rounds) for name in SAMPLED_SCENARIOS
        ]
        result['agree'] = all(r['agree'] for r in result['sampled'])
        return harness.emit(result, args.json, _sampled_table)
    sc = scenarios.load(SCENARIO)
    m, law = sc.model, sc.law
    result = harness.result_header(SCENARIO, duration, [0.8 * duration, duration], 0.0)
    _, result['first_call_wall_s'], _ = harness.timed(
        lambda: compiled.simulate_energy_control_dop853(
            m, law, sc.q0, sc.v0, 0.1, RTOL, ATOL, RECORD_PERIOD
        )
    )
    rng = np.random.default_rng(0)
    states = np.concatenate((rng.uniform(-1, 1, (64, m.n)), rng.uniform(-2, 2, (64, m.n))), 1)
    repeats = 4 if args.quick else 20
    baseline = baseline_rhs(m.masses, m.a, m.b, law.h_star, law.alpha0, law.actuators)
    rhs = {
        'baseline': baseline,
        'model': harness.model_rhs(m, law),
        'compiled (python call)': compiled_rhs(sc),
    }
    times = np.zeros(len(states))  # the lattice's closed loop is autonomous
    rates = harness.rhs_rates(rhs, kernel_loop(sc, states), states, times, repeats, 50 * repeats)
    result['rhs_evals_per_s'] = rates
    result['rhs_ratio_vs_baseline'] = {k: r / rates['baseline'] for k, r in rates.items()}

    runs = {
        'baseline': harness.run_baseline(
            baseline, sc.q0, sc.v0, duration, RECORD_PERIOD, RTOL, ATOL
        ),
        'model': harness.run_model(m, law, sc.q0, sc.v0, duration, sc.integrator, RECORD_PERIOD),
        'compiled': run_compiled(sc, duration, rounds=3),
    }
    for run in runs.values():
        run['h'] = energy(sc, run)
    h_star = law.h_star
    tail = runs['baseline']['t'] >= 0.8 * duration - 1e-9
    result['runs'] = harness.compare_runs(
        runs,
        {
            'h_end': lambda run, ref: run['h'][-1],
            'max_abs_h_minus_hstar_tail': lambda run, ref: np.abs(run['h'][tail] - h_star).max(),
            'max_abs_h_diff_vs_baseline': lambda run, ref: np.abs(run['h'] - ref['h']).max(),
        },
    )
    tails = [r['max_abs_h_minus_hstar_tail'] for r in result['runs'].values()]
    # agreement: every run's tail error at the tolerance level (well below 1e-6 relative)
    result['sampled'] = [sample_and_hold(name, args.ticks, rounds) for name in SAMPLED_SCENARIOS]
    result['agree'] = bool(max(tails) < 1e-6 * h_star) and all(
        r['agree'] for r in result['sampled']
    )
    return harness.emit(result, args.json, lambda r: _table(r) + '\n\n' + _sampled_table(r))


def _table(r: dict) -> str:
    lo, hi = r['tail_window_s']
    return harness.table(
        r,
        f'lattice bench: {r["scenario"]} (101 masses, Toda, energy control m75, m76)',
        'right-hand side (x = (q, v), 202 states)',
        f'Ex. 1 run, {r["duration_s"]:g} s, DOP853 rtol {RTOL:g} atol {ATOL:g}, record every '
        f'{RECORD_PERIOD:g} s:',
        {
            'max_abs_h_minus_hstar_tail': (f'max|H-150| [{lo:g}, {hi:g}]', 22),
            'max_abs_h_diff_vs_baseline': ('max|dH| vs base', 17),
        },
        f'tail error < 1e-6 relative; spec for the scipy path over [400, 500]: '
        f'{SPEC_TAIL_ERROR:g}',
    )


def _sampled_table(r: dict) -> str:
    """The sample-and-hold section: per-interval cost, scipy vs compiled, same intervals."""
    lines = [
        f'sample-and-hold, one interval P = {CONTROL_PERIOD:g} s with the held force '
        f'(simulate.advance_held); load average {r["load_average"][0]:.2f}:',
        f'  {"scenario":<22}{"states":>7}{"K":>5}{"nfev":>6}{"scipy us":>10}{"compiled us":>13}'
        f'{"speedup":>9}{"law us":>8}{"max rel gap":>13}{"prepare s":>11}',
    ]
    for s in r['sampled']:
        t = s['per_interval']
        lines.append(
            f'  {s["scenario"]:<22}{s["states"]:>7d}{s["intervals"]:>5d}'
            f'{s["nfev_per_interval"]:>6.1f}{t["scipy"]["cpu_us"]:>10.0f}'
            f'{t["compiled"]["cpu_us"]:>13.1f}{s["speedup_cpu"]:>8.1f}x{t["law"]["cpu_us"]:>8.0f}'
            f'{s["max_rel_gap"]:>13.1e}{s["prepare_wall_s"]:>11.2f}'
        )
    verdict = 'agree' if all(s['agree'] for s in r['sampled']) else 'DISAGREE'
    lines += [
        f'  (CPU time per interval, best of rounds; scipy = integrators.step_interval, '
        f'compiled = IntervalStepper; intervals {verdict}: same nfev, gap <= '
        f'{SAMPLED_AGREEMENT:g})'
    ]
    return '\n'.join(lines)


if __name__ == '__main__':
    sys.exit(main())

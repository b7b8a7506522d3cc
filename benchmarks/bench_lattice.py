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
import sys

import harness
from numba import njit
import numpy as np

from ucm_dynamics import scenarios
from ucm_dynamics.lattice import compiled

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
    return compiled.energies(sc.model, run['q'], run['v'])


def run_compiled(sc, duration: float, rounds: int) -> dict:
    def go():
        return compiled.simulate_energy_control_dop853(
            sc.model, sc.law, sc.q0, sc.v0, duration, RTOL, ATOL, RECORD_PERIOD
        )

    (t, q, v, nfev), wall, cpu = harness.best_of(go, rounds)
    return {'wall': wall, 'cpu': cpu, 'nfev': nfev, 't': t, 'q': q, 'v': v}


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
    result['agree'] = bool(max(tails) < 1e-6 * h_star)
    return harness.emit(result, args.json, _table)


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


if __name__ == '__main__':
    sys.exit(main())

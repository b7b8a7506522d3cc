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
   ``simulate_continuous`` (scipy's DOP853 driven step by step), and
   ``gyro.compiled.simulate_fast``. All three must agree: max |e_i| from 60 s on at the
   tolerance level (< 1e-11; spec §5.5: 1.6e-13 over [60, 200]).

The machine is shared: wall-clock and CPU times are both reported, with the load average at
the start; ratios use CPU time.
"""

from __future__ import annotations

import argparse
import sys

import harness
from numba import njit
import numpy as np

from ucm_dynamics import scenarios
from ucm_dynamics.gyro import compiled
from ucm_dynamics.integrators import IntegratorConfig

SCENARIO = 'gyro_ex1_sine_chain'
RTOL, ATOL, RECORD_PERIOD = 1e-9, 1e-12, 0.01
SPEC_TAIL_ERROR = 1.6e-13  # max |e| over [60, 200] s (spec §5.5, master IC [-1, 0.5])
#: the error decays as e^{-t/2} (c = 1, k = 2): from 60 s on it is at the tolerance level
TAIL_START = 60.0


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


def kernel_loop(system, law, states: np.ndarray):
    """``loop(r)``: the compiled closed loop ``r`` times over `states`, in compiled code."""
    params = compiled.kernel_params(system, law)
    out = np.empty(states.shape[1])
    return lambda repeats: _rhs_loop(params, states, out, repeats)


def run_compiled(system, law, q0, v0, duration: float, rounds: int) -> dict:
    def go():
        return compiled.simulate_fast(system, law, q0, v0, duration, RTOL, ATOL, RECORD_PERIOD)

    (t, q, v, nfev), wall, cpu = harness.best_of(go, rounds)
    return {'wall': wall, 'cpu': cpu, 'nfev': nfev, 't': t, 'q': q, 'v': v}


def sync_error(run: dict, tail: np.ndarray) -> float:
    """max |θ_m - θ_i| over the samples in `tail` [rad]."""
    q = run['q'][tail]
    return float(np.abs(q[:, :1] - q[:, 1:]).max())


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(
        prog='scripts/bench gyros', description=__doc__.split('\n')[0]
    )
    parser.add_argument('--quick', action='store_true', help='80 s horizon, fewer repeats')
    parser.add_argument('--duration', type=float, default=None, help='Ex. 1 horizon [s]')
    parser.add_argument('--json', action='store_true', help='print the results as JSON')
    args = parser.parse_args(argv)
    duration = args.duration or (80.0 if args.quick else 200.0)
    if not duration > TAIL_START:
        parser.error(f'`--duration` must be above {TAIL_START:g} s (the sync tail starts there)')
    sc = scenarios.load(SCENARIO)
    system, law, q0, v0 = sc.law.system, sc.law, sc.q0, sc.v0  # the unguarded system
    result = harness.result_header(SCENARIO, duration, [TAIL_START, duration], 0.0)
    _, result['first_call_wall_s'], _ = harness.timed(
        lambda: compiled.simulate_fast(system, law, q0, v0, 0.1, RTOL, ATOL, RECORD_PERIOD)
    )
    rng = np.random.default_rng(0)
    n = system.n
    states = np.concatenate((rng.uniform(-1.2, 1.2, (64, n)), rng.uniform(-2, 2, (64, n))), 1)
    repeats = 5 if args.quick else 25
    baseline = baseline_rhs(system, law.c, law.k)
    rhs = {
        'baseline': baseline,
        'model': harness.model_rhs(system, law),
        'compiled (python call)': compiled_rhs(system, law),
    }
    times = 0.37 * np.arange(len(states))  # the forcing makes the closed loop time-dependent
    loop = kernel_loop(system, law, states)
    rates = harness.rhs_rates(rhs, loop, states, times, repeats, 200 * repeats)
    result['rhs_evals_per_s'] = rates
    result['rhs_ratio_vs_baseline'] = {k: r / rates['baseline'] for k, r in rates.items()}

    config = IntegratorConfig('DOP853', rtol=RTOL, atol=ATOL)
    runs = {
        'baseline': harness.run_baseline(baseline, q0, v0, duration, RECORD_PERIOD, RTOL, ATOL),
        'model': harness.run_model(system, law, q0, v0, duration, config, RECORD_PERIOD),
        'compiled': run_compiled(system, law, q0, v0, duration, rounds=3),
    }
    tail = runs['baseline']['t'] >= TAIL_START - 1e-9
    result['runs'] = harness.compare_runs(
        runs,
        {
            'max_abs_e_tail': lambda run, ref: sync_error(run, tail),
            'max_abs_q_diff_vs_baseline': lambda run, ref: np.abs(run['q'] - ref['q']).max(),
        },
    )
    tails = [r['max_abs_e_tail'] for r in result['runs'].values()]
    result['agree'] = bool(max(tails) < 1e-11)
    return harness.emit(result, args.json, _table)


def _table(r: dict) -> str:
    lo, hi = r['tail_window_s']
    return harness.table(
        r,
        f'gyro bench: {r["scenario"]} (sleeping master + 4 slaves, sine chain, sync c=1 k=2)',
        "right-hand side (x = (θ, θ'), 10 states)",
        f'Ex. 1 run, {r["duration_s"]:g} s, DOP853 rtol {RTOL:g} atol {ATOL:g}, record every '
        f'{RECORD_PERIOD:g} s:',
        {
            'max_abs_e_tail': (f'max|e| [{lo:g}, {hi:g}]', 20),
            'max_abs_q_diff_vs_baseline': ('max|dq| vs base', 17),
        },
        f'sync error at the tolerance level, < 1e-11; spec over [60, 200]: {SPEC_TAIL_ERROR:g}',
    )


if __name__ == '__main__':
    sys.exit(main())

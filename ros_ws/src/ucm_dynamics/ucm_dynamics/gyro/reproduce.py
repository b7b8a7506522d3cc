"""Print the chapter-4 reproduction numbers of the gyros (spec §3.6-3.7, §5.4-5.5).

Usage::

    python -m ucm_dynamics.gyro.reproduce [case ...] [--duration T] [--ensemble K]

Cases: ``sync`` (the three examples embedded: |e_i(10)|, time to |e| < 1e-6, the floor over
[60, T], peak control), ``uncontrolled`` (``control.law: none``), ``lyapunov`` (masters and
uncontrolled slave systems, T = 1000 s, Δt = 1 s), ``ensemble`` (slave spectra from K starts
with θ_1(0) moved by 1e-6 k), or ``all`` (default: sync, uncontrolled, lyapunov). Every run
uses the compiled DOP853 (scipy's steps).
"""

from __future__ import annotations

import argparse
import copy
from importlib import resources
import time

import numpy as np
import yaml

from ucm_dynamics import lyapunov
from ucm_dynamics.gyro import compiled
from ucm_dynamics.gyro.scenario import FIELDS, build_parts

EXAMPLES = ('gyro_ex1_sine_chain', 'gyro_ex2_incidence', 'gyro_ex3_toda_nonsleeping')
CASES = ('sync', 'uncontrolled', 'lyapunov', 'ensemble')


def example_data(name: str, law: str = 'sync') -> dict:
    """A built-in gyro scenario as a mapping, plant fields defaulted (`FIELDS`)."""
    text = (resources.files('ucm_dynamics.scenarios') / 'builtin' / f'{name}.yaml').read_text()
    data = yaml.safe_load(text)
    for field in FIELDS:
        node = data
        parts = field.name.split('.')
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node.setdefault(parts[-1], copy.deepcopy(field.default))
    data['control']['law'] = law
    return data


def _run(name: str, law: str):
    data = example_data(name, law)
    system, q0, v0, law_, _, _ = build_parts(data)
    integ, duration = data['integrator'], data['run']['duration']
    start = time.perf_counter()
    t, q, v, nfev = compiled.simulate_fast(
        system, law_, q0, v0, duration, integ['rtol'], integ['atol'], data['run']['record_period']
    )
    return system, law_, q0, v0, t, q, v, nfev, time.perf_counter() - start


def case_sync() -> None:
    print('== sync: embedded, closed-form SyncLaw c = 1, k = 2, DOP853 rtol 1e-9 atol 1e-12')
    for name in EXAMPLES:
        system, law, q0, v0, t, q, v, nfev, wall = _run(name, 'sync')
        e = q[:, :1] - q[:, 1:]
        e0, e0_dot = law.constraint_error(q0, v0)
        exact = law.analytic_error(t, e0, e0_dot)[0]
        last = t[np.flatnonzero(np.abs(e).max(axis=1) >= 1e-6)[-1]]
        forces = np.array([law(a, b, c) for a, b, c in zip(t, q, v, strict=True)])
        peak = np.unravel_index(np.argmax(np.abs(forces)), forces.shape)
        torques = system.inertia * forces
        print(f'  {name} ({t[-1]:g} s, {nfev} rhs, {wall:.2f} s wall)')
        print(f'    |e_i(10)|            {np.round(np.abs(e[np.searchsorted(t, 10.0)]), 6)}')
        print(f'    max |e - analytic|   {np.abs(e - exact).max():.2e}')
        print(f'    |e| < 1e-6 from      {last + 0.01:.2f} s (analytic envelope: c = 1)')
        print(f'    max |e| over [60, T] {np.abs(e[t >= 60]).max():.2e}')
        print(f'    |e(100)|             {np.abs(e[np.searchsorted(t, 100.0)]).max():.1e}')
        print(
            f'    peak |F_c| {np.abs(forces).max():.1f} rad/s^2 (slave{peak[1]}, t = '
            f'{t[peak[0]]:.2f} s), peak |I F_c| {np.abs(torques).max():.1f} N m; '
            f'θ in [{q.min():.3f}, {q.max():.3f}]'
        )


def case_uncontrolled() -> None:
    print('== uncontrolled (control.law: none)')
    for name in EXAMPLES:
        *_, t, q, _, _, wall = _run(name, 'none')
        tail = t >= t[-1] - 50.0
        e = np.abs(q[tail, :1] - q[tail, 1:]).max(axis=0)
        print(
            f'  {name}: max |θ_m - θ_i| over the last 50 s {np.round(e, 3)}; θ in '
            f'[{q.min():.3f}, {q.max():.3f}] ({wall:.2f} s wall)'
        )


def case_lyapunov(duration: float) -> None:
    print(f'== lyapunov: Benettin/QR, T = {duration:g} s, Δt = 1 s, rtol 1e-9, atol 1e-13')
    for name in EXAMPLES:
        system, q0, v0, _, _, _ = build_parts(example_data(name))
        for label, model, q, v in (
            ('master', system.master_group(), q0[:1], v0[:1]),
            ('slaves', system.slave_group(), q0[1:], v0[1:]),
        ):
            start = time.perf_counter()
            result = lyapunov.spectrum(
                model, q, v, duration, variational=compiled.variational_kernels(model, q)
            )
            print(
                f'  {name} {label}: {np.round(result.state_exponents, 6).tolist()}, τ '
                f'{result.tau_exponent:.1e}, sum {result.sum:.6f}, <div> '
                f'{result.divergence_mean:.6f} (|diff| {result.divergence_error:.1e}; '
                f'{time.perf_counter() - start:.1f} s)'
            )


def case_ensemble(duration: float, members: int) -> None:
    print(f'== ensemble: slave spectra, θ_1(0) + 1e-6 k, k = 0..{members - 1}, T = {duration:g}')
    for name in EXAMPLES:
        system, q0, v0, _, _, _ = build_parts(example_data(name))
        rows = []
        for k in range(members):
            q = q0[1:].copy()
            q[0] += 1e-6 * k
            rows.append(
                lyapunov.spectrum(system.slave_group(), q, v0[1:], duration).state_exponents
            )
        rows = np.array(rows)
        print(f'  {name}: mean {np.round(rows.mean(0), 4).tolist()}')
        print(f'  {" " * len(name)}  std  {np.round(rows.std(0), 4).tolist()}')


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='python -m ucm_dynamics.gyro.reproduce')
    parser.add_argument('cases', nargs='*', help=f'any of {", ".join(CASES)} or all')
    parser.add_argument('--duration', type=float, default=1000.0, help='Lyapunov T [s]')
    parser.add_argument('--ensemble', type=int, default=6, help='ensemble members')
    args = parser.parse_args(argv)
    unknown = sorted(set(args.cases) - {*CASES, 'all'})
    if unknown:
        parser.error(f'unknown case {unknown[0]!r} (allowed: {", ".join(CASES)}, all)')
    chosen = args.cases or ['all']
    cases = ['sync', 'uncontrolled', 'lyapunov'] if 'all' in chosen else chosen
    for case in cases:
        if case == 'sync':
            case_sync()
        elif case == 'uncontrolled':
            case_uncontrolled()
        elif case == 'lyapunov':
            case_lyapunov(args.duration)
        else:
            case_ensemble(args.duration, args.ensemble)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

"""The four tracking-control examples of thesis ch. 6 (spec beam.md §12-§13), embedded.

Usage::

    .venv/bin/python benchmarks/beam_control_examples.py [--examples 1 2 3 4]
        [--duration 0.5] [--method M --dt DT] [--scan-modified-verlet 2.5e-6 2.25e-6 2e-6]
        [--sampled 1e-5 2e-5 ...] [--track-gains C K] [--json]

Each example runs from its built-in YAML (30 elements, classical, SRI, full clamp, thesis
steps) with the law inside every integrator stage (`run_continuous`, fused: one elastic
force per stage) and prints the constraint errors, the control forces and, per example, the
thesis's claim: Ex. 1-2 forces only in x and z; Ex. 3 the error against the exact stabilised
solution phi(t) = (phi0 + (phi0' + 80 phi0) t) e^(-80 t); Ex. 4 the time from which the tip
stays within 1 % of R. ``--scan-modified-verlet`` runs Ex. 3 with the modified Verlet of
spec §11 at the given steps (where it stops, the estimated limit); ``--sampled`` runs each
example sample-and-hold (`run_sampled`) over 0.01 s at the given control periods.
"""

from __future__ import annotations

import argparse
import json
import math
import time

import numpy as np

from ucm_dynamics.beam import stability
from ucm_dynamics.beam.control import BeamInstabilityError, run_continuous, run_sampled
from ucm_dynamics.beam.control_scenario import EXAMPLES, load_example

R, OMEGA = 0.05, 200.0


def _rows(law, prefix):
    return np.array([name.split('.', 1)[1].startswith(prefix) for name in law.names])


def _common(example, run, wall):
    law = example.law
    position = np.array([name.split('.')[1] == 'r' for name in law.names])
    phi = np.abs(run.phi)
    out = {
        'example': example.name,
        'rows': law.m,
        'method': None,
        'dt': None,
        'duration': float(run.t[-1]),
        'wall_s': wall,
        'nfev': run.nfev,
        'max_phi_position_m': float(np.max(phi[:, position])),
        'end_phi_position_m': float(np.max(phi[-1, position])),
        'max_phi_dot': float(np.max(np.abs(run.phi_dot))),
    }
    if np.any(~position):
        out['max_phi_gradient'] = float(np.max(phi[:, ~position]))
    nodes, _ = law.node_forces(run.u[0])
    forces = np.array([law.node_forces(u)[1] for u in run.u])  # (records, nodes, 3)
    out['max_force_N'] = {
        f'node{node}': [float(x) for x in np.max(np.abs(forces[:, k]), axis=0)]
        for k, node in enumerate(nodes)
    }
    return out


def _ex3(run):
    t = run.t
    exact_y = -R * OMEGA * t * np.exp(-80 * t)
    exact_z = (-R - 80 * R * t) * np.exp(-80 * t)
    out = {
        'max_phi_minus_exact_m': float(
            max(np.max(np.abs(run.phi[:, 1] - exact_y)), np.max(np.abs(run.phi[:, 2] - exact_z)))
        ),
        'peak_phi_y_m': float(np.max(np.abs(run.phi[:, 1]))),
        'peak_phi_y_at_s': float(t[np.argmax(np.abs(run.phi[:, 1]))]),
    }
    for when in (0.1, 0.2, 0.3, 0.4, 0.5):
        if when <= t[-1] + 1e-12:
            k = int(np.argmin(np.abs(t - when)))
            out[f'phi_at_{when}_s_m'] = float(np.max(np.abs(run.phi[k])))
    return out


def _ex4(example, run):
    tip = example.model.free_index(example.model.params.n_elements, '1', 0)
    radius = np.hypot(run.q[:, tip + 1], run.q[:, tip + 2])
    near = np.abs(radius - R) <= 0.01 * R
    stays = next((k for k in range(len(near)) if np.all(near[k:])), None)
    out = {'within_1pct_of_R_from_s': None if stays is None else float(run.t[stays])}
    k = int(np.argmin(np.abs(run.t - 0.15)))
    out['radius_at_0.15_s_over_R'] = float(radius[k] / R)
    for when in (0.1, 0.2, 0.3, 0.4, 0.5):
        if when <= run.t[-1] + 1e-12:
            k = int(np.argmin(np.abs(run.t - when)))
            out[f'phi_at_{when}_s_m'] = float(np.max(np.abs(run.phi[k])))
    return out


def run_example(
    index: int,
    duration: float,
    method: str | None,
    dt: float | None,
    gains: tuple[float, float] | None = None,
) -> dict:
    control = None if gains is None else {'track': {'c': gains[0], 'k': gains[1]}}
    example = load_example(EXAMPLES[index - 1], control=control)
    method = method or example.method
    dt = dt or example.dt
    law = example.law
    law(0.0, example.q0, example.v0)  # compile / load the kernel cache
    start = time.perf_counter()
    run = run_continuous(law, example.q0, example.v0, duration, method, dt, example.record_period)
    wall = time.perf_counter() - start
    out = _common(example, run, wall)
    out['method'], out['dt'] = method, dt
    out['steps'] = round(duration / dt)
    if index in (1, 2):
        forces = out['max_force_N']
        out['max_Fy_over_max_F'] = max(f[1] / max(f) for f in forces.values())
    if index == 3:
        out.update(_ex3(run))
    if index == 4:
        out.update(_ex4(example, run))
    factor = stability.STABILITY_FACTORS.get(method)
    if factor is not None:
        out['stable_step_end_s'] = stability.stable_step(example.model, method, run.q[-1])
        out['stable_step_min_s'] = min(
            stability.stable_step(example.model, method, q)
            for q in run.q[:: max(1, len(run.q) // 10)]
        )
    return out


def scan_modified_verlet(steps: list[float], duration: float) -> list[dict]:
    """Ex. 3 with the modified Verlet at each step: where it stops, or its error floor."""
    example = load_example(EXAMPLES[2])
    results = []
    for dt in steps:
        start = time.perf_counter()
        entry = {'dt': dt}
        try:
            run = run_continuous(
                example.law, example.q0, example.v0, duration, 'modified_verlet', dt, 1e-3
            )
            t = run.t
            exact_y = -R * OMEGA * t * np.exp(-80 * t)
            exact_z = (-R - 80 * R * t) * np.exp(-80 * t)
            entry['stable'] = True
            entry['max_phi_minus_exact_m'] = float(
                max(
                    np.max(np.abs(run.phi[:, 1] - exact_y)),
                    np.max(np.abs(run.phi[:, 2] - exact_z)),
                )
            )
            entry['end_phi_m'] = float(np.max(np.abs(run.phi[-1])))
            entry['stable_step_min_s'] = min(
                stability.stable_step(example.model, 'verlet', q) for q in run.q[::25]
            )
        except BeamInstabilityError as error:
            entry['stable'] = False
            entry['error'] = str(error)
        entry['wall_s'] = time.perf_counter() - start
        results.append(entry)
    return results


def sampled(periods: list[float], duration: float) -> list[dict]:
    """Sample-and-hold at each control period: max constraint error over `duration`."""
    results = []
    for index, name in enumerate(EXAMPLES, start=1):
        example = load_example(name)
        for period in periods:
            entry = {'example': name, 'control_period': period}
            try:
                run = run_sampled(
                    example.law,
                    example.q0,
                    example.v0,
                    duration,
                    period,
                    example.method,
                    example.dt,
                )
                position = np.array([n.split('.')[1] == 'r' for n in example.law.names])
                entry['max_phi_position_m'] = float(np.max(np.abs(run.phi[:, position])))
                if index == 3:
                    entry.update(
                        {k: v for k, v in _ex3(run).items() if k == 'max_phi_minus_exact_m'}
                    )
            except BeamInstabilityError as error:
                entry['error'] = str(error)
            results.append(entry)
    return results


def _print(result: dict) -> None:
    print(f'{result.get("example", "")}:')
    for key, value in result.items():
        if key == 'example':
            continue
        if isinstance(value, float):
            value = f'{value:.3g}'
        elif isinstance(value, dict):
            value = ', '.join(
                f'{k}: [{", ".join(f"{x:.3g}" for x in v)}]' for k, v in value.items()
            )
        print(f'  {key}: {value}')


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--examples', type=int, nargs='*', default=[1, 2, 3, 4])
    parser.add_argument('--duration', type=float, default=0.5)
    parser.add_argument('--method', default=None, help='override the YAML integrator')
    parser.add_argument('--dt', type=float, default=None)
    parser.add_argument('--scan-modified-verlet', type=float, nargs='*', default=None)
    parser.add_argument('--sampled', type=float, nargs='*', default=None)
    parser.add_argument('--sampled-duration', type=float, default=0.01)
    parser.add_argument(
        '--track-gains',
        type=float,
        nargs=2,
        default=None,
        metavar=('C', 'K'),
        help='override control.track.c, .k (e.g. Ex. 4 stabilised: 160 6400)',
    )
    parser.add_argument('--json', action='store_true')
    args = parser.parse_args(argv)
    if any(i not in (1, 2, 3, 4) for i in args.examples):
        parser.error('`--examples` takes 1..4')
    if not (math.isfinite(args.duration) and args.duration > 0):
        parser.error('`--duration` must be > 0')
    if args.track_gains is not None and any(i in (1, 2) for i in args.examples):
        parser.error('`--track-gains` applies to examples 3 and 4 (Ex. 2 pins node 21 exactly)')
    results = [
        run_example(i, args.duration, args.method, args.dt, args.track_gains)
        for i in args.examples
    ]
    if args.scan_modified_verlet:
        results.append(
            {
                'example': 'ex3 modified Verlet',
                'scan': scan_modified_verlet(args.scan_modified_verlet, args.duration),
            }
        )
    if args.sampled:
        results.append(
            {'example': 'sampled', 'runs': sampled(args.sampled, args.sampled_duration)}
        )
    if args.json:
        print(json.dumps(results, indent=1))
        return 0
    for result in results:
        if 'scan' in result or 'runs' in result:
            print(f'{result["example"]}:')
            for entry in result.get('scan', result.get('runs')):
                print(
                    '  '
                    + ', '.join(
                        f'{k}: {v:.3g}' if isinstance(v, float) else f'{k}: {v}'
                        for k, v in entry.items()
                    )
                )
            continue
        _print(result)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

"""Print the chapter-5 reproduction numbers of the beam (spec §13, §15).

Usage::

    python -m ucm_dynamics.beam.reproduce [case ...] [--backend numba|numpy] [--horizon T]

Cases: ``locking``, ``stable``, ``solvers`` (Verlet vs RK4, energy drift, J), ``convergence``
(LRMS vs the finest run), ``clamp`` (full vs partial), or ``all`` (default). Runs use the
thesis beam (classical element, Neo-Hookean) and the numba kernel unless told otherwise.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from ucm_dynamics.beam import BeamModel, diagnostics, stability
from ucm_dynamics.beam.simulation import simulate

CASES = (
    'locking',
    'stable',
    'solvers',
    'convergence',
    'clamp',
    'timestep',
    'elements',
    'materials',
)
THESIS_STEPS = {8: 3.3e-6, 30: 2.6e-6, 60: 1.6e-6}
CONVERGENCE_ELEMENTS = (5, 10, 15, 30, 60, 90, 150)
SAMPLE_PERIOD = 5e-3  # [s] sampling of trajectories for comparisons


def _safe_step(model: BeamModel) -> float:
    """A Verlet step 5 % under the linear limit, rounded down to 0.01 µs."""
    return np.floor(0.95 * stability.stable_step(model) * 1e8) / 1e8


def _run(model, horizon, dt, method='verlet', record_period=SAMPLE_PERIOD):
    start = time.perf_counter()
    trajectory = simulate(model, horizon, dt, method=method, record_period=record_period)
    return trajectory, time.perf_counter() - start


def case_locking(backend: str, horizon: float, finest: int) -> None:
    """5 elements, full 5×3×3 integration, both clamps: lowest tip point (thesis 0.04 m at
    0.115 s; spec §15 −0.039 m at 0.113 s)."""
    print('== locking: 5 elements, classical, full integration, Verlet dt = 3.3e-6 s')
    for clamp in ('full', 'partial'):
        model = BeamModel.from_params(
            n_elements=5, integration='full', clamp=clamp, backend=backend
        )
        run, wall = _run(model, 0.16, 3.3e-6, record_period=2.5e-4)
        z = np.array([diagnostics.tip_position(model, q)[2] for q in run.q])
        i = int(np.argmin(z))
        print(
            f'  {clamp:7s} clamp: tip lowest z = {z[i]:.5f} m at t = {run.t[i]:.4f} s  '
            f'(wall {wall:.1f} s)'
        )
    sri = BeamModel.from_params(n_elements=5, integration='sri', backend=backend)
    run, _ = _run(sri, 0.113, 3.3e-6, record_period=0.113)
    print(
        f'  SRI, same beam: tip z at 0.113 s = {diagnostics.tip_position(sri, run.q[-1])[2]:.5f}'
        ' m (no locking)'
    )


def case_stable(backend: str, horizon: float, finest: int) -> None:
    """Linearised Verlet limits 2/ω_max at the undeformed state vs the thesis's steps."""
    print('== largest stable step (2/omega_max, undeformed, SRI, full clamp)')
    for n in (5, 8, 30, 60, 90):
        model = BeamModel.from_params(n_elements=n, backend=backend)
        verlet, rk4 = stability.stable_step(model), stability.stable_step(model, 'rk4')
        thesis = f'thesis Verlet {THESIS_STEPS[n]:.2g} s' if n in THESIS_STEPS else ''
        print(f'  {n:3d} elements: Verlet {verlet:.4g} s, RK4 {rk4:.4g} s  {thesis}')


def case_solvers(backend: str, horizon: float, finest: int) -> None:
    """8 elements, 0.5 s: Verlet 3.3e-6 vs RK4 4e-6 (thesis steps), energy drift, J ≈ 1."""
    horizon = min(horizon, 0.5) if horizon else 0.5
    print(f'== solvers: 8 elements, SRI, full clamp, {horizon} s')
    model = BeamModel.from_params(n_elements=8, backend=backend)
    verlet, wall_v = _run(model, horizon, 3.3e-6, record_period=1e-3)
    rk4, wall_r = _run(model, horizon, 4e-6, method='rk4', record_period=1e-3)
    points = diagnostics.axis_points([model.params.length / 2, model.params.length])
    xv = diagnostics.position_history(model, verlet.q, points)
    xr = diagnostics.position_history(model, rk4.q, points)
    difference = np.abs(xv - xr).max(axis=(0, 2))
    print(
        f'  Verlet {verlet.nsteps} steps in {wall_v:.1f} s; RK4 {rk4.nsteps} steps in '
        f'{wall_r:.1f} s'
    )
    print(
        f'  max |Verlet − RK4|: tip {difference[1]:.2e} m, mid-span {difference[0]:.2e} m; '
        f'LRMS (x, z) = {diagnostics.lrms_error(xv, xr)[[0, 2]].round(2)}'
    )
    e = diagnostics.energy_history(model, verlet.q, verlet.v)
    scale = np.abs(e['gravitational']).max()
    drift = np.abs(e['total'] - e['total'][0]).max()
    print(
        f'  Verlet energy: max |ΔE| = {drift:.2e} J vs max |V_grav| = {scale:.3e} J '
        f'(relative {drift / scale:.1e})'
    )
    midpoints = diagnostics.element_midpoints(model, [2, 4, 6, 8])
    J = np.array([diagnostics.jacobians(model, q, midpoints) for q in verlet.q])
    print(f'  J at midpoints of elements 2, 4, 6, 8: max |J − 1| = {np.abs(J - 1).max():.2e}')
    S = np.array([diagnostics.free_end_stress(model, q)[0, 0] for q in verlet.q])
    print(f'  PK2 S_xx at the free end: max |S_xx| = {np.abs(S).max():.3e} Pa')
    print(f'  tip at {horizon} s: {diagnostics.tip_position(model, verlet.q[-1]).round(5)} m')


_CACHE: dict = {}


def _sri_run(n: int, clamp: str, backend: str, horizon: float):
    key = (n, clamp, horizon)
    if key not in _CACHE:
        model = BeamModel.from_params(n_elements=n, clamp=clamp, backend=backend)
        run, wall = _run(model, horizon, _safe_step(model))
        _CACHE[key] = (model, run, wall)
    return _CACHE[key]


def case_convergence(backend: str, horizon: float, finest: int) -> None:
    """SRI classical beams of 5 … ``finest`` elements; LRMS (5.46) of the positions at
    x = L/5 … L against the finest run (thesis: 150)."""
    horizon = horizon or 0.3
    print(
        f'== convergence: SRI, full clamp, {horizon} s, points x = L/5 ... L, '
        f'sampled every {SAMPLE_PERIOD} s'
    )
    points = diagnostics.axis_points(np.arange(1, 6) * 0.35 / 5)
    counts = [n for n in CONVERGENCE_ELEMENTS if n < finest]
    ref_model, ref_run, ref_wall = _sri_run(finest, 'full', backend, horizon)
    reference = diagnostics.position_history(ref_model, ref_run.q, points)
    print(
        f'  reference {finest} elements: {ref_run.nsteps} steps in {ref_wall:.0f} s, '
        f'tip at {horizon} s = {reference[-1, -1].round(5)} m'
    )
    for n in counts:
        model, run, wall = _sri_run(n, 'full', backend, horizon)
        positions = diagnostics.position_history(model, run.q, points)
        x, _, z = diagnostics.lrms_error(reference, positions)
        tip = np.abs(positions[:, -1] - reference[:, -1]).max()
        print(
            f'  {n:3d} elements: LRMS x {x:6.2f}, z {z:6.2f}; max tip difference {tip:.2e} m'
            f'  ({run.nsteps} steps, {wall:.0f} s)'
        )


def case_clamp(backend: str, horizon: float, finest: int) -> None:
    """Full vs partial clamp, SRI, 30 elements up to ``finest`` (at most 90)."""
    horizon = horizon or 0.3
    print(f'== clamping: full vs partial, SRI, {horizon} s')
    points = diagnostics.axis_points([0.175, 0.35])
    for n in [n for n in (30, 60, 90) if n <= finest]:
        model_f, run_f, _ = _sri_run(n, 'full', backend, horizon)
        model_p, run_p, _ = _sri_run(n, 'partial', backend, horizon)
        xf = diagnostics.position_history(model_f, run_f.q, points)
        xp = diagnostics.position_history(model_p, run_p.q, points)
        d = np.abs(xf - xp).max(axis=(0, 2))
        print(f'  {n:3d} elements: max |full − partial| tip {d[1]:.2e} m, mid-span {d[0]:.2e} m')


def case_timestep(backend: str, horizon: float, finest: int) -> None:
    """30 elements, Verlet at 2.5e-6 s vs 1.25e-6 s (thesis §5.8.6.1: 60 elements, ~1e-9)."""
    horizon = horizon or 0.5
    print(f'== time step: 30 elements, SRI, Verlet 2.5e-6 vs 1.25e-6 s, {horizon} s')
    model = BeamModel.from_params(n_elements=30, backend=backend)
    points = diagnostics.axis_points([0.175, 0.35])
    coarse, _ = _run(model, horizon, 2.5e-6)
    fine, _ = _run(model, horizon, 1.25e-6)
    d = np.abs(
        diagnostics.position_history(model, coarse.q, points)
        - diagnostics.position_history(model, fine.q, points)
    ).max(axis=(0, 2))
    print(f'  max difference: tip {d[1]:.2e} m, mid-span {d[0]:.2e} m')


def case_elements(backend: str, horizon: float, finest: int) -> None:
    """30 elements, SRI, full clamp: classical vs 3253 vs lower-order (thesis Fig. 5.11)."""
    horizon = horizon or 0.5
    print(f'== elements: 30 elements, SRI, full clamp, {horizon} s (vs classical)')
    points = diagnostics.axis_points([0.175, 0.35])
    histories = {}
    for element in ('classical', '3253', 'lower'):
        model = BeamModel.from_params(n_elements=30, element=element, backend=backend)
        run, wall = _run(model, horizon, _safe_step(model))
        histories[element] = diagnostics.position_history(model, run.q, points)
        tip = histories[element][-1, 1]
        print(f'  {element:9s}: tip at {horizon} s = {tip.round(5)} m ({wall:.0f} s)')
    for element in ('3253', 'lower'):
        d = np.abs(histories[element] - histories['classical']).max(axis=(0, 2))
        print(f'  max |{element} − classical|: tip {d[1]:.2e} m, mid-span {d[0]:.2e} m')


def case_materials(backend: str, horizon: float, finest: int) -> None:
    """30 elements, SRI, full clamp: Neo-Hookean, Mooney–Rivlin, Yeoh (thesis §5.8.7)."""
    horizon = horizon or 0.5
    print(f'== materials: 30 elements, SRI, full clamp, {horizon} s')
    for material in ('neo_hookean', 'mooney_rivlin', 'yeoh'):
        model = BeamModel.from_params(n_elements=30, material=material, backend=backend)
        run, wall = _run(model, horizon, _safe_step(model))
        z = [diagnostics.tip_position(model, q)[2] for q in run.q]
        e = diagnostics.energy_history(model, run.q[::10], run.v[::10])
        drift = np.abs(e['total'] - e['total'][0]).max() / np.abs(e['gravitational']).max()
        print(
            f'  {material:13s}: lowest tip z {min(z):.4f} m, tip at {horizon} s '
            f'{diagnostics.tip_position(model, run.q[-1]).round(4)} m, relative energy drift '
            f'{drift:.1e} ({wall:.0f} s)'
        )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('cases', nargs='*', default=['all'], choices=[*CASES, 'all'])
    parser.add_argument('--backend', default='numba', choices=['numba', 'numpy'])
    parser.add_argument(
        '--horizon',
        type=float,
        default=None,
        help='duration [s] of the convergence/clamp/solver runs',
    )
    parser.add_argument(
        '--finest', type=int, default=90, help='element count of the convergence reference'
    )
    args = parser.parse_args(argv)
    cases = CASES if 'all' in args.cases else args.cases
    for case in cases:
        globals()[f'case_{case}'](args.backend, args.horizon, args.finest)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

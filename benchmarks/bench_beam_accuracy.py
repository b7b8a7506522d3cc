"""Work-precision of the beam integrators: Verlet, RK4 and generalized-alpha (issue 13).

Usage: ``scripts/bench beam-accuracy [--quick] [--json] [--no-energy] [--no-plot]``.

The 30-element SRI beam of the thesis (classical element, Neo-Hookean, fully clamped, numba
kernel) falls from rest for 0.5 s. Every run records every 1 ms; its error is the largest
Euclidean distance of its tip from the tip of a fine reference (Verlet at 1.25e-6 s,
400 000 steps, cached in ``benchmarks/out/``, gitignored). Measured, each once, in this
process and on the same machine:

- Verlet at its stability limit (2.7e-6 s, 0.99 × 2/ω_max) and below (2.6e-6 s, the
  thesis's step; 2e-6 s), RK4 at its limit (3.8e-6 s) and the thesis's 2.5e-6 s: the
  built-in scenario ``beam_30_sri`` with ``integrator.method`` and ``integrator.dt`` set,
  run in process as ``ucm run --mode embedded`` runs it (`simulate_scenario`);
- generalized-alpha, dt from 1e-5 to 1e-3 s, for ρ∞ = 0.7, 0.9 and 1, through
  ``integrators.integrate_implicit(BeamSystem.of(model), ...)``, with Newton statistics;
- the step at which generalized-alpha reaches a tip error of 1e-6 m (interpolated in the
  sweep, then run), and its wall time against the Verlet runs (the goal: 10x less);
- energy over 2 s with generalized-alpha (ρ∞ = 1 and 0.9 at 2e-5 s; 0.9 at 7e-5 s): the total, and
  U_el split into its distortional (bending, shear: the resolved motion) and volumetric
  (the κ = 1e9 Pa penalty: the stiff modes) parts.

- the goal through the CLI (``--cli``, or ``--cli-only``): ``scripts/ucm run beam_30_sri
  --mode embedded`` (Verlet at its 2.6e-6 s) against the same call with ``--set
  integrator.method=generalized_alpha --set integrator.dt=DT`` (and ``--set
  integrator.rho_inf=0.7`` for the second ρ∞ of `CLI_RHOS`), whole processes (start-up,
  compilation-cache loading, recording and summary included), DT per ρ∞ the largest of
  1 ms / k whose recorded tip is within 1e-6 m of the reference; best of `CLI_REPEATS`,
  alternated; the goal's ratio is the better ρ∞'s. With it, what a run is made of (`floor`):
  the 2 ms run of the same call (start-up) plus one force (`force_cost`, in this process)
  per Newton correction of the run, and the Verlet run over that floor.

The machine is shared: wall and CPU times are both reported; ratios come from runs of this
process. The work-precision and energy figures go to ``docs/img/``.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import os
from pathlib import Path
import re
import resource
import subprocess
import sys
import tempfile
import time
import timeit

import numpy as np

from ucm_dynamics import scenarios
from ucm_dynamics.beam import BeamModel, elastic_compiled, stability
from ucm_dynamics.beam.implicit import BeamSystem
from ucm_dynamics.generalized_alpha import DEFAULT_RHO_INF, NewtonError
from ucm_dynamics.integrators import integrate_implicit
from ucm_dynamics.simulate import simulate_scenario

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / 'benchmarks' / 'out'
IMG = ROOT / 'docs' / 'img'
N_ELEMENTS = 30
DURATION = 0.5
RECORD = 1e-3
REFERENCE_DT = 1.25e-6
GOAL = 1e-6  # m, tip accuracy over the free fall
VERLET_DTS = (2.7e-6, 2.6e-6, 2.0e-6)
RK4_DTS = (3.8e-6, 2.5e-6)
GA_DTS = (1e-5, 2e-5, 5e-5, 7e-5, 1e-4, 2e-4, 5e-4, 1e-3)
GA_RHOS = (0.7, 0.9, 1.0)
ENERGY_DURATION = 2.0
# (ρ∞, dt): dt = 2e-5 s passes the compressive buckling of the swinging beam after ~1.1 s
# (fast, large-strain vibrations of the gradients follow); the goal step does not
ENERGY_RUNS = ((1.0, 2e-5), (0.9, 2e-5), (0.9, 7e-5))
FAIR_REPEATS = 3
FAIR_WINDOW = 0.05  # s of Verlet per repeat (its cost per step is constant)
CLI_REPEATS = 3  # best of 3, alternated: a ~4 s process varies by ±15 % on this machine
#: ρ∞ tried through the CLI (the default, and the cheaper one of the sweep at the goal), and
#: per ρ∞ the k of the steps 1 ms / k tried, largest step first (whole steps per record)
CLI_RHOS = (DEFAULT_RHO_INF, 0.7)
CLI_STEPS = {DEFAULT_RHO_INF: (15, 16, 17, 18, 20), 0.7: (16, 17, 18, 19, 20)}


def model() -> BeamModel:
    return BeamModel.from_params(
        n_elements=N_ELEMENTS, element='classical', integration='sri', clamp='full',
        backend='numba',
    )  # fmt: skip


#: force evaluations per step of the fixed-step methods (one more starts the run)
FORCES_PER_STEP = {'verlet': 1, 'rk4': 4}


def explicit_run(method: str, dt: float, duration: float) -> dict:
    """``beam_30_sri`` with ``method`` at ``dt`` [s] over ``duration`` [s], run as ``ucm run
    --mode embedded`` runs it: t and q at every `RECORD`, steps, and the wall and CPU
    seconds of the run (the scenario's build not included)."""
    sets = {'integrator.method': method, 'integrator.dt': dt, 'run.duration': duration,
            'run.record_period': min(RECORD, duration)}  # fmt: skip
    sc = scenarios.load('beam_30_sri', sets)
    p = sc.model.params
    if (p.n_elements, p.element, p.integration, p.clamp, p.backend) != (
        N_ELEMENTS,
        'classical',
        'sri',
        'full',
        'numba',
    ):
        raise RuntimeError('beam_30_sri is no longer the beam of this benchmark (`model`)')
    t, q = [], []

    def record(time_s, q_now, v_now, u_now):
        t.append(time_s)
        q.append(np.array(q_now))

    wall, cpu = time.perf_counter(), time.process_time()
    stats = simulate_scenario(sc, recorder=record)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    steps = (stats.nfev - 1) // FORCES_PER_STEP[method]
    return {'t': np.array(t), 'q': np.array(q), 'steps': steps, 'wall': wall, 'cpu': cpu}


def tip_index(beam: BeamModel) -> int:
    return beam.free_index(beam.params.n_elements, '1', 0)


def reference(duration: float) -> dict:
    """Fine Verlet run (tip and time of every record), cached in benchmarks/out/."""
    path = OUT / f'beam_reference_{N_ELEMENTS}el_{duration:g}s_verlet_{REFERENCE_DT:g}.npz'
    if path.exists():
        data = np.load(path)
        return {k: data[k] for k in data.files}
    beam = model()
    run = explicit_run('verlet', REFERENCE_DT, duration)
    OUT.mkdir(parents=True, exist_ok=True)
    i = tip_index(beam)
    data = {'t': run['t'], 'q': run['q'], 'tip': run['q'][:, i : i + 3],
            'wall': np.array(run['wall']), 'cpu': np.array(run['cpu']),
            'steps': np.array(run['steps'])}  # fmt: skip
    np.savez(path, **data)
    return data


def _error(beam: BeamModel, q: np.ndarray, ref: dict) -> float:
    i = tip_index(beam)
    return float(np.max(np.linalg.norm(q[:, i : i + 3] - ref['tip'], axis=1)))


def run_explicit(beam, method, dt, duration, ref) -> dict:
    run = explicit_run(method, dt, duration)
    return {'method': method, 'dt': dt, 'wall_s': run['wall'], 'cpu_s': run['cpu'],
            'steps': run['steps'], 'force_evaluations': 1 + FORCES_PER_STEP[method] * run['steps'],
            'error_m': _error(beam, run['q'], ref)}  # fmt: skip


def run_alpha(beam, dt, rho_inf, duration, ref, **kwargs) -> dict:
    system = BeamSystem.of(beam)
    q0, v0 = beam.initial_state()
    result = {'method': 'generalized_alpha', 'dt': dt, 'rho_inf': rho_inf}
    wall, cpu = time.perf_counter(), time.process_time()
    try:
        run = integrate_implicit(
            system, (0.0, duration), q0, v0, dt=dt, rho_inf=rho_inf, record_period=RECORD,
            **kwargs,
        )  # fmt: skip
    except NewtonError as error:
        result.update(failed=str(error), wall_s=time.perf_counter() - wall)
        return result
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    stats = run.stats
    result.update(
        wall_s=wall, cpu_s=cpu, steps=run.nsteps, error_m=_error(beam, run.q, ref),
        force_evaluations=run.nfev, iterations_per_step=stats.mean_iterations,
        max_iterations=stats.max_iterations, refreshes=stats.refreshes,
        full_refreshes=stats.full_refreshes, forced_refreshes=stats.forced_refreshes,
        factorizations=stats.factorizations,
    )  # fmt: skip
    return result


def goal_step(sweep: list[dict], rho_inf: float) -> float | None:
    """The dt where the tip error of the ρ∞ sweep crosses GOAL (log-log interpolation)."""
    points = sorted(
        (r['dt'], r['error_m']) for r in sweep if r.get('rho_inf') == rho_inf and 'error_m' in r
    )
    for (d0, e0), (d1, e1) in itertools.pairwise(points):
        if e0 <= GOAL < e1:
            s = (math.log(GOAL) - math.log(e0)) / (math.log(e1) - math.log(e0))
            return float(math.exp(math.log(d0) + s * (math.log(d1) - math.log(d0))))
    return None


# --- timing of the pieces (the profile of a generalized-alpha step) -------------------------


def piece_times(beam: BeamModel, repeats: int = 7) -> dict:
    """Best-of CPU times [us] of one force, one correction's linear algebra, the tangents."""
    from scipy.linalg import lapack

    from ucm_dynamics import band_kernels

    system = BeamSystem.of(beam)
    kernels = system.kernels
    # a small deformation: S = 1e9 M + K stays positive definite (no early exit of Cholesky)
    f = beam.initial_state()[0] + 1e-6 * np.random.default_rng(0).standard_normal(beam.n_free)
    S = 1e9 * system.mass_band + kernels.tangent_band(f)
    K = np.asfortranarray(kernels.tangent_band(f))
    band = np.asfortranarray(system.mass_band)
    factor = np.empty(band.shape, order='F')
    band_kernels.factorise_band(band, K, 1e9, factor)
    sparse = band_kernels.mass_sparse(np.asfortranarray(system.mass_band))
    fn, args = system.compiled_force
    x, q, v, work = np.zeros(beam.n_free), f.copy(), f.copy(), np.empty(beam.n_free)
    no_columns, no_force = np.zeros((0, 0)), np.zeros(0)  # no Woodbury term, no control

    def best(call, n):
        call()
        times = []
        for _ in range(repeats):
            start = time.process_time()
            for _ in range(n):
                call()
            times.append((time.process_time() - start) / n)
        return 1e6 * min(times)

    def update():
        band_kernels.newton_update(*sparse, factor, no_columns, no_columns, args[0],
                                   no_force, q, v, x, 1e9, 1.0, work)  # fmt: skip

    return {
        'force_us': best(lambda: fn(f, *args), 200),
        'correction_linear_algebra_us': best(update, 200),
        'tangent_volumetric_us': best(lambda: kernels.tangent_band(f, 2), 20),
        'tangent_whole_us': best(lambda: kernels.tangent_band(f), 5),
        'tangent_soft_coarse_us': best(lambda: system.soft_kernels.tangent_band(f, 1), 10),
        'tangent_fd_us': best(lambda: system.tangent_banded(0.0, f, f), 1)
        if system.tangent == 'fd'
        else best(lambda: BeamSystem.of(beam, 'fd').tangent_banded(0.0, f, f), 1),
        'factorization_us': best(lambda: band_kernels.factorise_band(band, K, 1e9, factor), 50),
        'lapack_dpbtrf_us': best(lambda: lapack.dpbtrf(S, lower=0), 50),
        'verlet_accel_us': best(lambda: beam.accel(0.0, f, f), 200),
    }


# --- energy -------------------------------------------------------------------------------


def fair_timing(beam: BeamModel, dt_goal: float, rho: float, duration: float) -> dict:
    """Goal runs of generalized-alpha interleaved with short Verlet windows (2.6e-6 s), best
    of `FAIR_REPEATS` each: both see the same load; Verlet scaled to the whole run."""
    q0, v0 = beam.initial_state()
    system = BeamSystem.of(beam)
    ga_wall, ga_cpu, v_wall, v_cpu = [], [], [], []
    for _ in range(FAIR_REPEATS):
        wall, cpu = time.perf_counter(), time.process_time()
        integrate_implicit(system, (0.0, duration), q0, v0, dt=dt_goal, rho_inf=rho,
                           record_period=RECORD)  # fmt: skip
        ga_wall.append(time.perf_counter() - wall)
        ga_cpu.append(time.process_time() - cpu)
        window = explicit_run('verlet', 2.6e-6, FAIR_WINDOW)
        v_wall.append(window['wall'] / window['steps'])
        v_cpu.append(window['cpu'] / window['steps'])
    full = math.ceil(duration / 2.6e-6 - 1e-9)
    return {
        'dt': dt_goal, 'rho_inf': rho, 'ga_wall_s': min(ga_wall), 'ga_cpu_s': min(ga_cpu),
        'verlet_wall_s': full * min(v_wall), 'verlet_cpu_s': full * min(v_cpu),
        'ratio_wall': full * min(v_wall) / min(ga_wall),
        'ratio_cpu': full * min(v_cpu) / min(ga_cpu),
        'verlet_us_per_step': 1e6 * min(v_cpu),
    }  # fmt: skip


def cli_run(sets: list[str], out: Path) -> dict:
    """One ``scripts/ucm run beam_30_sri --mode embedded`` process: wall and CPU [s]."""
    command = [str(ROOT / 'scripts' / 'ucm'), 'run', 'beam_30_sri', '--mode', 'embedded',
               '--out', str(out), '--force']  # fmt: skip
    for item in sets:
        command += ['--set', item]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    wall = time.perf_counter()
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - wall
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    result = {'command': 'scripts/ucm run beam_30_sri --mode embedded ' +
              ' '.join(f'--set {x}' for x in sets), 'wall_s': wall, 'cpu_s': cpu,
              'exit': done.returncode}  # fmt: skip
    note = [line for line in done.stderr.splitlines() if line.startswith('[ucm] generalized')]
    if note:
        result['newton'] = note[-1][6:]
    if done.returncode:
        result['failed'] = done.stderr.strip().splitlines()[-1]
    return result


def cli_goal(beam: BeamModel, ref: dict) -> dict:
    """The goal through the CLI (module docstring): Verlet default vs generalized-alpha, for
    each ρ∞ of `CLI_RHOS` at the largest step of `CLI_STEPS` that meets the goal."""
    from ucm_bringup.analysis import load_recording

    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / 'run.mcap'

        def alpha(dt, rho):
            # all digits: 1 ms / k must give k steps per record period, not k + 1
            sets = ['integrator.method=generalized_alpha', f'integrator.dt={dt!r}']
            if rho != DEFAULT_RHO_INF:
                sets.append(f'integrator.rho_inf={rho!r}')
            run = cli_run(sets, out)
            if not run['exit']:
                run['error_m'] = _error(beam, load_recording(out).q, ref)
            run['dt'] = float(f'{dt:.6g}')
            run['dt_exact'] = dt  # the repeats run this one (the rounded dt is 1 ms/(k + 1))
            run['rho_inf'] = rho
            return run

        # warm numba's cache first (a first run compiles the kernels: ~20 s for the force,
        # ~40 s for the generalized-alpha step loop): one short run of each method
        warm = [cli_run(['run.duration=0.002'], out),
                cli_run(['run.duration=0.002', 'integrator.method=generalized_alpha',
                         f'integrator.dt={RECORD / 17!r}'], out)]  # fmt: skip
        tried, alphas = {}, {}
        for rho in CLI_RHOS:  # the largest step that meets the goal, per ρ∞
            tried[rho] = []
            for k in CLI_STEPS[rho]:
                tried[rho].append(alpha(RECORD / k, rho))
                if tried[rho][-1].get('error_m', math.inf) <= GOAL:
                    alphas[rho] = [tried[rho][-1]]
                    break
        verlet, force_s = [], math.inf
        for k in range(CLI_REPEATS):  # alternated: all see the same load
            force_s = min(force_s, force_cost(beam))  # for `floor`, in the same windows
            verlet.append(cli_run([], out))
            if k == 0:
                verlet[-1]['error_m'] = _error(beam, load_recording(out).q, ref)
            if k:
                for rho, runs in alphas.items():
                    runs.append(alpha(runs[0]['dt_exact'], rho))
    best_v = min(verlet, key=lambda r: r['wall_s'])
    verlet_cpu = min(r['cpu_s'] for r in verlet)
    by_rho = {}
    for rho, runs in alphas.items():
        best_a = min(runs, key=lambda r: r['wall_s'])
        cpu = min(r['cpu_s'] for r in runs)
        by_rho[rho] = {
            'dt': runs[0]['dt'], 'alpha_error_m': runs[0].get('error_m'), 'runs': runs,
            'alpha_wall_s': best_a['wall_s'], 'alpha_cpu_s': cpu,
            'ratio_wall': best_v['wall_s'] / best_a['wall_s'], 'ratio_cpu': verlet_cpu / cpu,
        }  # fmt: skip
    for b in by_rho.values():
        b.update(floor(b['runs'][0], warm[1]['wall_s'], force_s, best_v['wall_s']))
    best = max(by_rho, key=lambda rho: by_rho[rho]['ratio_wall'], default=None)
    result = {
        'load_average': os.getloadavg(), 'warm_up': warm, 'tried': tried, 'verlet': verlet,
        'ahead_of_time': kernels_ahead_of_time(),
        'force_us': 1e6 * force_s,
        'by_rho': by_rho, 'verlet_error_m': verlet[0]['error_m'],
        'verlet_wall_s': best_v['wall_s'], 'verlet_cpu_s': verlet_cpu, 'best_rho_inf': best,
    }  # fmt: skip
    if best is not None:
        result.update({k: v for k, v in by_rho[best].items() if k != 'runs'})
        result['alpha'] = by_rho[best]['runs']
    return result


def kernels_ahead_of_time() -> bool:
    """Whether the CLI runs load the beam kernels compiled ahead of time (no numba in the
    process, ``ucm_dynamics.ahead_of_time``) rather than numba's JIT: they find the same
    module as this process (the same ``UCM_AOT_DIR``; empty: the JIT)."""
    from ucm_dynamics import ahead_of_time
    from ucm_dynamics.beam import compiled

    return ahead_of_time.load(compiled.NAME, compiled.sources()) is not None


def force_cost(beam: BeamModel) -> float:
    """One elastic force of the compiled kernel [s]: best of 20 rounds of 50 calls from
    Python (the compiled step loop calls it without the dispatch, a few µs less)."""
    fn, args = BeamSystem.of(beam).compiled_force
    q0 = beam.initial_state()[0]
    fn(q0, *args)
    return min(timeit.repeat(lambda: fn(q0, *args), number=50, repeat=20)) / 50


def floor(run: dict, start_s: float, force_s: float, verlet_s: float) -> dict:
    """What a generalized-alpha CLI run is made of (the goal's 10x): its start-up, the 2 ms
    run of the same call (`start_s`), plus its Newton corrections, one force each
    (`force_s`); the linear algebra, refreshes and recording are not counted. ``ratio_bound``
    = the Verlet run over that sum. An estimate from pieces timed at other moments of a
    shared machine, not a strict bound."""
    found = re.search(r'(\d+) steps, ([\d.]+) Newton corrections/step', run.get('newton', ''))
    if not found:
        return {}
    forces = int(found.group(1)) * float(found.group(2))
    floor_s = start_s + forces * force_s
    return {'forces': forces, 'floor_s': floor_s, 'ratio_bound': verlet_s / floor_s}


def _print_cli(c: dict) -> None:
    print(f'\nCLI goal (whole `scripts/ucm run beam_30_sri --mode embedded` processes, best of '
          f'{CLI_REPEATS}, alternated; caches warmed by a 2 ms run of each first, '
          f'{c["warm_up"][0]["wall_s"]:.1f} / {c["warm_up"][1]["wall_s"]:.1f} s; load '
          f'average at the end {" ".join(f"{x:.2f}" for x in c["load_average"])}; beam kernels '
          f'{"compiled ahead of time" if c["ahead_of_time"] else "from numba JIT"}):')  # fmt: skip
    for rho, runs in c['tried'].items():
        for r in runs:
            error = f'{r["error_m"]:.3e} m' if 'error_m' in r else r.get('failed', '')
            print(f'  generalized-alpha rho_inf = {rho:g}, dt = {r["dt"]:.4g} s: tip error '
                  f'{error}, wall {r["wall_s"]:.1f} s, CPU {r["cpu_s"]:.1f} s')  # fmt: skip
    print(f'  Verlet 2.6e-6 s: {c["verlet_wall_s"]:.1f} s wall, {c["verlet_cpu_s"]:.1f} s CPU, '
          f'tip error {c["verlet_error_m"]:.2e} m')  # fmt: skip
    for rho, b in c['by_rho'].items():
        print(f'  generalized-alpha rho_inf = {rho:g}, {b["dt"]:.4g} s: {b["alpha_wall_s"]:.1f} '
              f's wall, {b["alpha_cpu_s"]:.1f} s CPU, tip error {b["alpha_error_m"]:.3e} m; '
              f'{b["runs"][0].get("newton", "")}; ratio {b["ratio_wall"]:.1f}x wall, '
              f'{b["ratio_cpu"]:.1f}x CPU')  # fmt: skip
        if 'floor_s' in b:
            start = c['warm_up'][1]['wall_s']
            print(f'    = start-up (its 2 ms run) {start:.2f} s + {b["forces"]:.0f} forces x '
                  f'{c["force_us"]:.1f} us = {b["floor_s"] - start:.2f} s + the rest (linear '
                  f'algebra, tangent refreshes, recording) {b["alpha_wall_s"] - b["floor_s"]:.2f}'
                  f' s; start-up and forces alone would be {b["ratio_bound"]:.1f}x')  # fmt: skip
    if c['best_rho_inf'] is not None:
        print(f'  best: rho_inf = {c["best_rho_inf"]:g}: {c["ratio_wall"]:.1f}x wall, '
              f'{c["ratio_cpu"]:.1f}x CPU')  # fmt: skip


def energy_runs(beam: BeamModel, duration: float) -> list[dict]:
    """Energies every 1 ms of generalized-alpha runs over ``duration`` [s]."""
    grads_d, w_d, grads_v, w_v, code, params = beam.kernel_args
    distortional = np.array(params, dtype=float)
    distortional[4] = 0.0
    system = BeamSystem.of(beam)
    q0, v0 = beam.initial_state()
    out = []
    for rho, dt in ENERGY_RUNS:
        wall = time.perf_counter()
        try:
            run = integrate_implicit(
                system, (0.0, duration), q0, v0, dt=dt, rho_inf=rho, record_period=RECORD
            )
        except NewtonError as error:
            out.append({'rho_inf': rho, 'dt': dt, 'failed': str(error)})
            continue
        wall = time.perf_counter() - wall
        T, U_dist, U_vol, V = [], [], [], []
        for q, v in zip(run.q, run.v, strict=True):
            E = beam.nodes(q)
            U = elastic_compiled.elastic_energy_numba(E, *beam.kernel_args)
            Ud = elastic_compiled.elastic_energy_numba(E, grads_d, w_d, grads_v, w_v, code,
                                                    distortional)  # fmt: skip
            T.append(beam.kinetic_energy(v))
            U_dist.append(Ud)
            U_vol.append(U - Ud)
            V.append(beam.gravitational_energy(q))
        T, U_dist, U_vol, V = map(np.array, (T, U_dist, U_vol, V))
        total = T + U_dist + U_vol + V
        out.append({
            'rho_inf': rho, 'dt': dt, 'wall_s': wall, 't': run.t.tolist(),
            'total': total.tolist(), 'kinetic': T.tolist(), 'distortional': U_dist.tolist(),
            'volumetric': U_vol.tolist(), 'gravity': V.tolist(),
            'max_abs_total_change_J': float(np.max(np.abs(total - total[0]))),
            'max_abs_total_change_first_1s_J': float(
                np.max(np.abs(total[run.t <= 1.0] - total[0]))
            ),
            'total_change_at_end_J': float(total[-1] - total[0]),
            'max_kinetic_J': float(T.max()), 'max_distortional_J': float(U_dist.max()),
            'max_volumetric_J': float(U_vol.max()), 'gravity_range_J': float(np.ptp(V)),
            'newton': {'iterations_per_step': run.stats.mean_iterations,
                       'refreshes': run.stats.refreshes},
        })  # fmt: skip
    return out


# --- figures and report ---------------------------------------------------------------------


def plot_work_precision(results: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 5.0))
    styles = {('verlet', None): ('s-', 'Störmer–Verlet'), ('rk4', None): ('^-', 'RK4')}
    for rho in GA_RHOS:
        styles[('generalized_alpha', rho)] = ('o-', f'generalized-α, ρ∞ = {rho:g}')
    for (method, rho), (marker, label) in styles.items():
        points = [r for r in results if r['method'] == method and r.get('rho_inf') == rho
                  and 'error_m' in r]  # fmt: skip
        if not points:
            continue
        points.sort(key=lambda r: r['dt'])
        ax.loglog([r['wall_s'] for r in points], [r['error_m'] for r in points], marker,
                  label=label)  # fmt: skip
        for r in points:
            ax.annotate(f'{r["dt"]:.2g}', (r['wall_s'], r['error_m']), fontsize=7,
                        textcoords='offset points', xytext=(4, 3))  # fmt: skip
    ax.axhline(GOAL, color='grey', lw=0.8, ls='--')
    ax.set_xlabel('wall time of the 0.5 s run [s] (shared 2-core VM)')
    ax.set_ylabel('max tip error vs Verlet at 1.25e-6 s [m]')
    ax.set_title('30-element SRI beam, free fall 0.5 s (labels: dt [s])')
    ax.grid(True, which='both', lw=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_energy(runs: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(7.5, 6.0), sharex=True)
    for run in runs:
        if 'failed' in run:
            continue
        t = np.array(run['t'])
        total = np.array(run['total'])
        tag = f'ρ∞ = {run["rho_inf"]:g}, dt = {run["dt"]:g} s'
        axes[0].plot(t, total - total[0], label=tag)
        axes[1].plot(t, run['distortional'], label=f'U_dist, {tag}')
        axes[1].plot(t, run['volumetric'], ls='--', label=f'U_vol, {tag}')
    axes[0].set_ylabel('E(t) − E(0) [J]')
    axes[0].set_title('generalized-α, 30-element beam: total energy T + U_el + V_grav')
    axes[0].legend(fontsize=8)
    axes[1].set_ylabel('elastic energy [J]')
    axes[1].set_yscale('log')
    axes[1].set_xlabel('t [s]')
    axes[1].legend(fontsize=7, ncol=2)
    for ax in axes:
        ax.grid(True, lw=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def table(results: list[dict], verlet_ref: dict) -> str:
    lines = [
        f'{"method":<18} {"dt [s]":>8} {"rho":>4} {"steps":>7} {"forces":>8} {"it/step":>7} '
        f'{"refr.":>6} {"wall [s]":>9} {"cpu [s]":>8} {"tip error [m]":>13} {"vs Verlet":>9}'
    ]
    for r in results:
        rho = f'{r["rho_inf"]:g}' if 'rho_inf' in r else ''
        if 'failed' in r:
            lines.append(f'{r["method"]:<18} {r["dt"]:>8.2g} {rho:>4}  failed: {r["failed"]}')
            continue
        speed = verlet_ref['wall_s'] / r['wall_s']
        its = f'{r["iterations_per_step"]:.2f}' if 'iterations_per_step' in r else ''
        refr = str(r.get('refreshes', ''))
        lines.append(
            f'{r["method"]:<18} {r["dt"]:>8.2g} {rho:>4} {r["steps"]:>7} '
            f'{r["force_evaluations"]:>8} {its:>7} {refr:>6} {r["wall_s"]:>9.2f} '
            f'{r["cpu_s"]:>8.2f} {r["error_m"]:>13.3e} {speed:>8.1f}x'
        )
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--quick', action='store_true', help='0.05 s horizon, few runs')
    parser.add_argument('--json', action='store_true', help='print the results as JSON')
    parser.add_argument('--no-energy', action='store_true', help='skip the 2 s energy runs')
    parser.add_argument('--no-plot', action='store_true', help='do not write docs/img PNGs')
    parser.add_argument('--json-out', type=Path, default=None, help='also write JSON here')
    parser.add_argument('--energy-only', action='store_true', help='only the 2 s energy runs')
    parser.add_argument('--cli', action='store_true', help='also the goal through the CLI')
    parser.add_argument('--cli-only', action='store_true', help='only the goal through the CLI')
    args = parser.parse_args(argv)
    if args.cli_only:
        cli = cli_goal(model(), reference(DURATION))
        if args.json_out is not None:
            args.json_out.write_text(json.dumps(cli, indent=2))
        _print_cli(cli)
        return 0
    if args.energy_only:
        energy = energy_runs(model(), ENERGY_DURATION)
        if not args.no_plot:
            plot_energy(energy, IMG / 'beam_energy.png')
        _print_energy(energy)
        return 0
    duration = 0.05 if args.quick else DURATION
    beam = model()
    load = os.getloadavg()
    limit_verlet = stability.stable_step(beam, 'verlet')
    limit_rk4 = stability.stable_step(beam, 'rk4')
    ref = reference(duration)
    # compile / load the caches before timing anything
    explicit_run('verlet', 2.6e-6, 50 * 2.6e-6)
    integrate_implicit(BeamSystem.of(beam), (0.0, 2e-3), *beam.initial_state(), dt=1e-4)
    verlet_dts = VERLET_DTS[1:2] if args.quick else VERLET_DTS
    results = [run_explicit(beam, 'verlet', dt, duration, ref) for dt in verlet_dts]
    if not args.quick:
        results += [run_explicit(beam, 'rk4', dt, duration, ref) for dt in RK4_DTS]
    ga_dts = (5e-5, 1e-4) if args.quick else GA_DTS
    sweep = [run_alpha(beam, dt, rho, duration, ref) for rho in GA_RHOS for dt in ga_dts]
    results += sweep
    goal = {}
    for rho in GA_RHOS:
        dt_goal = goal_step(sweep, rho)
        if dt_goal is not None and not args.quick:
            dt_run = float(f'{dt_goal * 0.98:.2g}')  # just inside the interpolated crossing
            run = run_alpha(beam, dt_run, rho, duration, ref)
            run['goal_run'] = True
            results.append(run)
            goal[rho] = {'interpolated_dt': dt_goal, 'run': run}
    verlet_ref = next(r for r in results if r['method'] == 'verlet' and r['dt'] == 2.6e-6)
    verlet_limit = next((r for r in results if r['method'] == 'verlet' and r['dt'] == 2.7e-6),
                        verlet_ref)  # fmt: skip
    pieces = piece_times(beam)
    fair = {}
    if not args.quick:
        for rho, g in goal.items():
            fair[rho] = fair_timing(beam, g['run']['dt'], rho, duration)
    energy = [] if (args.no_energy or args.quick) else energy_runs(beam, ENERGY_DURATION)
    cli = cli_goal(beam, ref) if args.cli and not args.quick else None
    if not args.no_plot and not args.quick:
        IMG.mkdir(parents=True, exist_ok=True)
        plot_work_precision(results, IMG / 'beam_work_precision.png')
        if energy:
            plot_energy(energy, IMG / 'beam_energy.png')
    payload = {
        'load_average': load, 'duration_s': duration, 'n_elements': N_ELEMENTS,
        'stability_limits_s': {'verlet': limit_verlet, 'rk4': limit_rk4},
        'reference': {'dt': REFERENCE_DT, 'wall_s': float(ref['wall']),
                      'cpu_s': float(ref['cpu']), 'steps': int(ref['steps'])},
        'runs': results, 'goal': goal, 'fair_timing': fair, 'pieces_us': pieces,
        'energy': [{k: v for k, v in e.items() if not isinstance(v, list)} for e in energy],
        'cli': cli,
    }  # fmt: skip
    if args.json_out is not None:
        args.json_out.write_text(json.dumps(payload, indent=2))
    if args.json:
        print(json.dumps(payload, indent=2))
        return 0
    print(f'ucm beam work-precision: {N_ELEMENTS} elements, SRI, free fall {duration:g} s; '
          f'load average at start {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}')  # fmt: skip
    print(f'stability limits: Verlet {limit_verlet:.4g} s, RK4 {limit_rk4:.4g} s; reference '
          f'Verlet {REFERENCE_DT:g} s ({int(ref["steps"])} steps, {float(ref["wall"]):.0f} s '
          f'wall when cached)')  # fmt: skip
    print('"vs Verlet" = wall time of Verlet at 2.6e-6 s / wall time of the run\n')
    print(table(results, verlet_ref))
    for rho, g in goal.items():
        r = g['run']
        if 'error_m' in r:
            print(f'\ngoal (tip error <= {GOAL:g} m), rho_inf = {rho:g}: interpolated dt = '
                  f'{g["interpolated_dt"]:.3g} s; run at {r["dt"]:g} s: error {r["error_m"]:.3e} '
                  f'm, wall {r["wall_s"]:.2f} s = {verlet_ref["wall_s"] / r["wall_s"]:.1f}x less '
                  f'than Verlet at 2.6e-6 s ({verlet_limit["wall_s"] / r["wall_s"]:.1f}x vs '
                  f'2.7e-6 s); CPU {verlet_ref["cpu_s"] / r["cpu_s"]:.1f}x')  # fmt: skip
    for rho, f in fair.items():
        print(f'interleaved (best of {FAIR_REPEATS}), rho_inf = {rho:g}, dt = {f["dt"]:g} s: '
              f'generalized-alpha {f["ga_wall_s"]:.2f} s wall / {f["ga_cpu_s"]:.2f} s CPU; '
              f'Verlet 2.6e-6 s scaled from {FAIR_WINDOW:g} s windows {f["verlet_wall_s"]:.1f} '
              f's / {f["verlet_cpu_s"]:.1f} s -> {f["ratio_wall"]:.1f}x wall, '
              f'{f["ratio_cpu"]:.1f}x CPU')  # fmt: skip
    print('\npieces (best-of CPU us): ' + ', '.join(f'{k} {v:.1f}' for k, v in pieces.items()))
    if cli is not None:
        _print_cli(cli)
    _print_energy(energy)
    return 0


def _print_energy(energy: list[dict]) -> None:
    for e in energy:
        if 'failed' in e:
            print(f'energy rho_inf = {e["rho_inf"]:g}, dt = {e["dt"]:g} s: failed: {e["failed"]}')
            continue
        print(f'energy over {ENERGY_DURATION:g} s, rho_inf = {e["rho_inf"]:g}, dt = '
              f'{e["dt"]:g} s: max |E - E0| = {e["max_abs_total_change_J"]:.3e} J, at the end '
              f'{e["total_change_at_end_J"]:+.3e} J; max T {e["max_kinetic_J"]:.4f} J, max '
              f'U_dist {e["max_distortional_J"]:.4f} J, max U_vol {e["max_volumetric_J"]:.3e} '
              f'J, V range {e["gravity_range_J"]:.4f} J; max |E - E0| over t <= 1 s '
              f'{e["max_abs_total_change_first_1s_J"]:.3e} J')  # fmt: skip


if __name__ == '__main__':
    sys.exit(main())

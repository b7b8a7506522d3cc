"""Benchmark of the hyperelastic ANCF beam: compiled vs plain numpy, in the same run.

Usage: ``scripts/bench beam [--quick] [--json] [--elements 8 30 90] [--parallel]
[--no-control]``.

What it measures (issue 4, spec §15):

1. Verlet steps per second of the real model (``BeamModel``, classical element, selective
   reduced integration, fully clamped, Neo-Hookean): each step is one elastic force
   evaluation plus the reduced-coordinate solve with the factorised constant mass matrix,
   driven by ``ucm_dynamics.integrators.integrate``. The compiled kernel the beam runs
   (``'numba'``) and the numpy oracle of the tests (``'numpy'``, tests/oracles/beam_elastic.py,
   swapped in as the model's kernel) are measured alternately, best of several repeats, and
   their ratio printed.
2. The time of one force evaluation alone, the floating-point operations it executes
   (counted analytically per quadrature point, see `flops_per_point`) and the resulting
   GFLOP/s as a fraction of the machine's peak (theoretical, from /proc/cpuinfo, and a
   measured single-thread numpy matmul in a subprocess).
3. The thesis anchor: 0.5 s of the 8-element beam with Verlet at Δt = 3.3e-6 s
   (151 516 steps) with the compiled backend, next to the MATLAB 3 h 10 min (11 400 s): the
   built-in scenario ``beam_8_verlet`` run in process as ``ucm run --mode embedded`` runs it
   (`simulate_scenario`), its one record interval the whole run.
4. The tracking control of ch. 6 (`ucm_dynamics.beam.control`, 30 elements, compiled): the
   cost of one law evaluation ``u = law(t, q, v)`` (one elastic force plus O(m n_f) with the
   precomputed M_f^-1 A_f^T and Gram pseudo-inverse) as a ratio to the elastic force alone,
   and a controlled Verlet step (fused ``law.closed_loop_accel``: one force per step; and
   the generic ``model.accel(t, q, v, law(t, q, v))``: two) as a ratio to the free step,
   for Ex. 1 (12 fixed rows) and Ex. 3 (the stabilised circle), measured alternately.

The machine is shared: the table reports wall-clock rates (what a user sees) and CPU-time
rates (less sensitive to other jobs), and the load average when the run started.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
from pathlib import Path
import platform
import subprocess
import sys
import time

import numpy as np

from ucm_dynamics import scenarios
from ucm_dynamics.beam import BeamModel, elastic_compiled
from ucm_dynamics.integrators import integrate
from ucm_dynamics.simulate import simulate_scenario

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'tests'))
from oracles import beam_elastic  # the numpy oracle lives with the tests

THESIS_SECONDS = 3 * 3600 + 10 * 60  # MATLAB, 8 elements, Verlet, 0.5 s (spec §13)
THESIS_DT = 3.3e-6
THESIS_DURATION = 0.5
# Stable Verlet steps (spec §15 limits 3.39e-6, 2.74e-6, 1.17e-6 s for 8, 30, 90 elements).
STABLE_DT = {8: 3.3e-6, 30: 2.6e-6, 60: 1.6e-6, 90: 1.1e-6}
ISSUE_NUMPY_TARGETS = {8: 8.7e3, 30: 5.3e3}  # steps/s of a careful numpy code (issue 4)


# --- floating-point operation count ---------------------------------------------------


def flops_per_point(nnz: int, kind: str, material: str) -> int:
    """Floating-point operations the compiled kernel executes at one element point.

    Counted from ``elastic_numba`` (a multiply-add is 2, a division 1):

    - F assembly: F_:,j += ∇s_a,j e_a for each nonzero ∇s_a,j: 3 multiply-adds → 6 nnz;
    - cofactor (9 × 3), J (5), I1 (17): 49;
    - J^{−1/3} (distortional points only): Horner 6 + three Newton steps 6 each: 24;
    - stress and energy: Neo-Hookean/Yeoh 61 (coefficients 34, w P = a_F F + a_cof cof F
      27), Mooney–Rivlin 170 (C, tr C², I2, coefficients, and F C in each of the 9 terms),
      volumetric 17;
    - contraction Q_a += Σ_j (w P)_:,j ∇s_a,j: again 6 nnz.
    """
    stress = {'dist': {'mooney_rivlin': 170}.get(material, 61), 'vol': 17}[kind]
    root = 24 if kind == 'dist' else 0
    return 6 * nnz + 49 + root + stress + 6 * nnz


def flops_per_force(model: BeamModel) -> tuple[int, int]:
    """(executed, dense-equivalent) operations of one force evaluation of ``model``.

    Dense-equivalent counts every ∇s_a,j entry, zero or not (2 · 9 · 2P per assembly and
    per contraction), as a kernel that ignores the sparsity of the shape functions would.
    """
    material = model.params.material.model
    n_el = model.params.n_elements
    two_p = model.grads_dist.shape[1]
    executed = dense = 0
    for grads, kind in ((model.grads_dist, 'dist'), (model.grads_vol, 'vol')):
        for G in grads:
            nnz = int(np.count_nonzero(G))
            executed += flops_per_point(nnz, kind, material)
            dense += flops_per_point(3 * two_p, kind, material)
    scatter = 3 * two_p  # one add per entry of the element force
    return n_el * (executed + scatter), n_el * (dense + scatter)


def flops_per_step(model: BeamModel) -> int:
    """Operations of one Verlet step: one force, the mass solve and the vector updates.

    Solve (``boundary.MassSolver``, full clamp: m_f ⊗ I₃ with r = n_f/3 scalar rows): a
    dense inverse times 3 columns, 2 r² · 3, for r <= its dense limit, else the two banded
    triangular solves, 2 · 2 r (b + 1) · 3 for half-bandwidth b. Verlet and the right-hand
    side (q + dt v + dt²/2 a, v + dt/2 (a + a_new), Q_ext − Q_el): about 8 n_f.
    """
    solver = model.mass_solver
    rows = solver.matrix.shape[0]
    columns = 3 if solver.kronecker else 1
    if solver.inverse is not None:
        solve = 2 * rows * rows * columns
    else:
        solve = 2 * 2 * rows * solver.factor.shape[0] * columns
    return flops_per_force(model)[0] + solve + 8 * model.n_free


# --- machine peak ------------------------------------------------------------------------


def theoretical_peak() -> dict:
    """Double-precision peak of one core from /proc/cpuinfo flags and clock.

    Assumes two FMA units per core (Xeon Sapphire Rapids and most server cores since
    Skylake-SP): flops/cycle = 2 units × 2 (FMA) × vector width in doubles.
    """
    info = Path('/proc/cpuinfo').read_text() if Path('/proc/cpuinfo').exists() else ''
    flags = set()
    mhz = None
    model_name = platform.processor() or 'unknown'
    for line in info.splitlines():
        key, _, value = line.partition(':')
        key = key.strip()
        if key == 'flags' and not flags:
            flags = set(value.split())
        elif key == 'cpu MHz' and mhz is None:
            mhz = float(value)
        elif key == 'model name':
            model_name = value.strip()
    width = 8 if 'avx512f' in flags else 4 if 'avx2' in flags else 2
    fma = 2 if 'fma' in flags else 1
    per_cycle = 2 * fma * width
    ghz = (mhz or 0.0) / 1e3
    return {
        'cpu': model_name,
        'cores': os.cpu_count(),
        'ghz': ghz,
        'simd_doubles': width,
        'flops_per_cycle_per_core': per_cycle,
        'peak_gflops_per_core': per_cycle * ghz,
        # What LLVM emits here: 256-bit vectors (it prefers them on AVX-512 parts).
        'peak_gflops_per_core_avx2': 2 * fma * min(width, 4) * ghz,
    }


_MATMUL_SNIPPET = """
import time, numpy as np
n = {n}
a = np.random.default_rng(0).standard_normal((n, n)); b = a.copy(); a @ b
best = 1e9
for _ in range({repeats}):
    t = time.perf_counter(); a @ b; best = min(best, time.perf_counter() - t)
print(2 * n**3 / best / 1e9)
"""


def measured_matmul_gflops(quick: bool) -> float | None:
    """Single-thread numpy (OpenBLAS) dgemm GFLOP/s, measured in a subprocess."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS='1', OMP_NUM_THREADS='1', MKL_NUM_THREADS='1')
    code = _MATMUL_SNIPPET.format(n=600 if quick else 1200, repeats=3 if quick else 5)
    try:
        out = subprocess.run(
            [sys.executable, '-c', code], env=env, capture_output=True, text=True, timeout=120
        )
        return float(out.stdout.strip())
    except (subprocess.SubprocessError, ValueError):
        return None


# --- timings -------------------------------------------------------------------------


def _model(n_elements: int, backend: str) -> BeamModel:
    """The beam with the compiled kernel (``'numba'``) or the numpy oracle's force."""
    model = BeamModel.from_params(
        element='classical', n_elements=n_elements, integration='sri', clamp='full'
    )
    if backend == 'numpy':
        return dataclasses.replace(model, kernel=beam_elastic.elastic_force)
    return model


def _verlet_run(model: BeamModel, steps: int, dt: float, q0, v0) -> tuple[float, float]:
    """(wall, cpu) seconds of ``steps`` Verlet steps through the shared integrator."""

    def accel(t, q, v):
        return model.accel(t, q, v)

    wall, cpu = time.perf_counter(), time.process_time()
    trajectory = integrate(accel, (0.0, steps * dt), q0, v0, method='verlet', dt=dt)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    if trajectory.nsteps != steps or not np.all(np.isfinite(trajectory.q[-1])):
        raise RuntimeError(f'bench run went wrong: {trajectory.nsteps} steps, finite end state?')
    return wall, cpu


def _force_time(model: BeamModel, E: np.ndarray, calls: int, repeats: int) -> tuple[float, float]:
    """(wall, cpu) seconds per elastic force evaluation (kernel call alone), best block."""
    args = model.kernel_args
    model.kernel(E, *args)
    best_wall = best_cpu = np.inf
    for _ in range(repeats):
        wall, cpu = time.perf_counter(), time.process_time()
        for _ in range(calls):
            model.kernel(E, *args)
        best_wall = min(best_wall, (time.perf_counter() - wall) / calls)
        best_cpu = min(best_cpu, (time.process_time() - cpu) / calls)
    return best_wall, best_cpu


def _parallel_force_time(model: BeamModel, E: np.ndarray, calls: int) -> tuple[float, float]:
    args = model.kernel_args
    elastic_compiled.elastic_force_numba(E, *args, parallel=True)
    wall, cpu = time.perf_counter(), time.process_time()
    for _ in range(calls):
        elastic_compiled.elastic_force_numba(E, *args, parallel=True)
    return (time.perf_counter() - wall) / calls, (time.process_time() - cpu) / calls


def bench_size(n_elements: int, steps: int, repeats: int, parallel: bool) -> dict:
    """Steps/s of both backends and the force-evaluation breakdown for one beam size."""
    dt = STABLE_DT.get(n_elements, 1.0e-6)
    models = {backend: _model(n_elements, backend) for backend in ('numpy', 'numba')}
    q0, v0 = models['numpy'].initial_state()
    # Warm-up (compilation or cache load) and a realistic, already bent state for timing.
    warm = integrate(
        lambda t, q, v: models['numba'].accel(t, q, v),
        (0.0, 2000 * dt),
        q0,
        v0,
        method='verlet',
        dt=dt,
    )
    q_bent, v_bent = warm.q[-1], warm.v[-1]
    _verlet_run(models['numpy'], 10, dt, q_bent, v_bent)
    best = {b: [np.inf, np.inf] for b in models}
    for _ in range(repeats):
        for backend, model in models.items():  # alternate, so load changes hit both
            wall, cpu = _verlet_run(model, steps, dt, q_bent, v_bent)
            best[backend] = [min(best[backend][0], wall), min(best[backend][1], cpu)]
    E = models['numba'].nodes(q_bent)
    calls = max(50, steps // 3)
    force = {
        backend: _force_time(model, E, calls if backend == 'numba' else calls // 4, repeats)
        for backend, model in models.items()
    }
    executed, dense = flops_per_force(models['numba'])
    result = {
        'n_elements': n_elements,
        'n_free': models['numba'].n_free,
        'dt': dt,
        'steps': steps,
        'steps_per_s': {b: steps / best[b][0] for b in models},
        'steps_per_s_cpu': {b: steps / best[b][1] for b in models},
        'force_us': {b: 1e6 * force[b][0] for b in models},
        'force_us_cpu': {b: 1e6 * force[b][1] for b in models},
        'flops_per_force': executed,
        'flops_per_force_dense': dense,
    }
    result['ratio'] = result['steps_per_s']['numba'] / result['steps_per_s']['numpy']
    result['ratio_cpu'] = result['steps_per_s_cpu']['numba'] / result['steps_per_s_cpu']['numpy']
    result['kernel_gflops_cpu'] = executed / (force['numba'][1] * 1e9)
    result['flops_per_step'] = flops_per_step(models['numba'])
    result['step_gflops_cpu'] = result['flops_per_step'] * result['steps_per_s_cpu']['numba'] / 1e9
    if parallel:
        wall, cpu = _parallel_force_time(models['numba'], E, calls)
        result['parallel_force_us'] = 1e6 * wall
        result['parallel_force_us_cpu'] = 1e6 * cpu
    return result


def _thesis_scenario(duration: float) -> scenarios.Scenario:
    """``beam_8_verlet`` (8 elements, SRI, Verlet 3.3e-6 s, numba) over ``duration`` [s],
    recorded at its start and end only (no record instant shortens a step)."""
    sc = scenarios.load('beam_8_verlet', {'run.duration': duration, 'run.record_period': duration})
    if sc.integrator.dt != THESIS_DT or sc.model.params.backend != 'numba':
        raise RuntimeError('beam_8_verlet is no longer the thesis run (Verlet 3.3e-6 s, numba)')
    return sc


def thesis_run(quick: bool) -> dict:
    """The 0.5 s, 8-element Verlet run (Δt = 3.3e-6 s) with the compiled backend."""
    duration = 0.05 if quick else THESIS_DURATION
    simulate_scenario(_thesis_scenario(20 * THESIS_DT))  # compile / load cache
    sc = _thesis_scenario(duration)
    last = {}

    def keep(t, q, v, u):
        last['q'] = q

    wall, cpu = time.perf_counter(), time.process_time()
    stats = simulate_scenario(sc, recorder=keep)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    tip_z = last['q'][sc.model.free_index(8, '1', 2)]
    scale = THESIS_DURATION / duration
    return {
        'duration': duration,
        'steps': stats.nfev - 1,  # Verlet: one force per step after the first
        'wall_s': wall,
        'cpu_s': cpu,
        'wall_s_for_0.5s': wall * scale,
        'extrapolated': quick,
        'tip_z_end': float(tip_z),
        'thesis_s': THESIS_SECONDS,
        'speedup_vs_thesis': THESIS_SECONDS / (wall * scale),
    }


def _best_call(function, calls: int, repeats: int) -> float:
    """Best-of-`repeats` CPU seconds per call of ``function()``."""
    best = np.inf
    for _ in range(repeats):
        cpu = time.process_time()
        for _ in range(calls):
            function()
        best = min(best, (time.process_time() - cpu) / calls)
    return best


def _control_case(name: str, method: str, calls: int, repeats: int, steps: int) -> dict:
    """One example: best CPU per call of the force, the law and the accelerations, and of a
    Verlet step free and controlled, at a state 2000 steps into the controlled run."""
    from ucm_dynamics.beam.control_scenario import load_example

    example = load_example(name)
    model, law = example.model, example.law
    warm = integrate(
        law.closed_loop_accel, (0.0, 2000 * 2.5e-6), example.q0, example.v0, method=method,
        dt=2.5e-6,
    )  # fmt: skip
    q, v, t = warm.q[-1], warm.v[-1], float(warm.t[-1])
    functions = {
        'force': lambda: model.elastic_force(q),
        'law': lambda: law(t, q, v),
        'free': lambda: model.accel(t, q, v),
        'fused': lambda: law.closed_loop_accel(t, q, v),
        'generic': lambda: model.accel(t, q, v, law(t, q, v)),
    }
    best = dict.fromkeys(functions, np.inf)
    for _ in range(repeats):  # alternate, so load changes hit all of them
        for key, function in functions.items():
            best[key] = min(best[key], _best_call(function, calls, 1))
    accels = {'free': lambda t, q, v: model.accel(t, q, v), 'fused': law.closed_loop_accel}
    step = dict.fromkeys(accels, np.inf)
    for _ in range(max(2, repeats // 2)):
        for key, accel in accels.items():
            start = time.process_time()
            integrate(accel, (0.0, steps * 2.5e-6), q, v, method='verlet', dt=2.5e-6)
            step[key] = min(step[key], (time.process_time() - start) / steps)
    return {
        'rows': law.m,
        'us': {key: 1e6 * value for key, value in best.items()},
        'law_over_force': best['law'] / best['force'],
        'fused_over_free': best['fused'] / best['free'],
        'generic_over_free': best['generic'] / best['free'],
        'verlet_step_us': {key: 1e6 * value for key, value in step.items()},
        'controlled_step_over_free_step': step['fused'] / step['free'],
    }


def bench_control(quick: bool) -> dict:
    """Law and controlled-step costs against the elastic force and the free step (CPU)."""
    from ucm_dynamics.beam.control_scenario import EXAMPLES

    calls, repeats, steps = (100, 3, 200) if quick else (600, 7, 1000)
    out = {'n_elements': 30, 'calls': calls, 'repeats': repeats}
    out['ex1'] = _control_case(EXAMPLES[0], 'verlet', calls, repeats, steps)
    out['ex3'] = _control_case(EXAMPLES[2], 'rk4', calls, repeats, steps)
    return out


def _control_lines(control: dict) -> list[str]:
    lines = [
        '',
        f'tracking control (ch. 6), {control["n_elements"]} elements, compiled, CPU time, best '
        'of alternating repeats:',
    ]
    for label in ('ex1', 'ex3'):
        r = control[label]
        us = r['us']
        lines.append(
            f'  {label} ({r["rows"]} rows): law {us["law"]:.1f} us = {r["law_over_force"]:.2f} x '
            f'the elastic force ({us["force"]:.1f} us); accel free {us["free"]:.1f} us, '
            f'controlled fused {us["fused"]:.1f} us ({r["fused_over_free"]:.2f} x), generic '
            f'{us["generic"]:.1f} us ({r["generic_over_free"]:.2f} x)'
        )
        step = r['verlet_step_us']
        lines.append(
            f'      Verlet step: free {step["free"]:.1f} us, controlled (fused) '
            f'{step["fused"]:.1f} us = {r["controlled_step_over_free_step"]:.2f} x'
        )
    return lines


# --- report -------------------------------------------------------------------------------


def _table(
    results: list[dict],
    run: dict | None,
    peak: dict,
    matmul: float | None,
    load,
    control: dict | None = None,
):
    lines = [
        'ucm beam benchmark: classical ANCF, SRI (5x3x3 + 5x1x1), fully clamped, Neo-Hookean,',
        'Störmer–Verlet via ucm_dynamics.integrators (1 force + 1 mass solve per step).',
        f'load average at start: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} '
        f'on {peak["cores"]} cores (shared machine: wall rates vary; CPU-time rates in [])',
        '',
        f'{"elements":>8} {"n_f":>5} {"numpy steps/s":>20} {"numba steps/s":>20} '
        f'{"ratio":>12} {"force numpy":>12} {"force numba":>12}',
    ]
    for r in results:
        sp, sc = r['steps_per_s'], r['steps_per_s_cpu']
        lines.append(
            f'{r["n_elements"]:>8} {r["n_free"]:>5} '
            f'{sp["numpy"]:>9.0f} [{sc["numpy"]:>8.0f}] {sp["numba"]:>9.0f} [{sc["numba"]:>8.0f}] '
            f'{r["ratio"]:>5.1f}x [{r["ratio_cpu"]:>4.1f}x] '
            f'{r["force_us"]["numpy"]:>9.1f} us {r["force_us"]["numba"]:>9.1f} us'
        )
    targets = ', '.join(f'{n} el {v / 1e3:.1f}k' for n, v in ISSUE_NUMPY_TARGETS.items())
    lines.append(f'(issue 4: careful plain numpy ~ {targets} steps/s; aim 30 el >= 15k)')
    if any('parallel_force_us' in r for r in results):
        lines.append('')
        lines.append('parallel=True kernel (prange over element blocks, same bits):')
        for r in results:
            lines.append(
                f'  {r["n_elements"]:>3} el: {r["parallel_force_us"]:.1f} us wall '
                f'[{r["parallel_force_us_cpu"]:.1f} us CPU, all threads] vs serial '
                f'{r["force_us"]["numba"]:.1f} us'
            )
    lines += ['', 'where a compiled step goes (CPU time): force kernel + the rest (Python glue,']
    lines.append('  reduced-coordinate solve, Verlet updates):')
    for r in results:
        step = 1e6 / r['steps_per_s_cpu']['numba']
        force = r['force_us_cpu']['numba']
        lines.append(
            f'  {r["n_elements"]:>3} el: step {step:.1f} us = force {force:.1f} us + rest '
            f'{step - force:.1f} us'
        )
    lines += [
        '',
        'floating-point work of one force evaluation (compiled kernel, counted per point for',
        'the real elements; the padded lanes of the last element block are not counted):',
    ]
    for r in results:
        lines.append(
            f'  {r["n_elements"]:>3} el: {r["flops_per_force"] / 1e3:.0f} kflop executed '
            f'({r["flops_per_force_dense"] / 1e3:.0f} kflop dense-equivalent), '
            f'{r["flops_per_force"] / r["n_elements"] / 1e3:.1f} kflop/element; '
            f'{r["kernel_gflops_cpu"]:.1f} GFLOP/s = '
            f'{100 * r["kernel_gflops_cpu"] / peak["peak_gflops_per_core"]:.0f}% of the '
            f'AVX-512 core peak, '
            f'{100 * r["kernel_gflops_cpu"] / peak["peak_gflops_per_core_avx2"]:.0f}% of AVX2'
        )
    lines.append('whole Verlet step (force + mass solve + updates), compiled backend:')
    for r in results:
        lines.append(
            f'  {r["n_elements"]:>3} el: {r["flops_per_step"] / 1e3:.0f} kflop/step, '
            f'{r["step_gflops_cpu"]:.1f} GFLOP/s = '
            f'{100 * r["step_gflops_cpu"] / peak["peak_gflops_per_core"]:.0f}% of the AVX-512 '
            f'core peak'
        )
    lines.append(
        f'  peak (theoretical, /proc/cpuinfo: {peak["cpu"]}, {peak["ghz"]:.2f} GHz, '
        f'{peak["simd_doubles"]} doubles/vector, 2 FMA units assumed): '
        f'{peak["peak_gflops_per_core"]:.1f} GFLOP/s per core '
        f'({peak["peak_gflops_per_core_avx2"]:.1f} with the 256-bit vectors LLVM emits)'
    )
    if matmul is not None:
        lines.append(f'  measured: single-thread numpy dgemm {matmul:.1f} GFLOP/s')
    if run is not None:
        how = 'extrapolated from a 0.05 s run' if run['extrapolated'] else 'measured'
        lines += [
            '',
            f'thesis anchor: 8 elements, 0.5 s, Verlet dt = {THESIS_DT:g} s '
            f'({run["steps"] if not run["extrapolated"] else 151516} steps):',
            f'  numba: {run["wall_s_for_0.5s"]:.1f} s wall ({how}; CPU '
            f'{run["cpu_s"] * THESIS_DURATION / run["duration"]:.1f} s); MATLAB (thesis): '
            f'{run["thesis_s"]} s = 3 h 10 min -> {run["speedup_vs_thesis"]:.0f}x faster; '
            f'tip z at end {run["tip_z_end"]:.4f} m',
        ]
        eight = next((r for r in results if r['n_elements'] == 8), None)
        if eight is not None:
            steps = round(THESIS_DURATION / THESIS_DT)
            lines.append(
                f'  numpy (estimated from its 8-element steps/s above): '
                f'{steps / eight["steps_per_s"]["numpy"]:.0f} s wall, '
                f'{steps / eight["steps_per_s_cpu"]["numpy"]:.0f} s CPU'
            )
    if control is not None:
        lines += _control_lines(control)
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--quick', action='store_true', help='short smoke run (a few s)')
    parser.add_argument('--json', action='store_true', help='print the results as JSON')
    parser.add_argument(
        '--elements', type=int, nargs='+', default=None, help='beam sizes (default 8 30 90)'
    )
    parser.add_argument(
        '--parallel', action='store_true', help='also time the parallel=True kernel'
    )
    parser.add_argument('--no-thesis-run', action='store_true', help='skip the 0.5 s run')
    parser.add_argument(
        '--no-control', action='store_true', help='skip the tracking-control ratios'
    )
    args = parser.parse_args(argv)
    sizes = args.elements or ([8, 30] if args.quick else [8, 30, 90])
    if any(n < 1 or n > 1000 for n in sizes):
        parser.error('`--elements` must be integers in 1..1000')
    # Many short repeats, best of them: on the shared machine the minimum is the estimate of
    # the uncontended speed least disturbed by other jobs.
    steps, repeats = (300, 2) if args.quick else (1500, 9)
    load = os.getloadavg()
    results = [bench_size(n, steps, repeats, args.parallel) for n in sizes]
    run = None if args.no_thesis_run else thesis_run(args.quick)
    peak = theoretical_peak()
    matmul = measured_matmul_gflops(args.quick)
    control = None if args.no_control else bench_control(args.quick)
    if args.json:
        payload = {
            'load_average': load,
            'sizes': results,
            'thesis_run': run,
            'peak': peak,
            'matmul_gflops_single_thread': matmul,
            'numba_block': elastic_compiled.BLOCK,
            'control': control,
        }
        print(json.dumps(payload, indent=2))
    else:
        print(_table(results, run, peak, matmul, load, control))
    return 0


if __name__ == '__main__':
    sys.exit(main())

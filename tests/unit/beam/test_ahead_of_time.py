"""The beam kernels compiled ahead of time (`ucm_dynamics.ahead_of_time`, `beam.compiled`).

The module claims numba's JIT bits without numba in the process. Checked: each entry point
against its JIT dispatcher on a deformed state (the same bits), the generalized-alpha loop
over steps with refreshes (the same state, statistics and cache), whole CLI runs with and
without the module (the same recording; only the run without it imports numba or scipy),
and that a module built from other sources is never loaded.

The module is the one ``scripts/setup`` built for this checkout; if there is none (pytest
run without the scripts), the fixture builds it (~20-80 s).
"""

from __future__ import annotations

import os
from pathlib import Path
import shutil
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from ucm_dynamics import ahead_of_time
from ucm_dynamics import generalized_alpha as ga
from ucm_dynamics.beam import BeamModel, build_kernels, compiled, elastic_numba, implicit_numba
from ucm_dynamics.beam.elastic_compiled import BLOCK
from ucm_dynamics.beam.implicit import BeamSystem

GA_SETS = ['--set', 'integrator.method=generalized_alpha', '--set', 'integrator.dt=5e-05']


@pytest.fixture(scope='module')
def aot(tmp_path_factory):
    """The ahead-of-time module of the sources as they are (built here if missing; with
    no ``UCM_AOT_DIR``, in a folder of this module's tests)."""
    with pytest.MonkeyPatch.context() as patch:
        folder = ahead_of_time.directory()
        if folder is None:
            folder = tmp_path_factory.mktemp('aot')
            patch.setenv(ahead_of_time.DIRECTORY_VARIABLE, str(folder))
        module = ahead_of_time.load(compiled.NAME, compiled.sources())
        if module is None:
            ahead_of_time.build(
                compiled.NAME, build_kernels.representative_calls(), compiled.sources(), folder
            )
            module = ahead_of_time.load(compiled.NAME, compiled.sources())
        assert module is not None
        yield module


def _deformed(beam: BeamModel) -> np.ndarray:
    rng = np.random.default_rng(7)
    return beam.initial_state()[0] + 1e-3 * rng.standard_normal(beam.n_free)


def test_each_entry_point_gives_the_jit_bits(aot):
    beam = BeamModel.from_params(n_elements=9, integration='sri', backend='numba')
    f = _deformed(beam)
    k = BeamSystem.of(beam).kernels
    reduced = (f, k.free, k.fixed, k.fixed_values, k.n_nodes, k.P, *k.args, BLOCK)
    np.testing.assert_array_equal(
        aot._reduced_force(*reduced), elastic_numba._reduced_force(*reduced)
    )
    E = beam.nodes(f)
    serial = (E, *k.args, BLOCK)
    np.testing.assert_array_equal(aot._force_serial(*serial), elastic_numba._force_serial(*serial))
    assert aot._energy_serial(*serial) == elastic_numba._energy_serial(*serial)
    assert set(compiled.ENTRY_POINTS) <= set(dir(aot))


def test_the_step_loop_gives_the_jit_state_statistics_and_cache(aot):
    """300 steps of 5e-4 s from rest (refreshes at the step start and within steps)."""
    system = BeamSystem.of(BeamModel.from_params(n_elements=6, backend='numba'))
    results = []
    for loop in (aot.advance_steps, implicit_numba.advance_steps):
        stepper = ga.GeneralizedAlpha(system, rho_inf=0.7)
        stepper._system_steps = (loop, stepper._system_steps[1])
        state = stepper.advance(stepper.start(0.0, *system.model.initial_state()), 5e-4, 300)
        results.append((state, stepper.stats, stepper.cache))
    (a, stats_a, cache_a), (b, stats_b, cache_b) = results
    for name in ('q', 'v', 'a', 'qdd'):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert a.t == b.t
    assert stats_a == stats_b
    assert stats_a.refreshes > 1 and stats_a.forced_refreshes > 0 and stats_a.steps == 300
    np.testing.assert_array_equal(cache_a.factor, cache_b.factor)
    np.testing.assert_array_equal(cache_a.stiffness, cache_b.stiffness)


def test_the_step_loop_releases_the_gil(aot):
    """As the JIT's ``nogil=True`` kernels: a thread keeps running while the module's loop
    integrates (an embedded run writes its last block meanwhile). The thread stamps the
    time every millisecond; with the GIL held it could not run at all during the call."""
    system = BeamSystem.of(BeamModel.from_params(n_elements=30, backend='numba'))
    stepper = ga.GeneralizedAlpha(system, rho_inf=0.7)
    stepper._system_steps = (aot.advance_steps, stepper._system_steps[1])
    state = stepper.start(0.0, *system.model.initial_state())
    stamps, done = [], threading.Event()

    def stamp():
        while not done.is_set():
            stamps.append(time.perf_counter())
            time.sleep(1e-3)

    worker = threading.Thread(target=stamp)
    worker.start()
    try:
        begin = time.perf_counter()
        stepper.advance(state, 1e-3 / 18, 900)
        end = time.perf_counter()
    finally:
        done.set()
        worker.join()
    assert end - begin > 0.05  # long enough to tell
    inside = [s for s in stamps if begin + 0.01 < s < end - 0.01]
    assert len(inside) >= 5, (end - begin, len(inside))


def _run(tmp_path: Path, name: str, extra: list[str], aot_dir: str) -> tuple[np.ndarray, str]:
    """A 5 ms run through the CLI in a fresh interpreter: its recorded q and what it
    loaded of numba and scipy."""
    out = tmp_path / f'{name}.mcap'
    code = (
        'import sys\n'
        'from ucm_bringup import cli\n'
        f"sys.argv = ['ucm', 'run', 'beam_30_sri', '--mode', 'embedded', '--out', {str(out)!r},"
        f" '--set', 'run.duration=0.005', *{extra!r}]\n"
        'try:\n'
        '    cli.main()\n'
        'except SystemExit as exc:\n'
        '    assert not exc.code, exc.code\n'
        "print('loaded:', sorted(m for m in sys.modules if m in ('numba', 'scipy')))\n"
    )
    env = dict(os.environ, **{ahead_of_time.DIRECTORY_VARIABLE: aot_dir})
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=600, env=env, check=True)  # fmt: skip
    from ucm_bringup.analysis import load_recording

    return load_recording(out).q, done.stdout


@pytest.mark.parametrize('method', ['verlet', 'generalized_alpha'])
def test_a_cli_run_without_numba_records_what_the_jit_records(aot, tmp_path, method):
    extra = GA_SETS if method == 'generalized_alpha' else []
    q_aot, loaded_aot = _run(tmp_path, 'aot', extra, str(ahead_of_time.directory()))
    q_jit, loaded_jit = _run(tmp_path, 'jit', extra, '')
    assert 'loaded: []' in loaded_aot, loaded_aot
    assert "'numba'" in loaded_jit, loaded_jit
    assert q_aot.shape[0] == 6  # t = 0, 1, ..., 5 ms
    np.testing.assert_array_equal(q_aot, q_jit)


def test_a_module_of_other_sources_is_not_loaded(aot, tmp_path):
    edited = []
    for path in compiled.sources():
        copy = tmp_path / path.name
        shutil.copyfile(path, copy)
        edited.append(copy)
    assert ahead_of_time.load(compiled.NAME, edited) is aot  # the same bytes: the same key
    edited[0].write_text(edited[0].read_text() + '\n# an edit\n')
    assert ahead_of_time.key(edited) != ahead_of_time.key(compiled.sources())
    assert ahead_of_time.load(compiled.NAME, edited) is None


def _build_kernels(*args: str, aot_dir: str) -> subprocess.CompletedProcess:
    env = dict(os.environ, **{ahead_of_time.DIRECTORY_VARIABLE: aot_dir})
    return subprocess.run([sys.executable, '-m', 'ucm_dynamics.beam.build_kernels', *args],
                          capture_output=True, text=True, timeout=300, env=env)  # fmt: skip


def test_the_build_without_a_directory_is_refused_in_one_line():
    done = _build_kernels(aot_dir='')
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert 'UCM_AOT_DIR is not set' in lines[-1], done.stderr
    assert 'Traceback' not in done.stderr


def test_check_says_whether_the_module_is_up_to_date(aot, tmp_path):
    assert _build_kernels('--check', aot_dir=str(ahead_of_time.directory())).returncode == 0
    assert _build_kernels('--check', aot_dir=str(tmp_path)).returncode == 1  # none there

"""The compiled generalized-alpha steps of the beam (issue 13) against the Python step.

`beam.implicit_numba.advance_steps` does the arithmetic of `GeneralizedAlpha.step` in the
same order, with the same kernels. The kernels are compiled once into the loop and once on
their own, and the band kernels may reassociate (fastmath), so the two paths may round
differently on another CPU (vector width, FMA): they are compared to the tolerance Newton
leaves, not bit for bit. Each step converges to ‖Δq‖∞ <= newton_tol on both paths, so n
steps of a dissipative scheme (ρ∞ < 1) differ by at most 2 n newton_tol; the Newton work
agrees to a few percent. The runs are chosen to pass through refreshes at the step start,
refreshes within a step and new factorisations.
"""

import re

import numpy as np
import pytest
from scipy.linalg import lapack

from ucm_dynamics import band_kernels
from ucm_dynamics import generalized_alpha as ga
from ucm_dynamics.beam import BeamModel
from ucm_dynamics.beam.implicit import BeamSystem
from ucm_dynamics.beam.tangent import banded_to_dense, dense_to_banded
from ucm_dynamics.integrators import (
    IntegratorConfig,
    integrate_implicit,
    step_interval_implicit,
)


def _beam(n_elements=6):
    return BeamModel.from_params(n_elements=n_elements, backend='numba')


def _steps(system, dt, n, compiled, **kwargs):
    """n steps from rest; the final state, the statistics and the cache."""
    model = system.model
    stepper = ga.GeneralizedAlpha(system, compiled=compiled, **kwargs)
    assert (stepper.compiled_steps is not None) == compiled
    state = stepper.advance(stepper.start(0.0, *model.initial_state()), dt, n)
    return state, stepper.stats, stepper.cache


def _assert_same_solution(a, b, n_steps: int, newton_tol: float = ga.DEFAULT_NEWTON_TOL):
    """The states of two paths over `n_steps` steps: within 2 n newton_tol (module doc)."""
    for name in ('q', 'v'):
        np.testing.assert_allclose(
            getattr(a, name), getattr(b, name), rtol=0, atol=2 * n_steps * newton_tol
        )


def _assert_similar_work(a, b) -> None:
    """Newton work of two paths: the same steps, iterations and refreshes to 5 %."""
    assert a.steps == b.steps
    for name in ('iterations', 'refreshes', 'factorizations'):
        x, y = getattr(a, name), getattr(b, name)
        assert abs(x - y) <= 0.05 * max(x, y) + 1, (name, a, b)


@pytest.mark.parametrize(
    ('tangent', 'held', 'dt'),
    [('split', False, 2e-4), ('split', True, 2e-4), ('analytic', False, 2e-4),
     ('split', False, 5e-4)],
)  # fmt: skip
def test_compiled_steps_are_the_python_steps_to_the_newton_tolerance(tangent, held, dt):
    """Free fall and a held tip force over 300 steps on 6 elements. At 2e-4 s refreshes at
    the step start (the waste budget) and within steps (slow contraction) both occur; at
    5e-4 s nearly every step refreshes within (and the eager mode follows)."""
    model = _beam()
    system = BeamSystem.of(model, tangent)
    u = None
    if held:
        u = np.zeros(model.n_free)
        u[model.free_index(6, '1', 2)] = 0.05  # 50 mN up at the tip
    fast, fast_stats, _ = _steps(system, dt, 300, True, u=u)
    slow, slow_stats, _ = _steps(system, dt, 300, False, u=u)
    _assert_same_solution(fast, slow, 300)
    assert fast.t == slow.t
    _assert_similar_work(fast_stats, slow_stats)
    assert fast_stats.refreshes > 20 and fast_stats.forced_refreshes >= 1


def test_a_carried_cache_moves_between_the_two_paths():
    """Sample-and-hold intervals with one carried `NewtonCache`: alternating the compiled and
    the Python path interval by interval gives the solution of either path alone."""
    model = _beam()
    system = BeamSystem.of(model)
    config = IntegratorConfig('generalized_alpha', dt=5e-5)
    u = np.zeros(model.n_free)
    u[model.free_index(6, '1', 1)] = -0.2
    results = []
    for pattern in ((True,) * 6, (False,) * 6, (True, False) * 3):
        cache, (q, v) = ga.NewtonCache(), model.initial_state()
        for k, compiled in enumerate(pattern):
            stepper = ga.GeneralizedAlpha(system, u=u, cache=cache, compiled=compiled)
            state = stepper.advance(stepper.start(k * 1e-3, q, v), 5e-5, 20)
            q, v = state.q, state.v
        results.append((q, v))
        assert cache.stiffness is not None
    for q, v in results[1:]:  # 6 x 20 steps
        np.testing.assert_allclose(q, results[0][0], rtol=0, atol=240 * ga.DEFAULT_NEWTON_TOL)
        np.testing.assert_allclose(v, results[0][1], rtol=0, atol=240 * ga.DEFAULT_NEWTON_TOL)
    q1, v1, _ = step_interval_implicit(system, 0.0, 1e-3, *model.initial_state(), config, u=u)
    assert np.all(np.isfinite(q1)) and np.all(np.isfinite(v1))


def test_the_newton_failure_is_the_same_line_on_both_paths():
    model = _beam(4)
    system = BeamSystem.of(model)
    messages = []
    for compiled in (True, False):
        stepper = ga.GeneralizedAlpha(system, newton_tol=1e-30, compiled=compiled)
        with pytest.raises(ga.NewtonError) as info:
            stepper.advance(stepper.start(0.0, *model.initial_state()), 1e-4, 10, 7)
        messages.append(str(info.value))
        assert stepper.stats.forced_refreshes == ga.MAX_STEP_REFRESHES
    # the same line but for the last digits of the sizes (the paths may round differently)
    numbers = r'[0-9][0-9.e+-]*'
    assert re.sub(numbers, '#', messages[0]) == re.sub(numbers, '#', messages[1])
    assert all('step 7' in m and 'use a smaller dt' in m for m in messages)
    assert '\n' not in messages[0]
    # through integrate_implicit (the compiled path): the message of the existing contract
    with pytest.raises(ga.NewtonError, match=r'at t = 0\.0001 s \(step 0, dt = 0\.0001 s\)'):
        integrate_implicit(system, (0.0, 1e-3), *model.initial_state(), dt=1e-4,
                           newton_tol=1e-30)  # fmt: skip


def test_what_the_compiled_path_does_not_cover_runs_the_python_step():
    model = _beam(4)
    law = lambda t, q, v: np.zeros(q.size)  # noqa: E731
    assert ga.GeneralizedAlpha(BeamSystem.of(model), law=law).compiled_steps is None
    assert BeamSystem.of(model, 'fd').compiled_steps is None
    assert ga.GeneralizedAlpha(BeamSystem.of(model)).compiled_steps is not None


def test_the_band_cholesky_is_lapacks_to_round_off_and_reports_the_pivot():
    """`factorise_band` against LAPACK dpbtrf on the beam's S = β'M + K at a deformed state
    (30 elements, kd = 23) and on an indefinite band (the same failing column)."""
    model = _beam(30)
    system = BeamSystem.of(model)
    f = model.initial_state()[0] + 1e-6 * np.random.default_rng(2).standard_normal(model.n_free)
    K = np.asfortranarray(system.kernels.tangent_band(f))
    M = np.asfortranarray(system.mass.band)
    for beta_prime in (1e9, 1e7):
        factor = np.empty(M.shape, order='F')
        assert band_kernels.factorise_band(M, K, beta_prime, factor) == 0
        reference, info = lapack.dpbtrf(beta_prime * M + K, lower=0)
        assert info == 0
        np.testing.assert_allclose(factor, reference, rtol=0, atol=1e-13 * np.abs(reference).max())
        S = banded_to_dense(beta_prime * M + K)
        U = np.triu(banded_to_dense(factor))  # the upper factor, kd + 1 diagonals
        np.testing.assert_allclose(U.T @ U, S, rtol=0, atol=1e-13 * np.abs(S).max())
    A = dense_to_banded(
        np.diag([4.0, 1.0, -1.0, 2.0]) + 0.1 * np.eye(4, k=1) + 0.1 * np.eye(4, k=-1), 1
    )
    zero = np.zeros(A.shape, order='F')  # the layouts of the compiled step (one compiled copy)
    factor = np.empty(A.shape, order='F')
    assert (
        band_kernels.factorise_band(zero, np.asfortranarray(A), 1.0, factor)
        == lapack.dpbtrf(A)[1]
        == 3
    )


def test_the_compressed_mass_product_is_the_band_product():
    model = _beam(8)
    band = np.asfortranarray(BeamSystem.of(model).mass.band)
    ptr, idx, val = band_kernels.mass_sparse(band)
    x = np.random.default_rng(3).standard_normal(band.shape[1])
    out = np.empty_like(x)
    band_kernels.sparse_times(ptr, idx, val, x, out)
    np.testing.assert_allclose(out, banded_to_dense(band) @ x, rtol=1e-14, atol=0)
    assert val.size < 0.5 * band.size  # M_s ⊗ I₃: a third of the band, about

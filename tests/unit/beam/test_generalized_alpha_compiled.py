"""The compiled generalized-alpha steps of the beam (issue 13) against the Python step.

`beam.implicit_numba.advance_steps` claims the arithmetic of `GeneralizedAlpha.step` in the
same order: the same bits, the same Newton statistics, the same cache afterwards and the
same failure message. Each test runs both and compares them exactly; the runs are chosen to
pass through refreshes at the step start, refreshes within a step and new factorisations.
"""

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


def _assert_same_cache(a, b):
    for name in ('stale', 'waste', 'soft_age', 'eager', 'age', 'beta_prime', 'gamma_prime'):
        assert getattr(a, name) == getattr(b, name) or (
            np.isnan(getattr(a, name)) and np.isnan(getattr(b, name))
        ), name
    for name in ('stiffness', 'soft', 'factor'):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


@pytest.mark.parametrize(
    ('tangent', 'held', 'dt'),
    [('split', False, 2e-4), ('split', True, 2e-4), ('analytic', False, 2e-4),
     ('split', False, 5e-4)],
)  # fmt: skip
def test_compiled_steps_are_the_python_steps_bit_for_bit(tangent, held, dt):
    """Free fall and a held tip force over 300 steps on 6 elements. At 2e-4 s refreshes at
    the step start (the waste budget) and within steps (slow contraction) both occur; at
    5e-4 s nearly every step refreshes within (and the eager mode follows)."""
    model = _beam()
    system = BeamSystem.of(model, tangent)
    u = None
    if held:
        u = np.zeros(model.n_free)
        u[model.free_index(6, '1', 2)] = 0.05  # 50 mN up at the tip
    fast, fast_stats, fast_cache = _steps(system, dt, 300, True, u=u)
    slow, slow_stats, slow_cache = _steps(system, dt, 300, False, u=u)
    for name in ('q', 'v', 'a', 'qdd'):
        np.testing.assert_array_equal(getattr(fast, name), getattr(slow, name))
    assert fast.t == slow.t
    assert fast_stats == slow_stats
    assert fast_stats.refreshes > 20 and fast_stats.forced_refreshes >= 1
    _assert_same_cache(fast_cache, slow_cache)


def test_a_carried_cache_moves_between_the_two_paths():
    """Sample-and-hold intervals with one carried `NewtonCache`: alternating the compiled and
    the Python path interval by interval gives the bits of either path alone."""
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
    for q, v in results[1:]:
        np.testing.assert_array_equal(q, results[0][0])
        np.testing.assert_array_equal(v, results[0][1])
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
    assert messages[0] == messages[1]
    assert 'step 7' in messages[0] and 'use a smaller dt' in messages[0]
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
    numpy_model = BeamModel.from_params(n_elements=4, backend='numpy')
    assert BeamSystem.of(numpy_model).compiled_steps is None
    assert ga.GeneralizedAlpha(BeamSystem.of(model)).compiled_steps is not None


def test_the_band_cholesky_is_lapacks_to_round_off_and_reports_the_pivot():
    """`factorise_band` against LAPACK dpbtrf on the beam's S = β'M + K at a deformed state
    (30 elements, kd = 23) and on an indefinite band (the same failing column)."""
    model = _beam(30)
    system = BeamSystem.of(model)
    f = model.initial_state()[0] + 1e-6 * np.random.default_rng(2).standard_normal(model.n_free)
    K = np.asfortranarray(system.kernels.tangent_band(f))
    M = np.asfortranarray(system.mass_band)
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
    band = np.asfortranarray(BeamSystem.of(model).mass_band)
    ptr, idx, val = band_kernels.mass_sparse(band)
    x = np.random.default_rng(3).standard_normal(band.shape[1])
    out = np.empty_like(x)
    band_kernels.sparse_times(ptr, idx, val, x, out)
    np.testing.assert_allclose(out, banded_to_dense(band) @ x, rtol=1e-14, atol=0)
    assert val.size < 0.5 * band.size  # M_s ⊗ I₃: a third of the band, about

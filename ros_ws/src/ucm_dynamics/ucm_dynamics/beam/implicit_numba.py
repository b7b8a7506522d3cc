"""Generalized-alpha steps of the beam in one compiled call (issue 13).

`advance_steps` is `ucm_dynamics.generalized_alpha.GeneralizedAlpha.step` repeated, for the
beam M_f f̈ = Q_ext,f − Q_el,f(f) + u with a held u (or none), written as one numba loop:
predictor, Newton corrections with the frozen banded factor (`_newton_update`), the
compiled elastic force (`elastic_numba._generalised_force`), the convergence tests, the
tangent refreshes (`elastic_numba._reduced_tangent_band`, the split or the whole analytic
tangent), the factorisation (`band_kernels.factorise_band`) and the corrector. It
does the same arithmetic in the same order as the Python step, so both give the same
bits, the same Newton statistics and the same failures
(``tests/unit/beam/test_generalized_alpha_compiled.py``); the Python step stays the
reference and serves every other case (a control law, the coloured-difference tangent,
another system).

Why a beam-specific loop: numba cannot cache a compiled function that takes another one
as an argument, so a generic loop would be compiled anew in every process (9-17 s). The
force and the tangent are therefore called by name here.

The caller (`generalized_alpha.GeneralizedAlpha.advance`) passes the integrator's state
in small arrays: ``cache_state`` (int64: the `NewtonCache` fields stale, waste, soft_age,
eager, age, then whether it holds a stiffness and a K_soft), ``cache_h`` (float, β' and γ'
of the factor), ``counts`` (int64, the fields of `NewtonStats`) and ``last`` (float,
‖Δq‖∞, ‖r‖∞, corrections and refreshes of the last step, for the error message), the
bands (Fortran-ordered) in place. Returned: ``(status, t)`` with status `DONE`,
`NEWTON_FAILED` or `NOT_POSITIVE_DEFINITE` (``last[4]`` = t of the failing step,
``last[5]`` its index or the failing pivot of `factorise_band`) and t the time reached.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from ucm_dynamics import band_kernels as bk
from ucm_dynamics import generalized_alpha as ga
from ucm_dynamics import jit_cache
from ucm_dynamics.beam import elastic_numba as en
from ucm_dynamics.jit_notice import CompileNotice

DONE, NEWTON_FAILED, NOT_POSITIVE_DEFINITE = (
    0,
    ga.COMPILED_NEWTON_FAILED,
    ga.COMPILED_NOT_POSITIVE_DEFINITE,
)
_JIT = bk.JIT
_STALE, _WASTE, _SOFT_AGE, _EAGER, _AGE, _HAS_STIFFNESS, _HAS_SOFT = range(7)


@numba.njit(**_JIT)
def _refresh(f, split, soft_every, stiffness, soft, cache_state, cache_h, counts, free, fixed,
             fixed_values, e_to_f, n_nodes, P, kd, G_d, w_d, G_v, w_v, code, params,
             fused, G_s, w_s):  # fmt: skip
    """`GeneralizedAlpha._refresh` at f: K (split: K_stiff + K_soft, K_soft every
    ``soft_every``-th time, with the coarse distortional rule G_s, w_s of
    ``tangent.soft_kernels``) into ``stiffness``; forces a factorisation."""
    if split:
        if not cache_state[_HAS_SOFT] or cache_state[_SOFT_AGE] >= soft_every - 1:
            band = en._reduced_tangent_band(f, free, fixed, fixed_values, e_to_f, n_nodes, P,
                                            kd, en.DISTORTIONAL, G_s, w_s, G_v, w_v, code,
                                            params, fused)  # fmt: skip
            soft[:, :] = band
            cache_state[_HAS_SOFT] = 1
            cache_state[_SOFT_AGE] = 0
            counts[7] += 1
        else:
            cache_state[_SOFT_AGE] += 1
        stiff = en._reduced_tangent_band(f, free, fixed, fixed_values, e_to_f, n_nodes, P,
                                         kd, en.VOLUMETRIC, G_d, w_d, G_v, w_v, code, params,
                                         fused)  # fmt: skip
        for j in range(stiffness.shape[1]):
            for i in range(stiffness.shape[0]):
                stiffness[i, j] = stiff[i, j] + soft[i, j]
    else:
        band = en._reduced_tangent_band(f, free, fixed, fixed_values, e_to_f, n_nodes, P, kd,
                                        en.DISTORTIONAL | en.VOLUMETRIC, G_d, w_d, G_v, w_v,
                                        code, params, fused)  # fmt: skip
        stiffness[:, :] = band
        counts[7] += 1
    cache_state[_HAS_STIFFNESS] = 1
    counts[4] += 1
    cache_state[_STALE] = 0
    cache_state[_WASTE] = 0
    cache_state[_AGE] = 0
    cache_h[0] = np.nan  # force a factorisation


@numba.njit(**_JIT)
def _factorise(mass_band, stiffness, factor, beta_prime, gamma_prime, cache_h, counts):
    """`GeneralizedAlpha._factorise` (no low-rank part): LAPACK's info."""
    info = bk.factorise_band(mass_band, stiffness, beta_prime, factor)
    counts[5] += 1
    if info == 0:
        cache_h[0] = beta_prime
        cache_h[1] = gamma_prime
    return info


@numba.njit(**_JIT)
def _corrections(q, v, x, u, m_ptr, m_idx, m_val, factor, beta_prime, gamma_prime,
                 newton_tol, limit, budget, work, q_ext, free, fixed, fixed_values, n_nodes,
                 P, G_d, w_d, G_v, w_v, code, params, fused, width):  # fmt: skip
    """`GeneralizedAlpha._corrections`: (status, k, ‖Δq‖∞, ‖r‖∞)."""
    previous = np.inf
    size = residual = np.nan
    for k in range(1, limit + 1):
        Q = en._generalised_force(q, q_ext, free, fixed, fixed_values, n_nodes, P, G_d, w_d,
                                  G_v, w_v, code, params, fused, width)  # fmt: skip
        size, residual = bk.newton_update(m_ptr, m_idx, m_val, factor, ga._EMPTY_NM,
                                           ga._EMPTY_NM, Q,
                                           u, q, v, x, beta_prime, gamma_prime,
                                           work)  # fmt: skip
        if size <= newton_tol:
            return ga.CONVERGED, k, size, residual
        if not size < previous:
            return ga.FAILED, k, size, residual
        if bk.too_slow(size, previous, newton_tol, budget):
            return ga.SLOW, k, size, residual
        previous = size
    return ga.FAILED, limit, size, residual


@numba.njit(**_JIT)
def advance_steps(n_steps, h, index0, t, q, v, a, qdd, u, coefficients, max_iterations,
                  mass_band, m_ptr, m_idx, m_val, factor, stiffness, soft, cache_state,
                  cache_h, counts, last, split, q_ext, free, fixed, fixed_values, e_to_f,
                  n_nodes, P, kd, G_d, w_d, G_v, w_v, code, params, fused, width, G_s,
                  w_s):  # fmt: skip
    """``n_steps`` steps of size h from (t, q, v, a, qdd), in place (module docstring).

    ``coefficients`` = (α_m, α_f, γ, β, newton_tol, refresh_cost, soft_refresh_every);
    ``u`` the held force (length 0: none). Step by step the arithmetic of `GeneralizedAlpha.step`.
    """
    alpha_m, alpha_f, gamma, beta = coefficients[0], coefficients[1], coefficients[2], \
        coefficients[3]  # fmt: skip
    newton_tol, refresh_cost = coefficients[4], coefficients[5]
    soft_every = int(coefficients[6])
    c1 = (1.0 - alpha_f) / (1.0 - alpha_m)
    beta_prime = (1.0 - alpha_m) / (h * h * beta * (1.0 - alpha_f))
    gamma_prime = gamma / (h * beta)
    n = q.size
    work = np.empty(n)
    for step in range(n_steps):
        index = index0 + step
        t_new = t + h
        x, q1, v1, a_known = bk.predict(q, v, a, qdd, h, alpha_m, alpha_f, gamma, beta)
        has = cache_state[_HAS_STIFFNESS] != 0
        fresh = cache_state[_STALE] != 0 or not has
        young = cache_state[_AGE] <= ga.YOUNG_STEPS
        eager = cache_state[_EAGER] > 0 and has
        if eager:
            fresh = False
        if fresh:
            _refresh(q, split, soft_every, stiffness, soft, cache_state, cache_h, counts, free,
                     fixed, fixed_values, e_to_f, n_nodes, P, kd, G_d, w_d, G_v, w_v, code,
                     params, fused, G_s, w_s)  # fmt: skip
        if not abs(cache_h[0] - beta_prime) <= 1e-12 * beta_prime:
            info = _factorise(mass_band, stiffness, factor, beta_prime, gamma_prime, cache_h,
                              counts)  # fmt: skip
            if info != 0:
                last[4], last[5] = t_new, info
                return NOT_POSITIVE_DEFINITE, t
        total = refreshed = 0
        at_iterate = False
        while True:
            limit = max_iterations if fresh else ga.SLOW_ITERATIONS
            if eager and not refreshed:
                limit = 1
            budget = np.inf if at_iterate else refresh_cost + ga.FRESH_ITERATIONS
            status, k, size, residual = _corrections(
                q1, v1, x, u, m_ptr, m_idx, m_val, factor, beta_prime, gamma_prime,
                newton_tol, limit, budget, work, q_ext, free, fixed, fixed_values, n_nodes,
                P, G_d, w_d, G_v, w_v, code, params, fused, width,
            )  # fmt: skip
            total += k
            counts[1] += k
            counts[6] += k
            last[0], last[1], last[2], last[3] = size, residual, total, refreshed
            if status == ga.CONVERGED:
                break
            if refreshed >= ga.MAX_STEP_REFRESHES:
                last[4], last[5] = t_new, index
                return NEWTON_FAILED, t
            counts[3] += 1
            refreshed += 1
            finite = math.isfinite(size)
            if not finite:
                x, q1, v1, a_known = bk.predict(q, v, a, qdd, h, alpha_m, alpha_f, gamma,
                                                 beta)  # fmt: skip
            at_iterate = False
            if finite:
                _refresh(q1, split, soft_every, stiffness, soft, cache_state, cache_h, counts,
                         free, fixed, fixed_values, e_to_f, n_nodes, P, kd, G_d, w_d, G_v,
                         w_v, code, params, fused, G_s, w_s)  # fmt: skip
                at_iterate = _factorise(mass_band, stiffness, factor, beta_prime,
                                        gamma_prime, cache_h, counts) == 0  # fmt: skip
            if not at_iterate:
                _refresh(q, split, soft_every, stiffness, soft, cache_state, cache_h, counts,
                         free, fixed, fixed_values, e_to_f, n_nodes, P, kd, G_d, w_d, G_v,
                         w_v, code, params, fused, G_s, w_s)  # fmt: skip
                info = _factorise(mass_band, stiffness, factor, beta_prime, gamma_prime,
                                  cache_h, counts)  # fmt: skip
                if info != 0:
                    last[4], last[5] = t_new, info
                    return NOT_POSITIVE_DEFINITE, t
            fresh = True
        if cache_state[_EAGER]:
            cache_state[_EAGER] -= 1
        elif at_iterate and young:
            cache_state[_EAGER] = ga.EAGER_STEPS
        cache_state[_AGE] += 1
        counts[0] += 1
        counts[2] = max(counts[2], total)
        cache_state[_WASTE] += max(0, total - 2)
        if cache_state[_WASTE] >= refresh_cost:
            cache_state[_STALE] = 1
        for i in range(n):
            q[i] = q1[i]
            v[i] = v1[i]
            a[i] = a_known[i] + c1 * x[i]
            qdd[i] = x[i]
        t = t_new
    return DONE, t


#: a first run compiles the step loop with the force and tangent kernels it calls in:
#: ~40 s of CPU measured with an empty numba cache on the shared 2-core machine
COMPILE_NOTICE = CompileNotice('beam generalized-alpha kernels', 40, advance_steps)

# The loop compiles in functions of band_kernels.py and elastic_numba.py and in the constants
# of generalized_alpha.py, whose edits numba's cache does not see: its entries are keyed on
# all four files (`jit_cache`).
jit_cache.drop_stale(
    [f for f in dict(globals()).values() if isinstance(f, numba.core.dispatcher.Dispatcher)
     and f.py_func.__module__ == __name__],
    [__file__, bk.__file__, ga.__file__, en.__file__],
)  # fmt: skip

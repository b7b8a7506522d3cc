"""Gyro test helpers: the built-in scenarios' parts (spec §3.6), random systems.

A built-in scenario is read, defaulted and checked by the scenario loader
(`ucm_dynamics.scenarios`, with ``--set``-style overrides); `parts` hands the resolved
mapping to the plant's `build_parts` for the bare `GyroSystem`, its state and law.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ucm_dynamics import scenarios
from ucm_dynamics.gyro import Coupling, Gyros, GyroSystem
from ucm_dynamics.gyro.scenario import build_parts

EXAMPLES = ('gyro_ex1_sine_chain', 'gyro_ex2_incidence', 'gyro_ex3_toda_nonsleeping')


def resolved(name: str, overrides: Mapping[str, Any] | None = None) -> dict:
    """The resolved mapping of a built-in scenario with ``--set``-style overrides."""
    return scenarios.resolve(scenarios.read_raw(name), dict(overrides or {}))


def parts(name: str, overrides: Mapping[str, Any] | None = None):
    """``(system, q0, v0, law, actuated, names)`` of a built-in gyro scenario."""
    return build_parts(resolved(name, overrides))


def random_gyros(rng, form, count, *, damped=True):
    rows = []
    for _ in range(count):
        alpha = rng.uniform(0.8, 3.0) if form == 'non_sleeping' else rng.uniform(5, 11)
        c, e, f = (rng.uniform(0.3, 0.6), rng.uniform(0.01, 0.05), rng.uniform(30, 40))
        if not damped:
            c = e = f = 0.0
        row = [alpha, rng.uniform(0.5, 1.5), c, e, f, rng.uniform(1.8, 3.0)]
        row += [rng.uniform(0.5, 2.0)] if form == 'sleeping' else list(rng.uniform(1.4, 2.6, 2))
        rows.append(row)
    return Gyros.from_sets(form, rows)


def mixed_coupling(n):
    """An incidence coupling using all four laws on n >= 4 gyros."""
    gamma = np.zeros((n, n), dtype=int)
    pairs = [(0, 1, 1), (0, 3, 2), (1, 2, 3), (2, 3, 4), (1, n - 1, 1)]
    for i, j, label in pairs:
        gamma[i, j] = gamma[j, i] = label
    return Coupling.from_incidence(
        gamma.tolist(),
        ['toda', 'linear', 'sine', 'linear_cubic'],
        [[1.5, 0.3], [0.5], [2.0], [0.8, 0.4]],
        n,
    )


def random_system(seed, form, n_slaves=4, *, damped=True):
    rng = np.random.default_rng(seed)
    master = random_gyros(rng, form, 1, damped=damped)
    slaves = random_gyros(rng, form, n_slaves, damped=damped)
    system = GyroSystem(master, slaves, mixed_coupling(n_slaves))
    low, high = (-1.4, 1.4) if form == 'sleeping' else (0.3, 2.8)
    q = rng.uniform(low, high, system.n)
    v = rng.uniform(-2, 2, system.n)
    return system, q, v, rng


def finite_difference_jacobian(accel, t, q, v, h=1e-6):
    n = q.size
    dq = np.empty((n, n))
    dv = np.empty((n, n))
    for k in range(n):
        step = np.zeros(n)
        step[k] = h
        dq[:, k] = (accel(t, q + step, v) - accel(t, q - step, v)) / (2 * h)
        dv[:, k] = (accel(t, q, v + step) - accel(t, q, v - step)) / (2 * h)
    dt = (accel(t + h, q, v) - accel(t - h, q, v)) / (2 * h)
    return dq, dv, dt

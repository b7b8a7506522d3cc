"""The compiled sample-and-hold interval (`compiled_dop853.IntervalStepper`, issue 10).

Physics and numerics asserted: the compiled interval takes scipy's DOP853 steps (same
right-hand-side count, states equal to round-off) on the lattice (Ex. 1, and a mixed
lattice with every spring kind and both boundaries) and on the gyros (sleeping and
non-sleeping); a held force does the work ``u · Δq`` (lattice energy balance, independent
of scipy); a gyro pushed into its singularity fails as the scipy path fails; the same
inputs give the same bits; bad input is refused in one line.
"""

from __future__ import annotations

from dataclasses import replace
import subprocess
import sys

import numpy as np
import pytest

from ucm_dynamics import compiled_dop853, scenarios
from ucm_dynamics.gyro import GyroSingularity, SingularityGuard
from ucm_dynamics.integrators import IntegratorConfig, step_interval
from ucm_dynamics.lattice import Lattice, draw_mixed_lattice
from ucm_dynamics.lattice.compiled import held_stepper as lattice_held
from ucm_dynamics.simulate import (
    HELD_PATH_VARIABLE,
    advance_held,
    held_accel,
    held_stepper,
    prepare_held,
    simulate_sampled,
)

DOP853 = IntegratorConfig('DOP853', rtol=1e-10, atol=1e-13)
PERIOD = 0.01
# The two paths take the same steps; what differs is round-off in the right-hand side
# (summation order of the stage combinations, the RMS norm of the initial step): a few
# ulp of the state per step. 1e-12 relative leaves three decades for that.
AGREEMENT = 1e-12


def scipy_held(model, u, t0, t1, q, v, config):
    """The generic path: scipy's solve_ivp on the model's acceleration with u held."""
    return step_interval(held_accel(model, u), t0, t1, q, v, config)


def relative_gap(a, b) -> float:
    a, b = np.concatenate(a), np.concatenate(b)
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def same_steps(nfev: int, nfev_scipy: int) -> bool:
    """The same DOP853 steps, but where round-off decides an error test: the two paths
    round differently by CPU (libm, SIMD width, FMA), which can accept a step one rejects
    (12 evaluations) or reject one more; over many steps the counts stay within 2 %."""
    return abs(nfev - nfev_scipy) <= max(12, 0.02 * nfev_scipy)


def closed_loop_against_scipy(sc, ticks: int, period: float = PERIOD):
    """Sample-and-hold ticks of a scenario's law; per interval, the compiled and the scipy
    interval from the same state. Returns the worst relative gap over the intervals both
    took the same steps in, the worst over the others (each within the integrator's
    tolerance of the exact interval), and the nfev pairs."""
    model, config = sc.model, sc.integrator
    assert held_stepper(model, config) is not None  # the compiled path is the one tested
    q, v = np.array(sc.q0, float), np.array(sc.v0, float)
    worst, other, counts = 0.0, 0.0, []
    for k in range(ticks):
        t0, t1 = k * period, (k + 1) * period
        u = np.asarray(sc.law(t0, q, v), float)
        q1, v1, nfev = advance_held(model, u, t0, t1, q, v, config)
        q2, v2, nfev_scipy = scipy_held(model, u, t0, t1, q, v, config)
        gap = relative_gap((q1, v1), (q2, v2))
        if nfev == nfev_scipy:
            worst = max(worst, gap)
        else:
            other = max(other, gap)
        counts.append((nfev, nfev_scipy))
        q, v = q2, v2
    return worst, other, counts


@pytest.mark.parametrize(
    ('name', 'start'),
    [('ex1_homogeneous', 0.0), ('ex1_homogeneous', 9.0), ('gyro_ex1_sine_chain', 0.0),
     ('gyro_ex3_toda_nonsleeping', 0.0)],
)  # fmt: skip
def test_closed_loop_intervals_take_scipys_steps(name, start):
    """Ex. 1 from rest and at t = 9 s (where the control force is large), gyros of both
    forms: the same steps in every interval (`same_steps`), states equal to round-off."""
    sc = scenarios.load(name)
    if start:  # the state at `start` of a sample-and-hold run
        rows = []

        def keep(t, q, v, u):
            rows.append((q.copy(), v.copy()))

        simulate_sampled(sc.model, sc.law, sc.q0, sc.v0, start, PERIOD, sc.integrator, None, keep)
        q0, v0 = rows[-1]
        sc = scenarios.load(name, {'initial.q': q0.tolist(), 'initial.v': v0.tolist()})
    worst, other, counts = closed_loop_against_scipy(sc, 30)
    assert worst <= AGREEMENT and other <= 10 * sc.integrator.rtol, (worst, other)
    assert all(same_steps(a, b) for a, b in counts), counts
    assert counts[0][0] >= 14  # 2 for the start, 12 per attempted step


@pytest.mark.parametrize('boundary', ['fixed-fixed', 'fixed-free'])
def test_mixed_lattice_long_intervals_with_many_steps(boundary):
    """Every spring kind, random held forces, intervals of 0.01 s to 2 s (many steps, the
    last one clamped): the same steps as scipy."""
    rng = np.random.default_rng(7)
    lat = Lattice(boundary=boundary, **draw_mixed_lattice(rng, 17, boundary))
    assert set(lat.kinds.tolist()) == set(range(7))
    q, v = rng.uniform(-0.5, 0.5, lat.n), rng.uniform(-1.0, 1.0, lat.n)
    stepper = lattice_held(lat, DOP853.rtol, DOP853.atol)
    t, steps = 0.0, []
    for length in (0.01, 0.37, 2.0, 0.05):
        u = rng.uniform(-3.0, 3.0, lat.n)
        q1, v1, nfev = stepper(u, t, t + length, q, v)
        q2, v2, nfev_scipy = scipy_held(lat, u, t, t + length, q, v, DOP853)
        assert same_steps(nfev, nfev_scipy), (nfev, nfev_scipy)
        bound = AGREEMENT if nfev == nfev_scipy else 10 * DOP853.rtol
        assert relative_gap((q1, v1), (q2, v2)) <= bound
        q, v, t = q2, v2, t + length
        steps.append(stepper._stepper.steps)
    assert steps[2] > 10, steps  # the 2 s interval: many steps, the last one clamped


def test_held_force_does_the_work_u_dot_dq():
    """Energy balance of a conservative lattice under a constant force u over the interval:
    H(t1) - H(t0) = ∫ u·q' dt = u·(q1 - q0) (lattice spec §2.3), to the tolerance."""
    rng = np.random.default_rng(3)
    lat = Lattice(boundary='fixed-fixed', **draw_mixed_lattice(rng, 17, 'fixed-fixed'))
    q0, v0 = rng.uniform(-0.5, 0.5, lat.n), rng.uniform(-1.0, 1.0, lat.n)
    u = rng.uniform(-2.0, 2.0, lat.n)
    stepper = lattice_held(lat, 1e-12, 1e-14)
    q1, v1, _ = stepper(u, 0.0, 1.0, q0, v0)
    h0, h1 = lat.energies(np.array([q0, q1]), np.array([v0, v1]))['total']
    work = float(u @ (q1 - q0))
    assert abs(work) > 0.1  # the force did work
    # the integrator's error per unit time, times the energy scale: well below 1e-8
    assert abs((h1 - h0) - work) <= 1e-9 * max(h0, h1)


def test_same_inputs_same_bits():
    """Deterministic: a repeated call, a call after another one (shared buffers), and a
    fresh stepper give the same bits."""
    sc = scenarios.load('ex1_homogeneous')
    lat = sc.model
    rng = np.random.default_rng(0)
    q, v, u = rng.uniform(-0.2, 0.2, (3, lat.n))
    stepper = lattice_held(lat, DOP853.rtol, DOP853.atol)
    first = stepper(u, 0.3, 0.31, q, v)
    again = stepper(u, 0.3, 0.31, q, v)
    stepper(-u, 1.0, 1.5, v, q)  # something else in between
    after = stepper(u, 0.3, 0.31, q, v)
    fresh = lattice_held(lat, DOP853.rtol, DOP853.atol)(u, 0.3, 0.31, q, v)
    for other in (again, after, fresh):
        assert np.array_equal(first[0], other[0]) and np.array_equal(first[1], other[1])
        assert first[2] == other[2]
    # the result is the caller's: a later call does not change it
    assert not np.shares_memory(first[0], after[0])


def test_gyro_leaving_its_interval_fails_as_on_the_scipy_path():
    """A slave that leaves the open interval its guard allows (here narrowed to
    θ < θ0 + 0.05 rad, the mechanism that stops a run at θ = 0 or π): both paths name the
    same gyro, at the same evaluation time (the same steps) and θ."""
    sc = scenarios.load('gyro_ex1_sine_chain')
    system, config = sc.model, sc.integrator
    q, v = np.array(sc.q0, float), np.array(sc.v0, float)
    v[2] = 4.0  # rad/s (its acceleration is -40 rad/s²): through θ0 + 0.05 within 0.02 s
    wide = system.guard(q)
    hi = wide.hi.copy()
    hi[2] = q[2] + 0.05
    model = replace(system, interval=SingularityGuard(wide.lo, hi, wide.names, wide.form))
    u = np.zeros_like(q)
    with pytest.raises(GyroSingularity) as scipy_error:
        scipy_held(model, u, 0.0, 0.2, q, v, config)
    with pytest.raises(GyroSingularity) as compiled_error:
        advance_held(model, u, 0.0, 0.2, q, v, config)
    a, b = compiled_error.value, scipy_error.value
    assert a.gyro == b.gyro == 'slave2'
    assert a.t == pytest.approx(b.t, rel=1e-12) and 0 < a.t < 0.2
    assert a.theta == pytest.approx(b.theta, rel=1e-12) and a.theta >= hi[2]
    # the stepper is fine afterwards (its event was reset)
    assert advance_held(model, u, 0.0, 0.01, sc.q0, sc.v0, config)[2] > 0


def test_prepare_and_dispatch():
    """DOP853 goes to the compiled interval, other methods to the generic path."""
    sc = scenarios.load('ex1_homogeneous')
    assert prepare_held(sc.model, sc.integrator)
    assert held_stepper(sc.model, sc.integrator) is held_stepper(sc.model, sc.integrator)
    rk4 = IntegratorConfig('rk4', dt=1e-3)
    assert not prepare_held(sc.model, rk4)
    assert held_stepper(sc.model, IntegratorConfig('RK45')) is None
    u = np.zeros(sc.model.n)
    *_, nfev = advance_held(sc.model, u, 0.0, PERIOD, sc.q0, sc.v0, rk4)
    assert nfev == 1 + 4 * 10  # ten fixed RK4 steps


def stepper_for_bad_input():
    sc = scenarios.load('ex1_homogeneous')
    return lattice_held(sc.model, DOP853.rtol, DOP853.atol)._stepper, sc


@pytest.mark.parametrize(
    ('t0', 't1', 'state', 'match'),
    [
        (0.0, 0.0, None, '`t1` must be finite and after `t0`'),
        (0.1, 0.0, None, '`t1` must be finite and after `t0`'),
        (0.0, np.inf, None, '`t1` must be finite'),
        (np.nan, 1.0, None, '`t1` must be finite'),
        (0.0, 0.01, 'short', r'`y0` must have shape \(202,\)'),
        (0.0, 0.01, 'nan', '`y0` must be finite'),
    ],
)
def test_bad_interval_input_one_line(t0, t1, state, match):
    stepper, sc = stepper_for_bad_input()
    y0 = np.concatenate((sc.q0, sc.v0))
    if state == 'short':
        y0 = y0[:-1]
    elif state == 'nan':
        y0 = y0.copy()
        y0[5] = np.nan
    with pytest.raises(ValueError, match=match) as error:
        stepper(t0, t1, y0)
    assert '\n' not in str(error.value)


@pytest.mark.parametrize(
    ('kwargs', 'match'),
    [
        ({'rtol': 2.0}, '`rtol`'),
        ({'atol': 0.0}, '`atol`'),
        ({'size': 0}, '`size`'),
        ({'params': [1.0]}, '`params`'),
        ({'kernels': None}, '`kernels`'),
    ],
)
def test_bad_stepper_settings_one_line(kwargs, match):
    stepper, _ = stepper_for_bad_input()
    args = {'kernels': stepper.kernels, 'params': stepper.params, 'size': 202, 'rtol': 1e-10,
            'atol': 1e-13, **kwargs}  # fmt: skip
    with pytest.raises(ValueError, match=match) as error:
        compiled_dop853.IntervalStepper(**args)
    assert '\n' not in str(error.value)


def test_scipy_switch_takes_the_generic_path(monkeypatch):
    """``UCM_HELD_PATH=scipy`` (the benchmarks' A/B switch): advance_held is scipy's
    step_interval bit for bit, for a model first seen with the switch set."""
    monkeypatch.setenv(HELD_PATH_VARIABLE, 'scipy')
    sc = scenarios.load('ex1_homogeneous')  # a fresh model object
    assert held_stepper(sc.model, sc.integrator) is None
    assert not prepare_held(sc.model, sc.integrator)
    u = np.asarray(sc.law(0.0, sc.q0, sc.v0), float) + 1.0
    got = advance_held(sc.model, u, 0.0, PERIOD, sc.q0, sc.v0, sc.integrator)
    expected = scipy_held(sc.model, u, 0.0, PERIOD, sc.q0, sc.v0, sc.integrator)
    assert all(np.array_equal(a, b) for a, b in zip(got, expected, strict=True))


def test_an_empty_interval_is_scipys():
    """t1 == t0 (a realtime tick at the time reached): the generic path's answer, the state
    unchanged."""
    sc = scenarios.load('ex1_homogeneous')
    u = np.ones(sc.model.n)
    q1, v1, nfev = advance_held(sc.model, u, 0.5, 0.5, sc.q0, sc.v0, sc.integrator)
    assert np.array_equal(q1, sc.q0) and np.array_equal(v1, sc.v0)
    assert nfev == scipy_held(sc.model, u, 0.5, 0.5, sc.q0, sc.v0, sc.integrator)[2]


PREPARED_THEN_CALLED = """
import numpy as np
from ucm_dynamics import scenarios
from ucm_dynamics.simulate import advance_held, held_stepper, prepare_held
for name in ('ex1_homogeneous', 'gyro_ex1_sine_chain'):
    sc = scenarios.load(name)
    assert prepare_held(sc.model, sc.integrator)
    kernel = held_stepper(sc.model, sc.integrator)._stepper._run
    prepared = list(kernel.signatures)
    u = np.asarray(sc.law(0.0, sc.q0, sc.v0), float)
    advance_held(sc.model, u, 0.0, 0.01, sc.q0, sc.v0, sc.integrator)
    assert len(prepared) == 1 and kernel.signatures == prepared, (prepared, kernel.signatures)
print('ok')
"""


def test_prepare_compiles_what_the_first_interval_calls():
    """In a fresh process (as a plant node starts): `prepare_held` loads or compiles the one
    specialisation the ticks then call, so no tick compiles (the watchdog of tick 1)."""
    done = subprocess.run(
        [sys.executable, '-c', PREPARED_THEN_CALLED], capture_output=True, text=True, timeout=600
    )
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip() == 'ok'

"""The three thesis examples embedded (Tables 4.1-4.3, spec §3.6 and §5.5): the built-in
scenarios run as ``ucm run --mode embedded`` runs them (the compiled DOP853 closed loop),
``control.law: none`` for the uncontrolled slaves. Synchronisation, the analytic error, the
tolerance-level floor, and uncontrolled slaves that do not synchronise."""

from types import SimpleNamespace

from gyro_helpers import EXAMPLES, parts
import numpy as np
import pytest
from scenario_runs import run as run_scenario

RTOL = 1e-9  # the scenarios' integrator.rtol

#: spec §5.5, |e_i(10)| for the recommended readings (analytic, 6 digits)
SPEC_E10 = {
    'gyro_ex1_sine_chain': [0.011885, 0.010626, 0.011885, 0.010319],
    'gyro_ex2_incidence': [0, 0.001259, 0.011885, 0.001566, 0.006265],
    'gyro_ex3_toda_nonsleeping': [0.001259, 0, 0.001566, 0.000307],
}


def run(name, law='sync'):
    r = run_scenario(name, {'control.law': law})
    sc = r.scenario
    assert sc.integrator.rtol == RTOL and sc.record_period == 0.01
    system = parts(name, {'control.law': law})[0]
    return SimpleNamespace(
        name=name, system=system, law=sc.law, q0=sc.q0, v0=sc.v0, t=r.t, q=r.q, v=r.v, u=r.u
    )


@pytest.fixture(scope='module', params=EXAMPLES)
def controlled(request):
    return run(request.param)


@pytest.fixture(scope='module', params=EXAMPLES)
def uncontrolled(request):
    return run(request.param, 'none')


def test_error_follows_the_analytic_solution(controlled):
    r = controlled
    name, law, q0, v0, t, q = r.name, r.law, r.q0, r.v0, r.t, r.q
    e = q[:, :1] - q[:, 1:]
    e0, e0_dot = law.constraint_error(q0, v0)
    exact, _ = law.analytic_error(t, e0, e0_dot)
    # the RK step of the whole system is the RK step of the linear error ODE: the error
    # is integrated with relative accuracy ~ rtol of its own size
    assert np.abs(e - exact).max() < 10 * RTOL * np.abs(e0).max()
    at_10 = np.abs(e[np.searchsorted(t, 10.0)])
    np.testing.assert_allclose(at_10, SPEC_E10[name], atol=1e-6)


def test_slaves_synchronise(controlled):
    r = controlled
    law, q0, v0, t, q = r.law, r.q0, r.v0, r.t, r.q
    e = np.abs(q[:, :1] - q[:, 1:])
    e0, e0_dot = law.constraint_error(q0, v0)
    # thesis "< 10 s" (plots): from 10 s on every error is below 2 % of a radian
    assert e[t >= 10.0].max() < 0.02
    # |e| < 1e-6 for good from the time the analytic envelope e^{-t/2} gives (28-29 s
    # here: c = 1 allows no faster decay), and the simulation agrees with it
    exact = np.abs(law.analytic_error(t, e0, e0_dot)[0])
    last_above = t[np.flatnonzero(e.max(axis=1) >= 1e-6)[-1]]
    exact_last_above = t[np.flatnonzero(exact.max(axis=1) >= 1e-6)[-1]]
    assert last_above == pytest.approx(exact_last_above, abs=0.02)
    assert last_above < 30.0
    # the floor: the thesis's "about 1e-13" over 60 s on; spec §5.5: < 1e-11
    assert e[t >= 60.0].max() < 1e-11
    assert e[np.searchsorted(t, 100.0)].max() < 1e-12


def test_master_is_never_controlled_and_torques_are_physical(controlled):
    r = controlled
    system, law, t, q, v = r.system, r.law, r.t, r.q, r.v
    samples = list(zip(t[::50], q[::50], v[::50], strict=True))
    forces = np.array([law(a, b, c) for a, b, c in samples])
    assert np.all(forces[:, 0] == 0.0)
    torques = np.array([law.torques(a, b, c) for a, b, c in samples])
    np.testing.assert_array_equal(torques, system.inertia * forces)


def test_peak_control_of_the_spec(controlled):
    r = controlled
    name, law, t, q, v = r.name, r.law, r.t, r.q, r.v
    forces = np.array([law(a, b, c) for a, b, c in zip(t, q, v, strict=True)])
    peak = np.abs(forces).max()
    # spec §5.5 (record instants, acceleration units); Ex. 2's spec value is for another
    # reading of slave 3, so only Ex. 1 and Ex. 3 are checked (±5 %)
    expected = {'gyro_ex1_sine_chain': 347.7, 'gyro_ex3_toda_nonsleeping': 87.2}.get(name)
    if expected is not None:
        assert peak == pytest.approx(expected, rel=0.05)
    if name == 'gyro_ex3_toda_nonsleeping':
        assert t[np.argmax(np.abs(forces).max(axis=1))] == pytest.approx(6.62, abs=0.05)
        assert q.min() > 0.3 and q.max() < 2.6  # spec: θ in [0.34, 2.52]


def test_uncontrolled_slaves_do_not_synchronise(uncontrolled):
    r = uncontrolled
    system, t, q = r.system, r.t, r.q
    tail = t >= t[-1] - 50.0
    e = np.abs(q[:, :1] - q[:, 1:])
    # every slave: the error stays of the order of a radian (controlled: 1e-13)
    assert e[tail].max(axis=0).min() > 0.1
    assert e[tail].max() > 1.0
    if system.form == 'non_sleeping':
        # they come close to the θ = 0 barrier (spec: 0.017 rad) but never cross it
        assert 0.0 < q.min() < 0.1 and q.max() < np.pi


def test_example_runs_do_not_trip_the_guard_and_stay_finite(controlled):
    r = controlled
    system, q0, t, q, v = r.system, r.q0, r.t, r.q, r.v
    assert np.all(np.isfinite(q)) and np.all(np.isfinite(v))
    guard = system.guard(q0)
    for a, b in zip(t[::100], q[::100], strict=True):
        guard(a, b)

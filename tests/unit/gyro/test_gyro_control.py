"""Synchronisation (spec §3.4-3.5): closed form == general UK solver, A^2 = I, zero control
for identical gyros, and the error obeys e'' + c e' + k e = 0 exactly (analytic oracle)."""

from gyro_helpers import finite_difference_jacobian, random_system
import numpy as np
import pytest

from ucm_dynamics.gyro import Coupling, Gyros, GyroSystem, SyncLaw, error_solution
from ucm_dynamics.integrators import integrate

EPS = np.finfo(float).eps


@pytest.mark.parametrize('form', ['sleeping', 'non_sleeping'])
@pytest.mark.parametrize('seed', range(4))
def test_closed_form_equals_the_general_uk_solver(form, seed):
    system, q, v, rng = random_system(seed, form)
    closed = SyncLaw(system, c=rng.uniform(0.5, 2), k=rng.uniform(0.5, 4))
    uk = SyncLaw(system, c=closed.c, k=closed.k, solver='uk')
    for _ in range(5):
        t = rng.uniform(0, 100)
        a = system.unconstrained_accel(t, q, v)
        A, b = closed.constraint_matrices(t, q, v)
        u_closed, u_uk = closed(t, q, v), uk(t, q, v)
        scale = np.abs(a).max() + np.abs(b).max()
        assert np.abs(u_closed - u_uk).max() <= 64 * EPS * scale
        assert u_closed[0] == 0.0 and abs(u_uk[0]) <= 64 * EPS * scale
        # A^{-1} = A, and the constrained acceleration meets A q'' = b
        np.testing.assert_array_equal(A @ A, np.eye(system.n))
        assert np.abs(A @ (a + u_closed) - b).max() <= 64 * EPS * scale
        q = q + rng.normal(0, 0.05, q.size)


def test_constraint_rows_are_those_of_the_spec():
    system, q, v, _ = random_system(0, 'sleeping')
    law = SyncLaw(system, c=1.0, k=2.0)
    A, b = law.constraint_matrices(0.4, q, v)
    expected_A = np.eye(5)
    expected_A[1:, 0] = 1.0
    expected_A[1:, 1:] = -np.eye(4)
    np.testing.assert_array_equal(A, expected_A)
    e, e_dot = law.constraint_error(q, v)
    np.testing.assert_array_equal(e, q[0] - q[1:])
    np.testing.assert_allclose(b[1:], -1.0 * e_dot - 2.0 * e, rtol=1e-15)
    assert b[0] == system.unconstrained_accel(0.4, q, v)[0]
    np.testing.assert_array_equal(law.torques(0.4, q, v), system.inertia * law(0.4, q, v))


@pytest.mark.parametrize('solver', ['closed_form', 'uk'])
def test_identical_master_and_slaves_need_no_control(solver):
    row = [10.5, 1, 0.5, 0.02, 38.7, 2.2, 1.3]
    master = Gyros.from_sets('sleeping', [row])
    slaves = Gyros.from_sets('sleeping', [row] * 3)
    coupling = Coupling.chain(3, ['toda', 'sine'], [[1.5, 0.05], [2.0]])
    system = GyroSystem(master, slaves, coupling)
    law = SyncLaw(system, solver=solver)
    q0 = np.full(4, -1.0)
    v0 = np.full(4, 0.5)
    peak = []

    def accel(t, q, v):
        u = law(t, q, v)
        peak.append(np.abs(u).max())
        return system.accel(t, q, v, u)

    horizon = 10.0 if solver == 'closed_form' else 4.0  # the SVD path is slower
    traj = integrate(accel, (0.0, horizon), q0, v0, rtol=1e-9, atol=1e-12, record_period=1.0)
    scale = np.abs(system.unconstrained_accel(0.0, q0, v0)).max()
    assert max(peak) <= 64 * EPS * scale
    # and the gyros move (a trivial zero would be no test)
    assert np.ptp(traj.q[:, 0]) > 0.5


def rk4_error_propagator(dt, c, k):
    """The RK4 step of the linear error ODE x' = L x, x = (e, e'), as a matrix."""
    L = np.array([[0.0, 1.0], [-k, -c]])
    hL = dt * L
    eye = np.eye(2)
    return eye + hL + hL @ hL / 2 + hL @ hL @ hL / 6 + hL @ hL @ hL @ hL / 24


@pytest.mark.parametrize('form', ['sleeping', 'non_sleeping'])
def test_error_follows_e_dd_plus_c_e_d_plus_k_e_exactly(form):
    system, q0, v0, _ = random_system(7, form)
    law = SyncLaw(system, c=1.0, k=2.0)
    dt, horizon = 0.01, 10.0
    traj = integrate(
        lambda t, q, v: system.accel(t, q, v, law(t, q, v)),
        (0.0, horizon),
        q0,
        v0,
        method='rk4',
        dt=dt,
        record_period=0.5,
    )
    e0, e0_dot = law.constraint_error(q0, v0)
    e_sim = traj.q[:, :1] - traj.q[:, 1:]
    e_sim_dot = traj.v[:, :1] - traj.v[:, 1:]
    # an RK4 step of the whole system is the RK4 step of the linear error ODE: the same
    # numbers up to round-off, whatever the gyros and couplings do
    step = rk4_error_propagator(dt, 1.0, 2.0)
    per_sample = np.linalg.matrix_power(step, round(0.5 / dt))
    state = np.vstack((e0, e0_dot))
    rk4 = []
    for _ in traj.t:
        rk4.append(state[0].copy())
        state = per_sample @ state
    rk4 = np.array(rk4)
    # round-off: each of the 1000 steps adds about eps |a| dt to e'
    accel_scale = max(
        np.abs(system.unconstrained_accel(t, q, v)).max()
        for t, q, v in zip(traj.t, traj.q, traj.v, strict=True)
    )
    assert np.abs(e_sim - rk4).max() < 1e4 * EPS * accel_scale * dt
    # ... and close to the exact solution of spec §3.5 (RK4 truncation only)
    e_exact, e_exact_dot = law.analytic_error(traj.t, e0, e0_dot)
    assert np.abs(e_sim - e_exact).max() < 1e-8
    assert np.abs(e_sim_dot - e_exact_dot).max() < 1e-8
    # the gyros themselves are far from trivial
    assert np.abs(e0).max() > 0.3


def test_error_follows_the_analytic_solution_with_dop853():
    system, q0, v0, _ = random_system(8, 'sleeping')
    law = SyncLaw(system, c=1.0, k=2.0)
    traj = integrate(
        lambda t, q, v: system.accel(t, q, v, law(t, q, v)),
        (0.0, 8.0),
        q0,
        v0,
        rtol=1e-12,
        atol=1e-14,
        record_period=0.25,
    )
    e0, e0_dot = law.constraint_error(q0, v0)
    e_exact, _ = law.analytic_error(traj.t, e0, e0_dot)
    assert np.abs(traj.q[:, :1] - traj.q[:, 1:] - e_exact).max() < 1e-9


@pytest.mark.parametrize(('c', 'k'), [(1.0, 2.0), (3.0, 1.0), (2.0, 1.0)])
def test_error_solution_solves_its_ode(c, k):
    e0 = np.array([0.5, -1.0, 0.0])
    e0_dot = np.array([-1.5, 0.3, 0.7])
    e, e_dot = error_solution(0.0, e0, e0_dot, c, k)
    np.testing.assert_allclose(e, e0, atol=1e-15)
    np.testing.assert_allclose(e_dot, e0_dot, atol=1e-15)
    t = np.linspace(0.1, 8, 40)
    h = 1e-4
    e_m, _ = error_solution(t - h, e0, e0_dot, c, k)
    e_c, e_c_dot = error_solution(t, e0, e0_dot, c, k)
    e_p, _ = error_solution(t + h, e0, e0_dot, c, k)
    np.testing.assert_allclose((e_p - e_m) / (2 * h), e_c_dot, atol=1e-8)
    residual = (e_p - 2 * e_c + e_m) / h**2 + c * e_c_dot + k * e_c
    assert np.abs(residual).max() < 1e-6


def test_spec_error_at_10_s():
    # spec §5.5, Ex. 3 row (slave 2 starts on the master)
    e0 = np.array([0.5, 0.0, 0.0, 0.5])
    e0_dot = np.array([-1.5, 0.0, 0.5, -1.0])
    e, _ = error_solution(10.0, e0, e0_dot)
    np.testing.assert_allclose(np.abs(e), [0.001259, 0, 0.001566, 0.000307], atol=1e-6)


@pytest.mark.parametrize('form', ['sleeping', 'non_sleeping'])
def test_closed_loop_jacobian_matches_finite_differences(form):
    system, q, v, _ = random_system(2, form)
    law = SyncLaw(system, c=1.3, k=2.2)

    def closed(t, q, v):
        return system.accel(t, q, v, law(t, q, v))

    analytic = law.closed_loop_jacobian(0.8, q, v)
    numeric = finite_difference_jacobian(closed, 0.8, q, v)
    scale = np.abs(closed(0.8, q, v)).max() + np.abs(analytic[0]).max()
    for got, expected in zip(analytic, numeric, strict=True):
        np.testing.assert_allclose(got, expected, atol=1e-7 * scale)


@pytest.mark.parametrize(
    ('kwargs', 'match'),
    [
        ({'c': 0.0}, r'`control.c` must be a finite number > 0'),
        ({'k': -2.0}, r'`control.k` must be a finite number > 0'),
        ({'c': np.nan}, r'`control.c`'),
        ({'solver': 'newton'}, r'`control.solver` must be one of closed_form, uk'),
    ],
)
def test_bad_gains_are_one_line_errors(kwargs, match):
    system, _, _, _ = random_system(0, 'sleeping')
    with pytest.raises(ValueError, match=match) as info:
        SyncLaw(system, **kwargs)
    assert '\n' not in str(info.value)

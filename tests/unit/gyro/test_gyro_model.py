"""Gyro model: the equation of spec §3.1 (identity, symmetry, barrier), the analytic
Jacobian, the energy-like function, singularity reporting and parameter validation."""

import math

from gyro_helpers import finite_difference_jacobian, random_gyros, random_system
import numpy as np
from oracles import gyro_equations as oracle
import pytest

from ucm_dynamics.gyro import Coupling, Gyros, GyroSingularity, GyroSystem
from ucm_dynamics.gyro.model import GyroGroup
from ucm_dynamics.integrators import integrate

EPS = np.finfo(float).eps


def test_sleeping_term_equals_the_thesis_form_and_is_smooth_at_zero():
    gyros = Gyros.from_sets('sleeping', [[10.5, 1, 0.5, 0.02, 38.7, 2.2, 1]] * 200)
    theta = np.linspace(-3.0, 3.0, 200)
    theta[np.abs(theta) < 1e-3] = 0.3
    thesis = 10.5**2 * (1 - np.cos(theta)) ** 2 / np.sin(theta) ** 3
    np.testing.assert_allclose(gyros.gyroscopic(theta), thesis, rtol=1e-11)
    small = np.full(200, 1e-8)
    # G ≈ α^2 θ / 4 near 0 (where the thesis form is 0/0)
    np.testing.assert_allclose(gyros.gyroscopic(small), 10.5**2 * small / 4, rtol=1e-12)
    assert np.all(np.isfinite(gyros.gyroscopic(np.zeros(200))))


def test_non_sleeping_barrier_near_zero():
    # -α^2 (p_φ - p_ψ)^2 / θ^3 as θ -> 0+: repulsive (θ'' -> +∞)
    alpha, p_phi, p_psi = 2.5, 1.5, 2.5
    gyros = Gyros.from_sets('non_sleeping', [[alpha, 1.5, 0.45, 0.045, 35, 3, p_phi, p_psi]])
    for theta in (1e-3, 1e-4):
        expected = -(alpha**2) * (p_phi - p_psi) ** 2 / theta**3
        assert gyros.gyroscopic(np.array([theta]))[0] == pytest.approx(expected, rel=3 * theta)
    assert free(gyros).accel(0.0, np.array([1e-3]), np.array([0.0]))[0] > 1e8


def free(gyros):
    """The gyros uncoupled, as a group (`GyroGroup.accel` is ``F^gyro``)."""
    return GyroGroup(gyros, Coupling.none(gyros.count), tuple(f'g{i}' for i in range(gyros.count)))


@pytest.mark.parametrize('form', ['sleeping', 'non_sleeping'])
def test_gyro_equation_is_odd(form):
    rng = np.random.default_rng(1)
    gyros = random_gyros(rng, form, 50)
    theta = rng.uniform(0.2, 2.9, 50) * rng.choice([-1, 1], 50)
    rate = rng.uniform(-3, 3, 50)
    for t in (0.0, 0.37, 12.9):
        forward = free(gyros).accel(t, theta, rate)
        assert np.array_equal(free(gyros).accel(t, -theta, -rate), -forward)


def test_system_with_odd_couplings_is_odd():
    rng = np.random.default_rng(2)
    master = random_gyros(rng, 'sleeping', 1)
    slaves = random_gyros(rng, 'sleeping', 4)
    coupling = Coupling.chain(4, ['sine', 'linear', 'linear_cubic'], [[2.0], [0.5], [0.8, 0.4]])
    system = GyroSystem(master, slaves, coupling)
    q = rng.uniform(-1.4, 1.4, 5)
    v = rng.uniform(-2, 2, 5)
    np.testing.assert_allclose(system.accel(3.1, -q, -v), -system.accel(3.1, q, v), rtol=1e-15)


@pytest.mark.parametrize('form', ['sleeping', 'non_sleeping'])
@pytest.mark.parametrize('seed', range(3))
def test_jacobian_matches_finite_differences(form, seed):
    system, q, v, _ = random_system(seed, form)
    t = 1.7 + seed
    analytic = system.jacobian(t, q, v)
    numeric = finite_difference_jacobian(system.accel, t, q, v)
    scale = np.abs(system.accel(t, q, v)).max() + np.abs(analytic[0]).max()
    # central differences: truncation h^2 |a'''| ~ 1e-10, round-off eps |a| / h ~ 1e-8 |a|
    for got, expected in zip(analytic, numeric, strict=True):
        np.testing.assert_allclose(got, expected, atol=1e-7 * scale)
    # structure: the master row has its diagonal entry only, dv is diagonal
    dq, dv, _ = analytic
    assert np.count_nonzero(dq[0, 1:]) == 0 and np.count_nonzero(dq[1:, 0]) == 0
    assert np.count_nonzero(dv - np.diag(np.diag(dv))) == 0


@pytest.mark.parametrize('form', ['sleeping', 'non_sleeping'])
def test_gyroscopic_slope_matches_finite_differences_over_the_range(form):
    rng = np.random.default_rng(5)
    gyros = random_gyros(rng, form, 1)
    theta = np.linspace(0.05, 3.05, 61) if form == 'non_sleeping' else np.linspace(-3, 3, 61)
    h = 1e-6
    numeric = (gyros.gyroscopic(theta + h) - gyros.gyroscopic(theta - h)) / (2 * h)
    slope = oracle.gyroscopic_slope(gyros, theta)
    np.testing.assert_allclose(slope, numeric, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(
        gyros.gyroscopic(theta), oracle.gyroscopic(gyros, theta), rtol=1e-13
    )


@pytest.mark.parametrize('form', ['sleeping', 'non_sleeping'])
@pytest.mark.parametrize('seed', range(3))
def test_accel_and_jacobian_equal_the_numpy_oracle(form, seed):
    """The compiled equations (`gyro.dynamics`, what every path of the plant runs) equal
    the numpy transcription of spec §3.1-3.3 to round-off."""
    system, q, v, _ = random_system(seed, form)
    t = 0.9 + seed
    group = system.group
    expected = oracle.group_accel(group, t, q, v)
    scale = np.abs(expected).max()
    np.testing.assert_allclose(system.accel(t, q, v), expected, rtol=1e-12, atol=1e-13 * scale)
    for got, want in zip(
        system.jacobian(t, q, v), oracle.group_jacobian(group, t, q, v), strict=True
    ):
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12 * np.abs(want).max())


@pytest.mark.parametrize('form', ['sleeping', 'non_sleeping'])
def test_potential_is_the_conservative_part(form):
    rng = np.random.default_rng(6)
    gyros = random_gyros(rng, form, 1)
    theta = np.linspace(0.2, 2.9, 28)
    h = 1e-6
    dU = (gyros.potential(theta + h) - gyros.potential(theta - h)) / (2 * h)
    # θ'' = -U'(θ) when c = e = f = 0
    np.testing.assert_allclose(dU, gyros.gyroscopic(theta) - gyros.beta * np.sin(theta), rtol=1e-7)


@pytest.mark.parametrize('form', ['sleeping', 'non_sleeping'])
def test_power_is_the_rate_of_the_energy(form):
    system, q, v, rng = random_system(3, form)
    u = rng.uniform(-5, 5, system.n)
    t = 0.9
    a = system.accel(t, q, v, u)
    h = 1e-7
    # dE/dt along (q', q'') by a central difference of E(q + s q', q' + s q'')
    rate = (system.energy(q + h * v, v + h * a) - system.energy(q - h * v, v - h * a)) / (2 * h)
    assert rate == pytest.approx(system.power(t, q, v, u), rel=1e-6, abs=1e-6)
    energies = system.energies(q, v)
    assert energies['total'] == pytest.approx(system.energy(q, v), rel=1e-14)


@pytest.mark.parametrize('form', ['sleeping', 'non_sleeping'])
def test_undamped_unforced_coupled_system_conserves_its_energy(form):
    system, q, v, _ = random_system(4, form, damped=False)
    v = 0.5 * v
    traj = integrate(
        lambda t, q, v: system.accel(t, q, v),
        (0.0, 4.0),
        q,
        v,
        rtol=1e-11,
        atol=1e-13,
        record_period=0.5,
    )
    energy = np.array([system.energy(a, b) for a, b in zip(traj.q, traj.v, strict=True)])
    assert np.abs(energy - energy[0]).max() < 1e-8 * abs(energy[0])
    # the energy is exchanged, not frozen: the gyros move and the coupling works
    assert np.abs(traj.q[-1] - q).max() > 0.1
    kinetic = [system.energies(a, b)['kinetic'] for a, b in zip(traj.q, traj.v, strict=True)]
    assert np.ptp(kinetic) > 0.1 * abs(energy[0])


def test_state_at_a_singularity_is_reported_with_gyro_time_and_value():
    # non-sleeping at θ = 0: sin θ = 0 exactly, the acceleration is not finite
    system, q, v, _ = random_system(0, 'non_sleeping')
    q = q.copy()
    q[2] = 0.0
    with pytest.raises(
        GyroSingularity,
        match=r'^gyro `slave2` reached θ = 0 rad at t = 4.5 s: the non_sleeping equations are '
        r'singular at θ = 0 and θ = ±π$',
    ) as info:
        system.accel(4.5, q, v)
    assert (info.value.gyro, info.value.t, info.value.theta) == ('slave2', 4.5, 0.0)
    assert isinstance(info.value, FloatingPointError)
    with pytest.raises(GyroSingularity, match='`slave2`'):
        system.jacobian(4.5, q, v)
    # sleeping at θ = π: cos(π/2) is 6e-17 in floats, so the term is huge but finite; the
    # trajectory guard is what reports it
    sleeping, q, v, _ = random_system(0, 'sleeping')
    q = q.copy()
    q[0] = math.pi
    with pytest.raises(GyroSingularity, match=r'gyro `master` reached θ = 3.14159265\d* rad'):
        sleeping.guard(np.zeros(sleeping.n))(2.0, q)


def test_guard_reports_a_trajectory_that_leaves_its_interval():
    system, q, _, _ = random_system(1, 'non_sleeping')
    guard = system.guard(q)
    guard(0.0, q)  # fine
    crossed = q.copy()
    crossed[3] = -1e-3  # jumped across the θ = 0 barrier
    with pytest.raises(GyroSingularity, match=r'gyro `slave3` reached θ = -0.001 rad at t = 7'):
        guard(7.0, crossed)
    crossed[3] = np.nan
    assert guard.violation(crossed) == 3


@pytest.mark.parametrize(
    ('form', 'index', 'theta', 'match'),
    [
        ('sleeping', 0, math.pi, '`q0` of gyro `master`: θ0 = 3.14'),
        ('sleeping', 2, -4.0, '`q0` of gyro `slave2`: θ0 = -4.0 is at a singularity'),
        ('non_sleeping', 1, 0.0, '`q0` of gyro `slave1`: θ0 = 0.0 is at a singularity'),
        ('non_sleeping', 4, math.pi, 'allowed: 0 < |θ0| < π'),
        ('non_sleeping', 3, -0.5, 'other side of θ = 0 from the master'),
    ],
)
def test_initial_state_at_a_singularity_is_refused(form, index, theta, match):
    system, q, v, _ = random_system(0, form)
    q = q.copy()
    q[index] = theta
    with pytest.raises(ValueError, match=match):
        system.check_initial(q, v)


def test_non_sleeping_run_may_start_on_the_negative_side():
    system, q, v, _ = random_system(0, 'non_sleeping')
    system.check_initial(-q, -v)
    guard = system.guard(-q)
    assert np.all(guard.hi == 0.0) and np.all(guard.lo == -math.pi)


@pytest.mark.parametrize(
    ('form', 'row', 'match'),
    [
        ('sleeping', [10, 1, 0.5, 0.05, 35.5, 2], 'must hold 7 values'),
        ('sleeping', [10, 1, 0.5, 0.05, 35.5, 2, 1, 3], 'must hold 7 values'),
        ('non_sleeping', [1, 1, 0.5, 0.05, 35.5, 2, 1], r'must hold 8 values \{alpha, beta'),
        ('sleeping', [10, 1, 0.5, 0.05, 35.5, 2, 0.0], 'I must be > 0'),
        ('non_sleeping', [0.0, 1, 0.5, 0.05, 35.5, 2, 1, 2], 'alpha = 1/I must be > 0'),
        ('sleeping', [10, 1, -0.5, 0.05, 35.5, 2, 1], 'damping c must be >= 0'),
        ('sleeping', [10, 1, 0.5, np.inf, 35.5, 2, 1], 'must be finite'),
        ('sleeping', 'abc', 'must be a list of 7 numbers'),
    ],
)
def test_bad_parameter_sets_are_one_line_errors(form, row, match):
    with pytest.raises(ValueError, match=match) as info:
        Gyros.from_sets(form, [row], name='gyros.slaves.params', labels=['slave1'])
    assert '\n' not in str(info.value)
    assert str(info.value).startswith('`gyros.slaves.params` of `slave1`')


def test_system_structure_is_checked():
    rng = np.random.default_rng(0)
    sleeping = random_gyros(rng, 'sleeping', 3)
    with pytest.raises(ValueError, match='`master` must be one gyro'):
        GyroSystem(sleeping, sleeping, Coupling.none(3))
    with pytest.raises(ValueError, match='`form` must be the same'):
        GyroSystem(sleeping.take([0]), random_gyros(rng, 'non_sleeping', 3), Coupling.none(3))
    with pytest.raises(ValueError, match='`coupling` is over 2 slaves'):
        GyroSystem(sleeping.take([0]), sleeping, Coupling.none(2))
    with pytest.raises(ValueError, match='`form` must be one of'):
        Gyros.from_sets('awake', [[1] * 7])


def test_parameter_sets_round_trip_and_inertia_of_each_form():
    rows = [[2.5, 1.5, 0.45, 0.045, 35, 3, 1.5, 2.5], [1.35, 1.1, 0.44, 0.044, 36.1, 3, 1.9, 2.1]]
    gyros = Gyros.from_sets('non_sleeping', rows)
    assert gyros.parameter_sets() == rows
    np.testing.assert_array_equal(gyros.inertia, [1 / 2.5, 1 / 1.35])
    sleeping = Gyros.from_sets('sleeping', [[10, 1, 0.5, 0.05, 35.5, 2, 2]])
    assert sleeping.inertia[0] == 2 and sleeping.p_phi[0] == sleeping.p_psi[0] == 20
    system = GyroSystem(sleeping, sleeping, Coupling.none(1))
    np.testing.assert_array_equal(system.torques([0.0, 3.0]), [0.0, 6.0])
    assert system.names == ('master', 'slave1')
    assert system.actuated.tolist() == [1]

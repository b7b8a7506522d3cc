"""Lyapunov spectra (spec §3.7, §5.4): the divergence-sum identity, the τ exponent, the
compiled and scipy backends, the closed-loop spectrum, and the masters of Tables 4.1-4.3."""

from gyro_helpers import parts
import numpy as np
import pytest

from ucm_dynamics import lyapunov
from ucm_dynamics.gyro import ClosedLoop, Coupling, GyroSystem, SyncLaw
from ucm_dynamics.gyro.compiled import variational_kernels


def example(name):
    system, q0, v0, law, _, _ = parts(name)
    return system, q0, v0, law


def compiled_spectrum(group, q0, v0, duration, **options):
    """The spectrum on the compiled variational system of `group`."""
    variational = variational_kernels(group, q0)
    return lyapunov.spectrum(group, q0, v0, duration, variational=variational, **options)


@pytest.fixture(scope='module')
def master_spectra():
    """The three masters over the thesis's protocol: T = 1000 s, Δt = 1 s, rtol 1e-9,
    atol 1e-13 (compiled backend, 1-4 s each)."""
    out = {}
    for name in ('gyro_ex1_sine_chain', 'gyro_ex2_incidence', 'gyro_ex3_toda_nonsleeping'):
        system, q0, v0, _ = example(name)
        out[name] = compiled_spectrum(system.master_group(), q0[:1], v0[:1], 1000.0)
    return out


def test_sum_equals_the_mean_divergence_and_tau_gives_zero(master_spectra):
    for result in master_spectra.values():
        assert result.backend == 'compiled'
        # Liouville: Σλ = <tr J>, independent of the QR; integration error only
        assert result.divergence_error < 1e-8
        assert abs(result.tau_exponent) < 1e-12
        assert result.history.shape == (1000, 3)
        np.testing.assert_array_equal(result.history[-1], result.exponents)


def test_table_4_1_master_matches_the_thesis(master_spectra):
    result = master_spectra['gyro_ex1_sine_chain']
    # spec §5.4: {-0.179871, -0.500034} (our protocol), thesis {-0.179707, -0.500232}
    np.testing.assert_allclose(result.exponents[:2], [-0.179871, -0.500034], atol=1e-4)
    np.testing.assert_allclose(result.exponents[:2], [-0.179707, -0.500232], atol=1e-3)
    # the sum depends on the trajectory only: -c - 3 e <θ'^2>
    assert result.sum == pytest.approx(-0.679905, abs=1e-5)


def test_table_4_2_master_is_chaotic(master_spectra):
    lam1, lam2 = master_spectra['gyro_ex2_incidence'].exponents[:2]
    # chaotic: only the statistics reproduce (spec §5.4: 0.2028 ± 0.0045, -0.8993 ± 0.0068)
    assert 0.185 < lam1 < 0.225 and -0.92 < lam2 < -0.88


def test_table_4_3_master_is_periodic(master_spectra):
    lam1, lam2 = master_spectra['gyro_ex3_toda_nonsleeping'].exponents[:2]
    # a complex Floquet pair: both negative and about equal; spec §5.4 measured
    # {-0.5427, -0.5453}; the thesis's {-0.2234, -0.2268} is not reproducible (§4 #17)
    assert lam1 < 0 and lam2 < 0 and abs(lam1 - lam2) < 0.01
    np.testing.assert_allclose([lam1, lam2], [-0.5427, -0.5453], atol=1e-3)


def test_compiled_and_scipy_backends_agree():
    system, q0, v0, _ = example('gyro_ex3_toda_nonsleeping')
    group = system.slave_group()
    runs = [
        compiled_spectrum(group, q0[1:], v0[1:], 3.0, backend=backend)
        for backend in ('compiled', 'scipy')
    ]
    assert [r.backend for r in runs] == ['compiled', 'scipy']
    np.testing.assert_allclose(runs[0].exponents, runs[1].exponents, atol=1e-7)
    assert runs[0].divergence_mean == pytest.approx(runs[1].divergence_mean, abs=1e-9)


def test_closed_loop_spectrum_is_the_master_plus_the_error_dynamics():
    system, q0, v0, _ = example('gyro_ex1_sine_chain')
    # master + one slave; the closed loop is block triangular (the master is free)
    pair = GyroSystem(system.master, system.slaves.take([0]), Coupling.none(1))
    law = SyncLaw(pair, c=1.0, k=2.0)
    q, v = q0[:2], v0[:2]
    # basis: slave columns first, so the QR separates the blocks exactly
    basis = np.eye(5)[:, [1, 3, 0, 2, 4]]
    duration, tolerances = 20.0, {'rtol': 1e-11, 'atol': 1e-14}
    closed = lyapunov.spectrum(ClosedLoop(law), q, v, duration, initial_basis=basis, **tolerances)
    master = compiled_spectrum(pair.master_group(), q[:1], v[:1], duration, **tolerances)
    assert closed.backend == 'scipy'
    # the error block e'' + e' + 2e = 0: eigenvalues -1/2 ± i √7/2, sum exactly -c (up to
    # the integration error, steps x tolerance: ~1e-6 at rtol 1e-9, hence rtol 1e-11)
    assert closed.exponents[0] + closed.exponents[1] == pytest.approx(-1.0, abs=1e-9)
    np.testing.assert_allclose(closed.exponents[:2], -0.5, atol=0.05)
    # the master block: the master's own spectrum
    np.testing.assert_allclose(closed.exponents[2:4], master.exponents[:2], atol=1e-7)
    assert closed.divergence_error < 1e-8


def test_bad_arguments_are_one_line_errors():
    system, q0, v0, _ = example('gyro_ex1_sine_chain')
    group = system.master_group()
    with pytest.raises(ValueError, match='`duration` must be a multiple of `qr_period`'):
        lyapunov.spectrum(group, q0[:1], v0[:1], 10.5)
    with pytest.raises(ValueError, match='`qr_period` must be positive'):
        lyapunov.spectrum(group, q0[:1], v0[:1], 10.0, 0.0)
    with pytest.raises(ValueError, match='`backend` compiled needs'):
        lyapunov.spectrum(ClosedLoop(SyncLaw(system)), q0, v0, 1.0, backend='compiled')
    with pytest.raises(ValueError, match='`initial_basis` must be an orthonormal'):
        lyapunov.spectrum(group, q0[:1], v0[:1], 1.0, initial_basis=np.ones((3, 3)))


#: reconstructed thesis slave spectra without the τ zeros (spec §3.7)
THESIS_SLAVES = {
    'gyro_ex1_sine_chain': [
        0.121455,
        0.066865,
        -0.039699,
        -0.253232,
        -0.568669,
        -0.645423,
        -0.728986,
        -0.777867,
    ],
    'gyro_ex2_incidence': [
        0.08267,
        0.05103,
        0.00752,
        -0.07520,
        -0.42477,
        -0.48301,
        -0.52319,
        -0.64614,
        -0.72396,
        -0.78758,
    ],
    'gyro_ex3_toda_nonsleeping': [
        0.107805,
        0.015994,
        -0.121534,
        -0.634956,
        -1.390733,
        -1.850994,
        -1.881298,
        -1.976043,
    ],
}


def slave_spectrum(name):
    system, q0, v0, _ = example(name)
    return compiled_spectrum(system.slave_group(), q0[1:], v0[1:], 1000.0)


def check_slaves(result, name, tolerance):
    assert result.divergence_error < 1e-8 and abs(result.tau_exponent) < 1e-12
    np.testing.assert_allclose(result.state_exponents, THESIS_SLAVES[name], atol=tolerance)


def test_table_4_1_slaves_are_chaotic_as_in_the_thesis():
    result = slave_spectrum('gyro_ex1_sine_chain')
    # the spec's tolerance for a chaotic finite-time spectrum: each exponent ± 0.04
    check_slaves(result, 'gyro_ex1_sine_chain', 0.04)
    assert np.count_nonzero(result.state_exponents > 0) == 2


@pytest.mark.slow
def test_table_4_2_slaves_are_chaotic_as_in_the_thesis():
    result = slave_spectrum('gyro_ex2_incidence')
    check_slaves(result, 'gyro_ex2_incidence', 0.03)
    assert np.count_nonzero(result.state_exponents > 0.01) == 2


@pytest.mark.slow
def test_table_4_3_slaves_match_the_thesis_within_the_chaotic_spread():
    result = slave_spectrum('gyro_ex3_toda_nonsleeping')
    check_slaves(result, 'gyro_ex3_toda_nonsleeping', 0.04)
    # one clearly positive exponent; the second is near zero (thesis +0.016, here about
    # -0.01 over an ensemble of starts: see docs/gyros.md)
    assert result.state_exponents[0] > 0.05 and abs(result.state_exponents[1]) < 0.04

"""Largest stable Verlet step (spec §15): eigen-estimate, validation, and that Verlet
really blows up just above the limit (runs of the ``beam_8_verlet`` scenario)."""

import dataclasses

import numpy as np
import pytest
from scenario_runs import load, run

from ucm_dynamics.beam import BeamModel, diagnostics, stability
from ucm_dynamics.beam.control import BeamInstabilityError
from ucm_dynamics.scenarios import ScenarioError


def test_coloured_stiffness_equals_column_by_column_differences():
    model = BeamModel.from_params(n_elements=4, clamp='partial', material='yeoh')
    rng = np.random.default_rng(50)
    f = model.initial_state()[0] + 1e-3 * rng.standard_normal(model.n_free)
    K = stability.tangent_stiffness(model, f)
    h = 1e-6
    K_plain = np.empty_like(K)
    for j in range(model.n_free):
        d = np.zeros(model.n_free)
        d[j] = h
        K_plain[:, j] = (model.elastic_force(f + d) - model.elastic_force(f - d)) / (2 * h)
    np.testing.assert_allclose(K, 0.5 * (K_plain + K_plain.T), rtol=0, atol=1e-7 * np.abs(K).max())
    assert np.abs(K_plain - K_plain.T).max() < 1e-6 * np.abs(K).max()  # a true Hessian


@pytest.mark.parametrize(('n_elements', 'expected'), [(8, 3.39e-6), (30, 2.74e-6)])  # spec §15
def test_stable_verlet_steps_match_the_spec(n_elements, expected):
    model = BeamModel.from_params(n_elements=n_elements)
    assert stability.stable_step(model) == pytest.approx(expected, rel=0.01)
    assert stability.stable_step(model, 'rk4') == pytest.approx(expected * np.sqrt(2), rel=0.01)


@pytest.mark.parametrize(
    ('n_elements', 'verlet', 'rk4'), [(5, 3.422e-6, 4.839e-6), (60, 1.692e-6, 2.392e-6)]
)
def test_stable_steps_of_the_docs_table(n_elements, verlet, rk4):
    # docs/beam.md "Largest stable Verlet step", printed to 4 digits: rel 5e-4 is half a unit
    # of the 4th digit (for a mantissa of 1); the thesis's 60-element "largest" step is 1.6e-6 s
    model = BeamModel.from_params(n_elements=n_elements)
    assert stability.stable_step(model) == pytest.approx(verlet, rel=5e-4)
    assert stability.stable_step(model, 'rk4') == pytest.approx(rk4, rel=5e-4)


def test_first_frequency_of_the_locked_five_element_beam():
    model = BeamModel.from_params(n_elements=5, integration='full')
    omega = stability.frequencies(model, count=1)[0]
    assert omega / (2 * np.pi) == pytest.approx(4.45, abs=0.01)
    sri = BeamModel.from_params(n_elements=5, integration='sri')
    assert stability.frequencies(sri, count=1)[0] / (2 * np.pi) == pytest.approx(0.228, abs=0.002)


def test_verlet_is_stable_below_and_unstable_above_the_estimate():
    short = {'run.duration': 0.01}
    limit = stability.stable_step(load('beam_8_verlet', short).model)
    below = run('beam_8_verlet', {**short, 'integrator.dt': 0.97 * limit})
    tip_below = diagnostics.tip_position(below.model, below.q[-1])
    assert np.all(np.isfinite(below.q)) and abs(tip_below[2]) < 0.01
    # the scenario refuses a step above the limit (next test): the step goes in after the
    # check, and the run's instability guard (or the overflow) says it blew up
    sc = load('beam_8_verlet', short)
    unstable = dataclasses.replace(
        sc, integrator=dataclasses.replace(sc.integrator, dt=1.03 * limit)
    )
    with np.errstate(all='ignore'):  # the unstable run overflows on purpose
        try:
            above = run(unstable)
        except BeamInstabilityError:
            return
    assert not np.all(np.isfinite(above.q)) or np.abs(above.q[-1]).max() > 1e3


def test_step_above_the_limit_is_refused_with_the_limit_in_the_message():
    model = BeamModel.from_params(n_elements=8)
    match = r'`integrator\.dt` = 4e-06 s is above .* 3\.389e-06 s'
    with pytest.raises(ScenarioError, match=match) as info:
        load('beam_8_verlet', {'integrator.dt': 4e-6})
    assert '\n' not in str(info.value)
    with pytest.warns(RuntimeWarning, match='3.389e-06'):
        stability.check_time_step(model, 4e-6, 'verlet', action='warn')
    assert stability.check_time_step(model, 4e-6, 'rk4') == pytest.approx(4.79e-6, rel=0.01)


@pytest.mark.parametrize(
    ('integration', 'expected'),
    [
        ('full', {'classical': 4.45, 'lower': 3.22, '3253': 1.11}),
        ('sri', {'classical': 0.228, 'lower': 2.75, '3253': 0.219}),
    ],
)
def test_element_ranking_of_the_first_frequency(integration, expected):
    # spec §15: locking severity classical > lower > 3253 under full integration; SRI frees
    # the fully parameterised elements, the x-linear lower-order element stays stiff
    for element, hz in expected.items():
        model = BeamModel.from_params(n_elements=5, element=element, integration=integration)
        first = stability.frequencies(model, count=1)[0] / (2 * np.pi)
        assert first == pytest.approx(hz, rel=0.01), element


def test_sri_bending_frequency_is_euler_bernoulli_with_four_thirds_mu():
    # spec §15: SRI bends with E = 4μ/3; cantilever f1 = (1.8751²/2π) √(EI / (ρ A L⁴))
    model = BeamModel.from_params(n_elements=30)
    p = model.params
    E = 4 * (2 * p.material.mu10) / 3
    I = p.width * p.height**3 / 12
    rho_A = p.density * p.width * p.height
    f_eb = 1.87510407**2 / (2 * np.pi) * np.sqrt(E * I / (rho_A * p.length**4))
    first = stability.frequencies(model, count=1)[0] / (2 * np.pi)
    assert f_eb == pytest.approx(0.2267, abs=1e-4)
    assert first == pytest.approx(f_eb, rel=2e-3)


@pytest.mark.parametrize('clamp', ['full', 'partial'])
def test_reduced_integration_leaves_zero_energy_modes_in_the_full_elements(clamp):
    # thesis Tables 5.1–5.3: 1×3×3 is "absurd" (free fall) for classical and 3253, but
    # "promising" for the lower-order element: the linearised beam has a mechanism (ω ≈ 0)
    # in the first two and a genuine first bending frequency in the third
    first = {}
    for element in ('classical', '3253', 'lower'):
        model = BeamModel.from_params(
            n_elements=5, element=element, integration='reduced', clamp=clamp
        )
        first[element] = abs(stability.frequencies(model, count=1)[0]) / (2 * np.pi)
    assert first['classical'] < 0.01 and first['3253'] < 0.01
    assert first['lower'] == pytest.approx(0.48, abs=0.01)

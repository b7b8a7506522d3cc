"""The compiled elastic energy in the beam's energy view and instability monitor.

The model evaluates U_el with ``elastic_compiled.elastic_energy_numba``; the numpy oracle
(``tests/oracles/beam_elastic.py``) is the reference. Checked:

- the two agree to 1e-12 relative on strained states for the three materials and the
  quadratures (full, SRI, reduced), and the classical element the scenarios use;
- the energies a short scenario run records (the plant's energy view) are the reference's,
  to 1e-12 relative above the round-off floor of the reference itself (below);
- the view and the monitor's total energy are the compiled energy, bit for bit.

Round-off floor. The distortional density is μ10 (Ī1 − 3) + μ01 (Ī2 − 3): near the rest
state Ī1 ≈ Ī2 ≈ 3, so each point carries an absolute round-off of a few ulp of 3 μ,
whatever the strain, and the beam's sum one of about eps · 3 (μ10 + μ01) V (V = L b h the
volume; 1.6e-14 J for the thesis beam). The reference itself shows it: at the stress-free
start it gives −4.7e-16 J instead of 0. At the small strains of the first recorded samples
(U ≈ 1e-8 J) that floor is 1e-7 of U, so a relative 1e-12 is asked only above it.
"""

import numpy as np
from oracles import beam_elastic as elastic
import pytest

from ucm_dynamics import scenarios
from ucm_dynamics.beam import BeamModel, materials
from ucm_dynamics.beam.elastic_compiled import elastic_energy_numba
from ucm_dynamics.simulate import simulate_scenario

EPS = np.finfo(float).eps
RTOL = 1e-12
LAWS = {
    'neo_hookean': materials.neo_hookean(),
    'mooney_rivlin': materials.mooney_rivlin(),
    'yeoh': materials.yeoh(),
}


def _floor(model: BeamModel) -> float:
    """4 eps · 3 (μ10 + μ01) V [J]: four roundings of the density near Ī = 3 (see above)."""
    p = model.params
    mu10, mu01 = model.material_params[0], model.material_params[1]
    return 4.0 * EPS * 3.0 * (mu10 + abs(mu01)) * p.length * p.width * p.height


@pytest.mark.parametrize('material', list(LAWS))
@pytest.mark.parametrize('integration', ['sri', 'full', 'reduced'])
def test_model_energy_is_the_reference(material, integration):
    model = BeamModel.from_params(n_elements=6, integration=integration, material=LAWS[material])
    rng = np.random.default_rng(31)
    f0, _ = model.initial_state()
    for size in (1e-3, 1e-2):
        f = f0 + size * rng.standard_normal(f0.shape)
        U_ref = elastic.elastic_energy(model.nodes(f), *model.kernel_args)
        assert U_ref > 1e3 * _floor(model)  # genuinely strained: the relative test bites
        assert abs(model.elastic_energy(f) - U_ref) <= RTOL * U_ref


def _energy_output(sc, t, q, v) -> dict[str, float]:
    """The plant's energy output (`Outputs.energies`) of one sample."""
    named = sc.spec.outputs.energies(sc, np.array([t]), q[None], v[None])
    return {label: float(column[0]) for label, column in named.items()}


@pytest.fixture(scope='module')
def recorded():
    """A short recorded run of each beam scenario layout (SRI 8 and 30 elements, full 5)."""
    runs = {}
    for name in ('beam_8_verlet', 'beam_30_sri', 'beam_5_locking'):
        sc = scenarios.load(name)
        rows = []

        def record(t, q, v, u, rows=rows):
            rows.append((t, np.array(q), np.array(v)))

        simulate_scenario(sc, duration=0.004, recorder=record)
        runs[name] = sc, rows
    return runs


@pytest.mark.parametrize('name', ['beam_8_verlet', 'beam_30_sri', 'beam_5_locking'])
def test_recorded_energies_are_the_reference(recorded, name):
    sc, rows = recorded[name]
    model = sc.model
    assert model.params.backend == 'numba'
    assert len(rows) == 5  # t = 0 … 4 ms
    floor = _floor(model)
    for t, q, v in rows:
        view = _energy_output(sc, t, q, v)
        U_ref = elastic.elastic_energy(model.nodes(q), *model.kernel_args)
        T, V = model.kinetic_energy(v), model.gravitational_energy(q)
        assert abs(view['elastic'] - U_ref) <= RTOL * abs(U_ref) + floor, t
        assert view['kinetic'] == T and view['gravitational'] == V
        assert abs(view['total'] - (T + U_ref + V)) <= RTOL * abs(U_ref) + floor + 4 * EPS * (
            abs(T) + abs(V)
        )
    assert rows[-1][0] == pytest.approx(0.004)
    assert elastic.elastic_energy(model.nodes(rows[-1][1]), *model.kernel_args) > 1e5 * floor


def test_view_and_monitor_use_the_compiled_energy(recorded):
    sc, rows = recorded['beam_30_sri']
    model = sc.model
    t, q, v = rows[-1]
    U = elastic_energy_numba(model.nodes(q), *model.kernel_args)
    U_ref = elastic.elastic_energy(model.nodes(q), *model.kernel_args)
    assert U_ref != U  # the two are told apart here
    assert _energy_output(sc, t, q, v)['elastic'] == U
    # the instability guard (the system's run check) checks T + U_el + V_grav of this model
    assert model.energy(q, v) == model.kinetic_energy(v) + U + model.gravitational_energy(q)
    guard = sc.model.run_check(sc.integrator, sc.record_period, sc.control_period)
    for row in rows:
        guard(*row)
    assert guard._last[2] == model.energy(q, v)

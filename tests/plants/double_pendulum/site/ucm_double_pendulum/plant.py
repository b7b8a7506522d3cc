"""The double pendulum's registry entry (`ucm_dynamics.plants`, entry point ``ucm.plants``).

Coordinates ``shoulder``, ``elbow`` [rad] (`ucm_double_pendulum.model`). Outputs: kinetic,
potential and total energy [J]; the 3-D picture is the two links and masses in the xz-plane.
Analysis: the total energy's largest drift from its first sample.
"""

from __future__ import annotations

import numpy as np

from ucm_double_pendulum.model import DoublePendulum
from ucm_dynamics.analysis import Analysis
from ucm_dynamics.outputs import Outputs
from ucm_dynamics.plants import PlantSpec, names
from ucm_dynamics.scenarios import Scenario, ZeroLaw, integrator_config, reraise_as
from ucm_dynamics.scenarios.schema import INF, Field, plant_schema
from ucm_dynamics.scene import Shape

FIELDS = (
    Field('control.law', 'str', 'none', 'none (the free pendulum)', choices=('none',)),
    Field('pendulum.m1', 'float', 1.0, 'upper mass', 'kg', 0, INF),
    Field('pendulum.m2', 'float', 1.0, 'lower mass', 'kg', 0, INF),
    Field('pendulum.l1', 'float', 1.0, 'upper link length', 'm', 0, INF),
    Field('pendulum.l2', 'float', 1.0, 'lower link length', 'm', 0, INF),
    Field('pendulum.g', 'float', 9.81, 'gravity along -z', 'm/s^2', 0, INF, strict=False),
    Field('initial.q', 'floats', [0.0, 0.0], 'initial joint angles (shoulder, elbow)', 'rad'),
    Field('initial.v', 'floats', [0.0, 0.0], 'initial joint rates', 'rad/s'),
)


def build(data: dict) -> Scenario:
    p = data['pendulum']
    with reraise_as('pendulum'):
        system = DoublePendulum(p['m1'], p['m2'], p['l1'], p['l2'], p['g'])
    q0 = np.broadcast_to(np.asarray(data['initial']['q'], dtype=float), (2,)).copy()
    v0 = np.broadcast_to(np.asarray(data['initial']['v'], dtype=float), (2,)).copy()
    law, actuated = ZeroLaw(2), np.zeros(0, dtype=int)
    return Scenario(
        data, system, q0, v0, law, actuated, integrator_config(data), None, system.names
    )


def energies(scenario: Scenario, t: np.ndarray, q: np.ndarray, v: np.ndarray) -> dict:
    return scenario.model.energies(q, v)


def markers(scenario: Scenario, t: float, q: np.ndarray, v: np.ndarray, u: np.ndarray):
    """The links as arrows from the pivot and the elbow, the masses as spheres."""
    (ex, ez), (tx, tz) = scenario.model.positions(q)
    masses = np.array([[ex, 0.0, ez], [tx, 0.0, tz]])
    links_from = np.array([[0.0, 0.0, 0.0], masses[0]])
    colors = np.array([[0.9, 0.3, 0.2, 0.9], [0.2, 0.45, 1.0, 0.9]])
    return [
        Shape('spheres', 'masses', masses, colors, 0.15),
        Shape('arrows', 'links', links_from, colors, 0.03, masses - links_from),
    ]


def metrics(recording) -> dict:
    """The total energy's largest drift from its first sample [J], relative to the
    largest |V| the pendulum can have (m1 + m2) g l1 + m2 g l2."""
    total = recording.energy['total']
    return {'energy_drift': float(np.max(np.abs(total - total[0])))}


SPEC = PlantSpec(
    name='double_pendulum',
    fields=plant_schema(
        'double_pendulum',
        FIELDS,
        plants=names(),
        integrator__rtol=1e-11,
        run__duration=10.0,
    ),
    build=build,
    node_module='ucm_double_pendulum.node',
    outputs=Outputs(energies=energies, markers=markers),
    analysis=Analysis(
        metrics=metrics,
        summary_labels=(('energy_drift', 'max |H - H0| [J]'),),
        json_keys={'energy_drift': 'energy_drift_J'},
        summary_fields=(),
    ),
)

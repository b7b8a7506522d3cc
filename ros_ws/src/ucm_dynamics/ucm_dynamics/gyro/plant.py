"""The gyroscopes' registry entry (`ucm_dynamics.plants`): build, outputs, fast simulator.

Coordinates ``master``, ``slave1`` ... ``slaveN`` (nutation θ [rad]); M = I, so the control
is in acceleration units and the physical torque is ``I_i F_c,i`` (spec §3.5). Outputs
(`ucm_dynamics.outputs.Outputs`, over a batch of samples):

- plant: energies kinetic, potential, total [J] (`GyroSystem.energies`); the state's effort is
  the applied torque ``I_i u_i`` [N m];
- controller ``sync``: ``/gyros/wrench`` torque.x about slave i's nodal axis, frame
  ``slave<i>``; ``/sync/constraint_error`` e_i = θ_m - θ_i and e_i' per slave.
"""

from __future__ import annotations

import numpy as np

from ucm_dynamics.analysis import Analysis
from ucm_dynamics.gyro import analysis, reproduction
from ucm_dynamics.gyro.scenario import FIELDS, build_parts
from ucm_dynamics.outputs import Outputs, stacked
from ucm_dynamics.plants import ControllerSpec, PlantSpec, names
from ucm_dynamics.scenarios import Scenario, integrator_config, reraise_as
from ucm_dynamics.scenarios.schema import plant_schema
from ucm_dynamics.scene import Shape


def build(data: dict) -> Scenario:
    with reraise_as('gyros'):
        system, q0, v0, law, actuated, coordinate_names = build_parts(data)
    model = system.guarded(q0)
    config = integrator_config(data)
    return Scenario(data, model, q0, v0, law, actuated, config, None, coordinate_names)


def energies(scenario: Scenario, t: np.ndarray, q: np.ndarray, v: np.ndarray):
    """Kinetic, potential, total [J] of k states ``q, v`` (k, n), state by state
    (`GyroSystem.energies`): ``{label: (k,)}``."""
    return stacked([scenario.model.energies(qi, vi) for qi, vi in zip(q, v, strict=True)])


def state_effort(scenario: Scenario, u: np.ndarray) -> np.ndarray:
    """The applied torques ``I_i u_i`` [N m] (the state message's effort), u (k, n)."""
    return scenario.model.torques(u)


def wrenches(scenario: Scenario, u: np.ndarray):
    """torque.x [N m] about each slave's nodal axis, frames ``slave<i>``, for k controls
    ``u`` (k, n): forces and torques (k, actuated, 3)."""
    torques = np.zeros((u.shape[0], scenario.actuated.size, 3))
    torques[..., 0] = scenario.model.torques(u)[:, scenario.actuated]
    return scenario.actuated_names, np.zeros_like(torques), torques


def diagnostics(scenario: Scenario, t: np.ndarray, q: np.ndarray, v: np.ndarray):
    """``constraint_error``: e_i = θ_m - θ_i [rad] and e_i' [rad/s] per slave (spec §3.4),
    (k, slaves) for k states."""
    e, e_dot = q[:, :1] - q[:, 1:], v[:, :1] - v[:, 1:]
    return {'constraint_error': (list(scenario.names[1:]), e, e_dot)}


#: gyro spacing along x and body length in the 3-D picture [m]
MARKER_SPACING, MARKER_LENGTH = 1.5, 1.0


def markers(scenario: Scenario, t: float, q: np.ndarray, v: np.ndarray, u: np.ndarray):
    """Each gyro a cylinder from its support, tilted by its nutation θ from the upward
    vertical in the xz-plane (master red, slaves blue), its spin axis as an arrow."""
    n = q.size
    base = np.zeros((n, 3))
    base[:, 0] = MARKER_SPACING * np.arange(n)
    axis = MARKER_LENGTH * np.stack((np.sin(q), np.zeros(n), np.cos(q)), axis=1)
    colors = np.tile([0.2, 0.45, 1.0, 0.9], (n, 1))
    colors[0] = [0.9, 0.2, 0.2, 0.9]
    return [
        Shape('cylinders', 'bodies', base + 0.5 * axis, colors, 0.25, axis),
        Shape('arrows', 'spin_axes', base, colors, 0.04, 1.2 * axis),
    ]


def frames(scenario: Scenario, q: np.ndarray) -> np.ndarray:
    """The actuated slaves' supports (k, f, 3) [m] of k states q (k, n), as `markers` draws
    them (x = 1.5 m * i, the tail of the spin axis): fixed whatever θ."""
    out = np.zeros((q.shape[0], scenario.actuated.size, 3))
    out[..., 0] = MARKER_SPACING * scenario.actuated
    return out


def lyapunov_systems(scenario: Scenario) -> list:
    """The master and the uncontrolled slave system (spec §3.7, §5.4)."""
    from ucm_dynamics.gyro.compiled import variational_kernels

    system, q0, v0 = scenario.model, scenario.q0, scenario.v0
    parts = [
        ('master', system.master_group(), q0[:1], v0[:1]),
        ('slaves (uncontrolled)', system.slave_group(), q0[1:], v0[1:]),
    ]
    return [(label, g, q, v, variational_kernels(g, q)) for label, g, q, v in parts]


SPEC = PlantSpec(
    name='gyros',
    fields=plant_schema(
        'gyros',
        FIELDS,
        plants=names(),
        integrator__rtol=1e-9,
        integrator__atol=1e-12,
        run__duration=200.0,
    ),
    build=build,
    node_module='ucm_plants.gyros',
    outputs=Outputs(
        energies=energies,
        state_effort=state_effort,
        wrenches=wrenches,
        diagnostics=diagnostics,
        markers=markers,
        frames=frames,
    ),
    controllers={
        'sync': ControllerSpec('sync', 'ucm_controllers.sync', diagnostics=('constraint_error',))
    },
    analysis=Analysis(
        metrics=analysis.metrics,
        summary_labels=analysis.SUMMARY_LABELS,
        json_keys=analysis.JSON_KEYS,
        coordinate_units=analysis.coordinate_units,
        summary_fields=('position', 'effort'),  # errors without the diagnostic, peak torque
        plots=analysis.plots,
        outline=analysis.outline,
        lyapunov_systems=lyapunov_systems,
    ),
    reproduction=reproduction.REPRODUCTION,
)

"""The beam's registry entry (`ucm_dynamics.plants`): build, names, outputs, analysis.

Outputs (`ucm_dynamics.outputs.Outputs`, over a batch of samples): energies kinetic,
elastic, gravitational, total [J] (``BeamPhysics.energies``); wrenches on the actuated
nodes and the tracking law's constraint error; the markers of one instant.
The physics, the implicit system and the instability check are the model's
(`ucm_dynamics.beam.model.BeamModel`, a `ucm_dynamics.system.System`).
Coordinates are named ``node<k>.<vector>.<x|y|z>`` (nodes 1-based; vector r, rx, ry, rz,
ryz).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ucm_dynamics.analysis import Analysis
from ucm_dynamics.beam import analysis, control_scenario, elements, reproduction, schema, stability
from ucm_dynamics.beam import diagnostics as beam_diagnostics
from ucm_dynamics.beam.control import BeamTrackingLaw
from ucm_dynamics.beam.control_scenario import build_control
from ucm_dynamics.beam.model import BeamModel
from ucm_dynamics.integrators import IMPLICIT_METHODS
from ucm_dynamics.outputs import Outputs
from ucm_dynamics.plants import ControllerSpec, PlantSpec, names
from ucm_dynamics.scenarios import (
    Scenario,
    ScenarioError,
    ZeroLaw,
    integrator_config,
    reraise_as,
)
from ucm_dynamics.scenarios.schema import plant_schema
from ucm_dynamics.scene import Shape

# Material constants that a material does not use (they stay in the schema, unused).
_UNUSED_CONSTANTS = {
    'neo_hookean': ('mu10', 'mu01', 'mu20', 'mu30'),
    'mooney_rivlin': ('mu', 'mu20', 'mu30'),
    'yeoh': ('mu', 'mu01'),
}


def coordinate_names(model: BeamModel) -> list[str]:
    """``node<k>.<vector>.<x|y|z>`` for every free coordinate (`BeamModel.names`)."""
    return list(model.names)


def build(data: dict) -> Scenario:
    """The ANCF beam of beam spec §1-§9 from rest, with the tracking law of §12 if asked."""
    params = dict(data['beam'])
    for name in _UNUSED_CONSTANTS[params['material']]:
        params.pop(name)
    with reraise_as('beam'):
        model = BeamModel.from_params(**params)
    config = integrator_config(data)
    if config.dt is not None:
        try:
            stability.check_time_step(model, config.dt, config.method)
        except ValueError as exc:
            raise ScenarioError(str(exc).replace('`dt`', '`integrator.dt`', 1)) from None
    try:
        law, q0, v0 = build_control(model, data)
    except ValueError as exc:  # already names the field (`control.track.radius` ...)
        raise ScenarioError(' '.join(str(exc).split())) from None
    if law is None:
        law, actuated = ZeroLaw(model.n_free), np.zeros(0, dtype=int)
    else:
        actuated = np.asarray(law.actuated, dtype=int)
    names = tuple(coordinate_names(model))
    return Scenario(data, model, q0, v0, law, actuated, config, None, names)


def build_memory(data: dict) -> tuple[int, str, str]:
    """The dense matrices a beam takes [bytes], from its sizes (`PlantSpec.build_memory`).

    The scalar mass m (P (n_e + 1) square) is held dense three times (m, the reduced matrix,
    its Cholesky factor); a partial clamp factorises M = m ⊗ I₃ itself, 9 times larger, and
    forms it twice more; ``generalized_alpha`` converts the dense M_f once more.
    """
    beam = data['beam']
    scalar = elements.vectors_per_node(beam['element']) * (beam['n_elements'] + 1)
    full = 3 * scalar
    squares = 3 * scalar**2 if beam['clamp'] == 'full' else scalar**2 + 3 * full**2
    if data['integrator']['method'] in IMPLICIT_METHODS:
        squares += full**2
    size = full if beam['clamp'] != 'full' or squares > 3 * scalar**2 else scalar
    return 8 * squares, 'beam.n_elements', f'dense mass matrices of {size} rows'


def wrenches(scenario: Scenario, u: np.ndarray):
    """The force [N] on each actuated node's position coordinates, frames ``node<k>``, for
    k >= 1 controls ``u`` (k, n), control by control: forces and torques (k, nodes, 3)."""
    rows = [scenario.law.node_forces(row) for row in u]
    nodes = rows[0][0]
    forces = np.array([f for _, f in rows], dtype=float).reshape(len(rows), len(nodes), 3)
    return [f'node{k}' for k in nodes], forces, np.zeros_like(forces)


def diagnostics(scenario: Scenario, t: np.ndarray, q: np.ndarray, v: np.ndarray):
    """``constraint_error``: phi and phi' per constraint row (``node31.r.x`` ...), state by
    state (the rows are matrix products): (k, rows) for k >= 1 states."""
    law = scenario.law
    rows = [law.constraint_error(float(ti), qi, vi) for ti, qi, vi in zip(t, q, v, strict=True)]
    names = list(rows[0][0])
    shape = (len(rows), len(names))
    phi = np.array([row[1] for row in rows], dtype=float).reshape(shape)
    phi_dot = np.array([row[2] for row in rows], dtype=float).reshape(shape)
    return {'constraint_error': (names, phi, phi_dot)}


def energies(scenario: Scenario, t: np.ndarray, q: np.ndarray, v: np.ndarray):
    """Kinetic, elastic, gravitational and total energy [J] of k states ``q, v`` (k, n),
    state by state (``beam.diagnostics.energy_history``): ``{label: (k,)}``."""
    return beam_diagnostics.energy_history(scenario.model, q, v)


#: nodes whose cross-section frame (r_x, r_y, r_z) is drawn: root, middle, tip
def _frame_nodes(n_nodes: int) -> list[int]:
    return sorted({0, n_nodes // 2, n_nodes - 1})


def nodal_vectors(model: BeamModel, q: np.ndarray) -> np.ndarray:
    """The nodal vectors e, shape (n_nodes, P, 3): r then its gradients (spec §3)."""
    ops = elements.nodal_operators(model.params.element)
    return model.clamp.expand(q).reshape(-1, len(ops), 3)


def frames(scenario: Scenario, q: np.ndarray) -> np.ndarray:
    """The actuated nodes' positions r (k, f, 3) [m] of k states q (k, n) (the wrenches'
    ``node<j>``, in order), the centreline's points as `markers` draws them: the first
    three nodal coordinates of each node, e = B f + C (``Clamp.expand``) row by row."""
    model = scenario.model
    names = wrenches(scenario, np.zeros((1, q.shape[1])))[0]
    per_node = 3 * len(elements.nodal_operators(model.params.element))
    clamp = model.clamp
    e = np.empty((q.shape[0], clamp.n_coordinates))
    e[:, clamp.fixed] = clamp.fixed_values
    e[:, clamp.free] = q
    nodes = np.array([int(name[4:]) - 1 for name in names], dtype=int)
    return e[:, (per_node * nodes)[:, None] + np.arange(3)].reshape(q.shape[0], len(names), 3)


def markers(scenario: Scenario, t: float, q: np.ndarray, v: np.ndarray, u: np.ndarray):
    """The centreline through the nodes (LINE_STRIP), the cross-section frames (r_x, r_y,
    r_z) of the root, middle and tip nodes, and the tip target when the law has one."""
    model = scenario.model
    e = nodal_vectors(model, q)
    ops = elements.nodal_operators(model.params.element)
    blue = np.array([0.2, 0.5, 1.0, 1.0])
    shapes = [Shape('line_strip', 'centreline', e[:, 0, :], blue, 0.004)]
    nodes = _frame_nodes(e.shape[0])
    frames = np.stack([e[nodes, ops.index(axis), :] for axis in 'xyz'], axis=1)
    shapes.append(Shape('axes', 'sections', e[nodes, 0, :], blue, 0.02, frames))
    if isinstance(scenario.law, BeamTrackingLaw):  # tracked positions: value - phi per r-row
        names, phi, _ = scenario.law.constraint_error(t, q, v)
        index = {name: i for i, name in enumerate(scenario.names)}
        targets: dict[str, np.ndarray] = {}
        for row, name in enumerate(names):
            node, vector, axis = name.split('.')
            if vector == 'r' and name in index:
                point = targets.setdefault(node, e[int(node[4:]) - 1, 0].copy())
                point['xyz'.index(axis)] = q[index[name]] - phi[row]
        if targets:
            points = np.array(list(targets.values()))
            shapes.append(Shape('spheres', 'target', points, np.array([1.0, 0.3, 0.1, 0.8]), 0.01))
    return shapes


def exports(rec, stem: Path) -> list[Path]:
    """``<stem>_tip.csv``: tip and mid-span centroid history."""
    path = stem.with_name(stem.name + '_tip.csv')
    tmp = path.with_name(path.name + '.part')
    beam_diagnostics.tip_history_csv(rec.scenario().model, rec.t, rec.q, tmp)
    tmp.replace(path)
    return [path]


SPEC = PlantSpec(
    name='beam',
    fields=plant_schema(
        'beam',
        (*schema.FIELDS, *schema.INTEGRATOR_FIELDS, *control_scenario.FIELDS),
        plants=names(),
        integrator__method='verlet',
        integrator__dt=3.3e-6,
        run__duration=0.5,
        run__record_period=1e-3,
    ),
    build=build,
    node_module='ucm_plants.beam',
    outputs=Outputs(
        energies=energies,
        wrenches=wrenches,
        diagnostics=diagnostics,
        markers=markers,
        frames=frames,
    ),
    controllers={
        'tracking': ControllerSpec(
            'beam_tracking', 'ucm_controllers.beam_tracking', diagnostics=('constraint_error',)
        )
    },
    analysis=Analysis(
        metrics=analysis.metrics,
        summary_labels=analysis.SUMMARY_LABELS,
        json_keys=analysis.JSON_KEYS,
        coordinate_units=analysis.coordinate_units,
        plots=analysis.plots,
        exports=exports,
        outline=analysis.outline,
    ),
    build_memory=build_memory,
    reproduction=reproduction.REPRODUCTION,
)

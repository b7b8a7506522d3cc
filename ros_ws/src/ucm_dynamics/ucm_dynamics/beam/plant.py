"""The beam's registry entry (`ucm_dynamics.plants`): build, names, views, analysis.

Views: energies kinetic, elastic, gravitational, total [J] (``beam.diagnostics.energies``).
Coordinates are named ``node<k>.<vector>.<x|y|z>`` (nodes 1-based; vector r, rx, ry, rz,
ryz).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ucm_dynamics.beam import analysis, diagnostics, elements, schema, stability
from ucm_dynamics.beam.model import BeamModel
from ucm_dynamics.plants import PlantSpec, names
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
    """``node<k>.<vector>.<x|y|z>`` for every free coordinate."""
    ops = elements.nodal_operators(model.params.element)
    labels = ['r' if op == '1' else f'r{op}' for op in ops]
    out = []
    for e_index in model.clamp.free:
        node, rest = divmod(int(e_index), 3 * len(ops))
        vector, component = divmod(rest, 3)
        out.append(f'node{node + 1}.{labels[vector]}.{"xyz"[component]}')
    return out


def build(data: dict) -> Scenario:
    """The uncontrolled ANCF beam of beam spec §1-§9, from rest."""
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
    q0, v0 = model.initial_state()
    empty = np.zeros(0, dtype=int)
    law = ZeroLaw(model.n_free)
    return Scenario(data, model, q0, v0, law, empty, config, None, tuple(coordinate_names(model)))


def energies(scenario: Scenario, t: float, q: np.ndarray, v: np.ndarray) -> dict[str, float]:
    """Kinetic, elastic, gravitational and total energy [J]."""
    return diagnostics.energies(scenario.model, q, v)


#: nodes whose cross-section frame (r_x, r_y, r_z) is drawn: root, middle, tip
def _frame_nodes(n_nodes: int) -> list[int]:
    return sorted({0, n_nodes // 2, n_nodes - 1})


def nodal_vectors(model: BeamModel, q: np.ndarray) -> np.ndarray:
    """The nodal vectors e, shape (n_nodes, P, 3): r then its gradients (spec §3)."""
    ops = elements.nodal_operators(model.params.element)
    return model.clamp.expand(q).reshape(-1, len(ops), 3)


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
    target = getattr(scenario.law, 'target', None)
    if callable(target):
        point = np.atleast_2d(target(t))
        shapes.append(Shape('spheres', 'target', point, np.array([1.0, 0.3, 0.1, 0.8]), 0.01))
    return shapes


def exports(rec, stem: Path) -> list[Path]:
    """``<stem>_tip.csv``: tip and mid-span centroid history."""
    path = stem.with_name(stem.name + '_tip.csv')
    tmp = path.with_name(path.name + '.part')
    diagnostics.tip_history_csv(rec.scenario().model, rec.t, rec.q, tmp)
    tmp.replace(path)
    return [path]


SPEC = PlantSpec(
    name='beam',
    fields=plant_schema(
        'beam',
        schema.FIELDS,
        plants=names(),
        integrator__method='verlet',
        integrator__dt=3.3e-6,
        run__duration=0.5,
        run__record_period=1e-3,
    ),
    build=build,
    node_module='ucm_plants.beam',
    energies=energies,
    metrics=analysis.metrics,
    summary_labels=analysis.SUMMARY_LABELS,
    plots=analysis.plots,
    exports=exports,
    outline=analysis.outline,
    markers=markers,
)

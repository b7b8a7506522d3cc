"""The lattice's registry entry (`ucm_dynamics.plants`): build, outputs.

Outputs (`ucm_dynamics.outputs.Outputs`, over a batch of samples): energies kinetic,
potential, total (H) and target (H*) [J]; wrenches force.x on each actuated mass ``m<i>``
(1-based) [N]; the markers of one instant.
"""

from __future__ import annotations

from collections.abc import Mapping
import copy
from typing import Any

import numpy as np

from ucm_dynamics.analysis import Analysis
from ucm_dynamics.lattice import analysis, reproduction, schema
from ucm_dynamics.lattice.control import EnergyLaw, placement_is_sufficient, placement_message
from ucm_dynamics.lattice.model import Lattice, draw_mixed_lattice, draw_toda_lattice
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
from ucm_dynamics.scene import Shape, diverging_colors


def _expand(name: str, value: Any, n: int) -> np.ndarray:
    """Scalar -> full array; list -> checked array; {mass: value} -> zeros + entries."""
    if isinstance(value, Mapping):
        arr = np.zeros(n)
        for mass, entry in value.items():
            if not 1 <= mass <= n:
                raise ScenarioError(f'`{name}` names mass {mass}; the lattice has 1..{n}')
            arr[mass - 1] = entry
        return arr
    arr = np.array(value, dtype=float)
    if arr.ndim == 0:
        return np.full(n, float(arr))
    if arr.size != n:
        raise ScenarioError(f'`{name}` must be a scalar or a list of {n}; got {arr.size}')
    return arr


def _lattice_params(lat: dict, rng: np.random.Generator) -> dict:
    n, boundary, family = lat['n'], lat['boundary'], lat['random']['family']
    if family == 'toda':
        return draw_toda_lattice(rng, n, boundary)
    if family == 'mixed':
        mass_range = lat['random']['mass_range']
        if not (isinstance(mass_range, list) and len(mass_range) == 2):
            raise ScenarioError('`lattice.random.mass_range` must be [low, high]')
        return draw_mixed_lattice(rng, n, boundary, tuple(mass_range))
    springs = n + 1 if boundary == 'fixed-fixed' else n
    return {
        'masses': _expand('lattice.masses', lat['masses'], n),
        'kinds': _expand('lattice.kinds', lat['kinds'], springs).astype(int),
        'a': _expand('lattice.a', lat['a'], springs),
        'b': _expand('lattice.b', lat['b'], springs),
    }


def build(data: dict) -> Scenario:
    """The lattice, its initial state and the energy law of a resolved scenario."""
    lat = data['lattice']
    n = lat['n']
    uses_rng = lat['random']['family'] != 'none' or data['initial']['random_range'] > 0
    seed = lat['random']['seed'] if uses_rng else None
    rng = np.random.default_rng(seed)
    params = _lattice_params(lat, rng)
    with reraise_as('lattice'):
        model = Lattice(boundary=lat['boundary'], **params)
    init = data['initial']
    if init['random_range'] > 0:
        state = rng.uniform(-init['random_range'], init['random_range'], 2 * n)
        q0, v0 = state[:n], state[n:]
    else:
        q0 = _expand('initial.q', init['q'], n)
        v0 = _expand('initial.v', init['v'], n)
    if not (np.any(q0) or np.any(v0)):
        raise ScenarioError(
            '`initial.q`/`initial.v` are all zero: H0 = 0 is the equilibrium and cannot be '
            'steered; excite at least one mass'
        )
    ctrl = data['control']
    actuators = np.atleast_1d(np.array(ctrl['actuators'], dtype=int))
    if actuators.size == 0 or actuators.min() < 1 or actuators.max() > n:
        raise ScenarioError(f'`control.actuators` must be masses 1..{n}; got {ctrl["actuators"]}')
    actuated = np.unique(actuators - 1)
    if ctrl['law'] == 'energy':
        if not placement_is_sufficient(actuated, n) and not ctrl['insist']:
            raise ScenarioError(placement_message(actuated, n))
        law = EnergyLaw(model, ctrl['h_star'], ctrl['alpha0'], actuated, ctrl['solver'])
    else:
        law = ZeroLaw(n)
    names = tuple(f'm{i + 1}' for i in range(n))
    return Scenario(data, model, q0, v0, law, actuated, integrator_config(data), seed, names)


def explicit(scenario: Scenario) -> dict:
    """Every per-mass array written out (the drawn values in place of the seed)."""
    data = copy.deepcopy(scenario.data)
    lat = data['lattice']
    model = scenario.model
    lat['masses'] = model.masses.tolist()
    lat['kinds'] = model.kinds.tolist()
    lat['a'] = model.a.tolist()
    lat['b'] = model.b.tolist()
    lat['random']['family'] = 'none'
    data['control']['actuators'] = [int(i) for i in np.atleast_1d(data['control']['actuators'])]
    data['initial'] = {'q': scenario.q0.tolist(), 'v': scenario.v0.tolist(), 'random_range': 0.0}
    return data


def energies(scenario: Scenario, t: np.ndarray, q: np.ndarray, v: np.ndarray):
    """Kinetic, potential, total (H) [J] and the target H* [J] (0 when uncontrolled) of k
    states ``q, v`` (k, n): ``{label: (k,)}`` (`Lattice.energies` of a batch)."""
    out = scenario.model.energies(q, v)
    law = scenario.law
    out['target'] = np.full(len(t), float(law.h_star if isinstance(law, EnergyLaw) else 0.0))
    return out


def wrenches(scenario: Scenario, u: np.ndarray):
    """force.x [N] on each actuated mass, frames ``m<i>``, for k controls ``u`` (k, n):
    forces and torques (k, actuated, 3)."""
    forces = np.zeros((u.shape[0], scenario.actuated.size, 3))
    forces[..., 0] = u[:, scenario.actuated]
    return scenario.actuated_names, forces, np.zeros_like(forces)


#: spacing of the masses' rest positions along x in the 3-D picture [m]
MARKER_SPACING = 2.0
#: arrow length per newton of control force [m/N]
MARKER_FORCE_SCALE = 0.05


def markers(scenario: Scenario, t: float, q: np.ndarray, v: np.ndarray, u: np.ndarray):
    """Spheres at x_i = 2 m * i + q_i (colour: velocity, blue < 0 < red), the actuated
    masses ringed in yellow, the applied control force as arrows along x (0.05 m/N)."""
    n = q.size
    centres = np.zeros((n, 3))
    centres[:, 0] = MARKER_SPACING * np.arange(1, n + 1) + q
    shapes = [Shape('spheres', 'masses', centres, diverging_colors(v), 0.6)]
    act = scenario.actuated
    if act.size:
        ringed = centres[act]
        shapes.append(Shape('spheres', 'actuated', ringed, _YELLOW, 0.9))
        arrows = np.zeros((act.size, 3))
        arrows[:, 0] = MARKER_FORCE_SCALE * u[act]
        tails = ringed + _ARROW_LIFT
        shapes.append(Shape('arrows', 'control_force', tails, _YELLOW, 0.12, arrows))
    return shapes


def frames(scenario: Scenario, q: np.ndarray) -> np.ndarray:
    """The actuated masses' centres (k, f, 3) [m] of k states q (k, n), as `markers` draws
    them (x_i = 2 m * i + q_i)."""
    act = scenario.actuated
    out = np.zeros((q.shape[0], act.size, 3))
    out[..., 0] = MARKER_SPACING * (act + 1) + q[:, act]
    return out


_YELLOW = np.array([1.0, 0.85, 0.1, 0.5])
_YELLOW.setflags(write=False)
_ARROW_LIFT = np.array([0.0, 0.0, 0.6])  # arrows drawn 0.6 m above the masses


SPEC = PlantSpec(
    name='lattice',
    # 2 frames per simulated second: the lattice moves on a seconds scale and its runs are
    # long (Ex. 1: 500 s); a frame of 101 spheres costs ~4-10 ms to build (rclpy messages)
    fields=plant_schema('lattice', schema.FIELDS, plants=names(), run__marker_rate=2.0),
    build=build,
    node_module='ucm_plants.lattice',
    outputs=Outputs(energies=energies, wrenches=wrenches, markers=markers, frames=frames),
    controllers={'energy': ControllerSpec('energy', 'ucm_controllers.energy')},
    analysis=Analysis(
        metrics=analysis.metrics,
        summary_labels=analysis.SUMMARY_LABELS,
        json_keys=analysis.JSON_KEYS,
        coordinate_units=analysis.coordinate_units,
        summary_fields=(),  # the metrics read the energies
        plots=analysis.plots,
        outline=analysis.outline,
    ),
    explicit=explicit,
    reproduction=reproduction.REPRODUCTION,
)

"""``control.law: constraints`` for any plant: the scenario of a written objective.

The plant is built uncontrolled by its own ``build``; the objective's rows come from
``control.constraints`` and ``control.params`` (compiled and checked at the initial state),
the actuated set from ``control.actuated`` (empty: every coordinate), and the law is the UK
force of `ucm_dynamics.objectives.control.ObjectiveLaw` on the plant's mass and unconstrained
acceleration (its `ucm_dynamics.system.System`). The scenario's views are the plant's, except:

- the controller is the generic node `OBJECTIVE_CONTROLLER` (``python -m
  ucm_controllers.constraints``), whose ``/objective/constraint_error`` carries each row's
  value (phi or psi) and rate (phi'; 0 for a nonholonomic row), named by label, and a
  last entry `RESIDUAL`: the residual ``||A q'' - b||`` (position) and the rank (velocity);
- no wrench view (the generalised force is on ``/<plant>/control``); the continuous run
  evaluates the objective in the right-hand side, compiled where the plant gives its
  acceleration as numba code (`ObjectiveLaw.continuous_run`).
"""

from __future__ import annotations

from collections.abc import Callable
import copy
import dataclasses

import numpy as np

from ucm_dynamics import plants
from ucm_dynamics.objectives import RESIDUAL, objective
from ucm_dynamics.objectives.control import ObjectiveLaw, actuated_indices
from ucm_dynamics.outputs import no_wrenches
from ucm_dynamics.scenarios.base import OBJECTIVE_CONTROLLER, Scenario
from ucm_dynamics.scenarios.schema import OBJECTIVE_LAW

__all__ = ['ObjectiveScenario', 'build_objective', 'has_constant_mass']


def has_constant_mass(system, q0: np.ndarray) -> bool:
    """Whether ``system.mass`` gives one operator whatever q (the same object at q0 and at
    a displaced q): then a constant A makes the force a constant linear map."""
    return system.mass(q0) is system.mass(q0 + 0.5)


def _views(spec: plants.PlantSpec) -> plants.PlantSpec:
    """The plant's outputs with the objective's controller and diagnostics, no wrenches and
    no Lyapunov systems (those are of the plant's own laws)."""
    return dataclasses.replace(
        spec,
        controllers={OBJECTIVE_LAW: OBJECTIVE_CONTROLLER},
        outputs=dataclasses.replace(spec.outputs, wrenches=no_wrenches, diagnostics=diagnostics),
        analysis=dataclasses.replace(spec.analysis, lyapunov_systems=None),
    )


@dataclasses.dataclass(frozen=True, eq=False)
class ObjectiveScenario(Scenario):
    """A `Scenario` whose law is a written objective (its views: `_views`)."""

    def __post_init__(self) -> None:
        object.__setattr__(self, '_spec', _views(plants.get(self.plant)))

    @property
    def spec(self) -> plants.PlantSpec:
        return self._spec


def diagnostics(scenario: ObjectiveScenario, t: np.ndarray, q: np.ndarray, v: np.ndarray):
    """``constraint_error`` at k samples, sample by sample (each row of the answer its own
    sample's), shapes (k, m + 1): each row's phi or psi and phi' (0 for psi), named by
    label, then `RESIDUAL`: ``||A q'' - b||`` of the fundamental equation (round-off unless
    rows contradict each other) and the rank."""
    law = scenario.law
    objective_ = law.objective
    k, m = len(t), objective_.m
    value, rate = np.empty((k, m + 1)), np.empty((k, m + 1))
    solved = law.solve_samples(t, q, v) if k > 1 else None  # a compiled run's blocks
    if solved is not None:
        _, residual, rank, value[:, :m], rate[:, :m] = solved
        value[:, m], rate[:, m] = residual, rank
        return {'constraint_error': ([*objective_.labels, RESIDUAL], value, rate)}
    for i in range(k):
        ti = float(t[i])
        _, _, value[i, :m], rate[i, :m] = objective_.evaluate(ti, q[i], v[i])
        result = law.solve(ti, q[i], v[i])
        value[i, m], rate[i, m] = result.residual, result.rank
    return {'constraint_error': ([*objective_.labels, RESIDUAL], value, rate)}


def build_objective(data: dict, build_plant: Callable[[dict], Scenario]) -> ObjectiveScenario:
    """The scenario of a resolved mapping with ``control.law: constraints``.

    Raises ScenarioError (`ObjectiveError`) in one line naming the field.
    """
    plain = copy.deepcopy(data)
    plain['control']['law'] = 'none'
    base = build_plant(plain)
    control = data['control']
    names = tuple(base.names)
    built = objective(
        control['constraints'],
        names,
        control['params'],
        initial=(0.0, base.q0, base.v0),
    )
    actuated = actuated_indices(control['actuated'] or None, names, 'control.actuated')
    system = base.model
    constant = has_constant_mass(system, base.q0)
    law = ObjectiveLaw(
        built, system.mass, system.accel, actuated, constant_mass=constant, plant=system
    )
    return ObjectiveScenario(
        data, system, base.q0, base.v0, law, actuated, base.integrator, base.seed, names
    )

"""The scenario object and its error: what a plant's ``build`` returns and raises.

`Scenario` is the validated scenario (`ucm_dynamics.scenarios.load` makes it), with the
views of its plant; `ScenarioError` the one-line refusal of a field. The generic controller
of a written objective, `OBJECTIVE_CONTROLLER`, is here so that `ucm_dynamics.objectives`
builds on this module and the package's `load` dispatches to both.
"""

from __future__ import annotations

from collections.abc import Mapping
import copy
from dataclasses import dataclass
import math
from typing import Any

import numpy as np
import yaml

from ucm_dynamics import plants
from ucm_dynamics.integrators import IntegratorConfig
from ucm_dynamics.scenarios.schema import LEAF_KINDS, Field


class ScenarioError(ValueError):
    """A scenario field is missing, unknown or out of range (one-line message)."""


#: the generic controller node of a written objective (``control.law: constraints``, any plant)
OBJECTIVE_CONTROLLER = plants.ControllerSpec(
    'objective', 'ucm_controllers.constraints', diagnostics=('constraint_error',)
)


def flatten(tree: Mapping, leaves: frozenset[str] = frozenset(), prefix: str = '') -> dict:
    """Dotted names -> values; a mapping under a name in `leaves` stays one value."""
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping) and name not in leaves:
            flat.update(flatten(value, leaves, name + '.'))
        else:
            flat[name] = value
    return flat


# ---------------------------------------------------------------------------------------
# the scenario object


@dataclass(frozen=True, eq=False)
class Scenario:
    """A validated scenario: the pure model, initial state, law and run settings.

    ``model`` is the plant's pure model (``model.accel(t, q, v, u)``); ``law`` the pure
    control law ``u = law(t, q, v)`` over all coordinates (`ZeroLaw` when uncontrolled);
    ``actuated`` the 0-based coordinates the controller acts on; ``names`` the coordinate
    names (the state message's ``name``).
    """

    data: dict
    model: Any
    q0: np.ndarray
    v0: np.ndarray
    law: Any
    actuated: np.ndarray
    integrator: IntegratorConfig
    seed: int | None
    names: tuple[str, ...] = ()

    @property
    def name(self) -> str:
        return self.data['name']

    @property
    def plant(self) -> str:
        return self.data['plant']

    @property
    def spec(self) -> plants.PlantSpec:
        """The plant's registry entry."""
        return plants.get(self.plant)

    @property
    def controller(self) -> plants.ControllerSpec | None:
        """The controller node of this scenario's law (None: the plant runs uncontrolled)."""
        return self.spec.controller_for(self.data)

    @property
    def duration(self) -> float:
        return self.data['run']['duration']

    @property
    def record_period(self) -> float:
        return self.data['run']['record_period']

    @property
    def control_period(self) -> float | None:
        return self.data['run'].get('control_period')

    @property
    def coordinate_names(self) -> list[str]:
        """Names of the generalised coordinates (``m1``.. or ``node2.r.x``..)."""
        return list(self.names)

    @property
    def actuated_names(self) -> list[str]:
        return [self.names[i] for i in self.actuated]

    def to_yaml(self) -> str:
        """The resolved scenario as YAML (every field; compact arrays stay compact)."""
        return yaml.safe_dump(self.data, sort_keys=False, default_flow_style=None, width=99)

    def explicit_data(self) -> dict:
        """The scenario with every array explicit (drawn values in place of the seed)."""
        explicit = self.spec.explicit
        return copy.deepcopy(self.data) if explicit is None else explicit(self)

    def to_ros_params(self) -> dict[str, Any]:
        """Flat dotted parameter names -> ROS-compatible values (`ros_value` of each kind)."""
        fields = {f.name: f for f in self.spec.fields}
        leaves = frozenset(name for name, f in fields.items() if f.kind in LEAF_KINDS)
        flat = flatten(self.explicit_data(), leaves)
        return {name: ros_value(fields[name], value) for name, value in flat.items()}


def ros_value(field: Field, value: Any) -> Any:
    """A scenario value as a ROS parameter value, by the field's kind.

    ROS parameters hold no null, no maps and no nested lists: an unset optional float is
    0.0 (its range excludes 0), 'floats'/'ints' become a float/int or a list of them, and a
    'matrix' is its YAML flow text (exact: floats are written with repr).
    """
    if field.kind == 'optional_float':
        return 0.0 if value is None else float(value)
    if field.kind in ('floats', 'ints'):
        cast = float if field.kind == 'floats' else int
        if isinstance(value, Mapping):
            raise ScenarioError(
                f'`{field.name}`: a sparse map has no ROS form; the plant must write it out'
            )
        return [cast(x) for x in value] if isinstance(value, list | tuple) else cast(value)
    if field.kind == 'float':
        return float(value)
    if field.kind == 'strs':  # an empty list is [''] (rclpy cannot type an empty list)
        return [str(s) for s in value] or ['']
    if field.kind == 'matrix':
        return yaml.safe_dump([[float(x) for x in row] for row in value], default_flow_style=True)
    if field.kind in LEAF_KINDS:
        return yaml.safe_dump(value, default_flow_style=True, width=math.inf).strip()
    return value

"""Scenarios: the thesis examples as data (YAML), loading, overrides and validation.

A scenario is a nested mapping whose fields are listed in :mod:`.schema` (and in
``docs/scenarios.md``). :func:`load` takes a built-in name or a YAML path plus
``--set``-style overrides, fills the defaults, validates every field at this boundary
and returns a :class:`Scenario`: the pure model, the initial state, the control law and
the run settings.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
import copy
from dataclasses import dataclass
from importlib import resources
import math
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ucm_dynamics.integrators import IntegratorConfig
from ucm_dynamics.lattice import EnergyLaw, Lattice, draw_mixed_lattice, draw_toda_lattice
from ucm_dynamics.lattice.control import placement_is_sufficient, placement_message
from ucm_dynamics.scenarios.schema import Field, fields_for


class ScenarioError(ValueError):
    """A scenario field is missing, unknown or out of range (one-line message)."""


# ---------------------------------------------------------------------------------------
# nested-dict helpers


def _get(tree: Mapping, dotted: str, default: Any = None) -> Any:
    node: Any = tree
    for part in dotted.split('.'):
        if not isinstance(node, Mapping) or part not in node:
            return default
        node = node[part]
    return node


def _set(tree: dict, dotted: str, value: Any) -> None:
    parts = dotted.split('.')
    node = tree
    for part in parts[:-1]:
        node = node.setdefault(part, {})
        if not isinstance(node, dict):
            raise ScenarioError(f'`{dotted}`: `{part}` is not a section')
    node[parts[-1]] = value


def _flatten(tree: Mapping, prefix: str = '') -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping) and not _is_sparse_map(name):
            flat.update(_flatten(value, name + '.'))
        else:
            flat[name] = value
    return flat


def _is_sparse_map(name: str) -> bool:
    return name in ('initial.q', 'initial.v')


# ---------------------------------------------------------------------------------------
# built-ins


def _builtin_dir():
    return resources.files('ucm_dynamics.scenarios') / 'builtin'


def builtin_names() -> list[str]:
    """Names of the built-in scenarios, sorted."""
    return sorted(p.name[:-5] for p in _builtin_dir().iterdir() if p.name.endswith('.yaml'))


def builtin_descriptions() -> list[tuple[str, str]]:
    """``(name, one-line description)`` of every built-in scenario."""
    return [(name, str(_read_builtin(name).get('description', ''))) for name in builtin_names()]


def _read_builtin(name: str) -> dict:
    return yaml.safe_load((_builtin_dir() / f'{name}.yaml').read_text())


def read_raw(name_or_path: str) -> dict:
    """The raw mapping of a built-in scenario or a YAML file (no defaults, no checks)."""
    if name_or_path in builtin_names():
        return _read_builtin(name_or_path)
    path = Path(name_or_path)
    if not path.is_file():
        raise ScenarioError(
            f'`SCENARIO` must be a built-in name (see `ucm list`) or a YAML file; '
            f'{name_or_path!r} is neither'
        )
    try:
        raw = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        line = getattr(getattr(exc, 'problem_mark', None), 'line', None)
        where = f' (line {line + 1})' if line is not None else ''
        raise ScenarioError(f'`SCENARIO` {path} is not valid YAML{where}') from None
    if not isinstance(raw, dict):
        raise ScenarioError(f'`SCENARIO` {path} must hold a mapping of fields')
    return raw


# ---------------------------------------------------------------------------------------
# validation


def parse_overrides(pairs: Iterable[str]) -> dict[str, Any]:
    """Turn ``['key=value', ...]`` into ``{key: YAML-parsed value}``."""
    out: dict[str, Any] = {}
    for pair in pairs:
        if '=' not in pair:
            raise ScenarioError(f'`--set` takes key=value; got {pair!r}')
        key, text = pair.split('=', 1)
        try:
            out[key.strip()] = yaml.safe_load(text)
        except yaml.YAMLError:
            raise ScenarioError(f'`--set {key}`: {text!r} is not a YAML value') from None
    return out


def _number(field: Field, value: Any, integer: bool) -> float | int:
    if isinstance(value, bool) or not isinstance(value, int | float):
        what = 'an integer' if integer else 'a number'
        raise ScenarioError(f'`{field.name}` must be {what}; got {value!r}')
    if integer and not float(value).is_integer():
        raise ScenarioError(f'`{field.name}` must be an integer; got {value!r}')
    value = int(value) if integer else float(value)
    if not math.isfinite(value):
        raise ScenarioError(f'`{field.name}` must be finite; got {value}')
    low_ok = value > field.lo if field.strict else value >= field.lo
    if not (low_ok and value <= field.hi):
        unit = f' [{field.unit}]' if field.unit else ''
        low = '(' if field.strict else '['
        raise ScenarioError(
            f'`{field.name}` must lie in {low}{field.lo}, {field.hi}]{unit}; got {value}'
        )
    return value


def _check_field(field: Field, value: Any) -> Any:
    if field.kind == 'str':
        if not isinstance(value, str):
            raise ScenarioError(f'`{field.name}` must be a string; got {value!r}')
        if field.choices and value not in field.choices:
            raise ScenarioError(
                f'`{field.name}` must be one of {", ".join(field.choices)}; got {value!r}'
            )
        return value
    if field.kind == 'bool':
        if not isinstance(value, bool):
            raise ScenarioError(f'`{field.name}` must be true or false; got {value!r}')
        return value
    if field.kind in ('int', 'float'):
        return _number(field, value, field.kind == 'int')
    if field.kind == 'optional_float':
        return None if value is None else _number(field, value, False)
    integer = field.kind == 'ints'
    if isinstance(value, Mapping):
        if not _is_sparse_map(field.name):
            raise ScenarioError(f'`{field.name}` must be a number or a list')
        return {
            int(
                _number(
                    Field(f'{field.name} mass index', 'int', 1, '', lo=1, strict=False), k, True
                )
            ): _number(field, v, integer)
            for k, v in value.items()
        }
    if isinstance(value, list | tuple):
        return [_number(field, v, integer) for v in value]
    return _number(field, value, integer)


def resolve(raw: Mapping, overrides: Mapping[str, Any] | None = None) -> dict:
    """Fill defaults, apply overrides and check every field; return the nested mapping."""
    raw = copy.deepcopy(dict(raw))
    plant = raw.get('plant', 'lattice')
    fields = {f.name: f for f in fields_for(plant)}
    for key, value in (overrides or {}).items():
        if key not in fields:
            raise ScenarioError(f'`{key}` is not a scenario field (see docs/scenarios.md)')
        _set(raw, key, value)
    flat = _flatten(raw)
    for key in flat:
        if key not in fields:
            raise ScenarioError(f'`{key}` is not a scenario field (see docs/scenarios.md)')
    resolved: dict = {}
    for name, field in fields.items():
        value = flat.get(name, copy.deepcopy(field.default))
        _set(resolved, name, _check_field(field, value))
    return resolved


# ---------------------------------------------------------------------------------------
# the scenario object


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


@dataclass(frozen=True, eq=False)
class Scenario:
    """A validated scenario: the pure model, initial state, law and run settings."""

    data: dict
    model: Lattice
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

    def to_yaml(self) -> str:
        """The resolved scenario as YAML (every field; compact arrays stay compact)."""
        return yaml.safe_dump(self.data, sort_keys=False, default_flow_style=None, width=99)

    def explicit_data(self) -> dict:
        """The scenario with every array explicit (drawn values in place of the seed)."""
        data = copy.deepcopy(self.data)
        lat = data['lattice']
        lat['masses'] = self.model.masses.tolist()
        lat['kinds'] = self.model.kinds.tolist()
        lat['a'] = self.model.a.tolist()
        lat['b'] = self.model.b.tolist()
        lat['random']['family'] = 'none'
        data['initial'] = {'q': self.q0.tolist(), 'v': self.v0.tolist(), 'random_range': 0.0}
        return data

    def to_ros_params(self) -> dict[str, Any]:
        """Flat dotted parameter names -> ROS-compatible values (no None, explicit lists)."""
        if self.plant != 'lattice':
            raise ScenarioError(
                f'`plant` {self.plant!r} has no ROS plant node yet; use --mode embedded'
            )
        flat = _flatten(self.explicit_data())
        for name in ('integrator.dt', 'run.control_period'):
            flat[name] = 0.0 if flat[name] is None else float(flat[name])
        for name in (
            'lattice.masses',
            'lattice.a',
            'lattice.b',
            'initial.q',
            'initial.v',
            'lattice.random.mass_range',
        ):
            flat[name] = [float(x) for x in flat[name]]
        flat['control.actuators'] = [int(i) for i in np.atleast_1d(flat['control.actuators'])]
        flat['lattice.kinds'] = [int(k) for k in flat['lattice.kinds']]
        return flat


def from_ros_params(flat: Mapping[str, Any]) -> Scenario:
    """Rebuild a scenario from flat ROS parameters (0.0 means "unset" for optional floats)."""
    flat = dict(flat)
    for name in ('integrator.dt', 'run.control_period'):
        if name in flat and not flat[name]:
            flat[name] = None
    raw: dict = {}
    for key, value in flat.items():
        if isinstance(value, tuple | np.ndarray) or type(value).__name__ == 'array':
            value = list(value)
        _set(raw, key, value)
    return build(resolve(raw))


def ros_parameter_specs(plant: str = 'lattice') -> list[Field]:
    """The schema fields a node declares as ROS parameters (for descriptors and ranges)."""
    return list(fields_for(plant))


def load(name_or_path: str, overrides: Mapping[str, Any] | Iterable[str] | None = None):
    """Load, resolve and validate a scenario.

    Parameters
    ----------
    name_or_path : str
        A built-in name (:func:`builtin_names`) or a path to a YAML file.
    overrides : mapping or list of 'key=value', optional
        Dotted field names and values applied on top (``--set``).
    """
    if overrides is not None and not isinstance(overrides, Mapping):
        overrides = parse_overrides(overrides)
    return build(resolve(read_raw(name_or_path), overrides))


def build(data: dict) -> Scenario:
    """Build the model, initial state and law of a resolved scenario mapping."""
    if data['plant'] == 'beam':
        return _build_beam(data)
    return _build_lattice(data)


def _integrator(data: dict) -> IntegratorConfig:
    integ = data['integrator']
    try:
        return IntegratorConfig(integ['method'], integ['dt'], integ['rtol'], integ['atol'])
    except ValueError as exc:
        raise ScenarioError(str(exc).replace('`', '`integrator.', 1)) from None


def _build_beam(data: dict) -> Scenario:
    """The uncontrolled ANCF beam of beam spec §1-§9 (control objectives come later)."""
    from ucm_dynamics.beam import stability
    from ucm_dynamics.beam.model import BeamModel

    flat = dict(data['beam'])
    material = flat['material']
    unused = {
        'neo_hookean': ('mu10', 'mu01', 'mu20', 'mu30'),
        'mooney_rivlin': ('mu', 'mu20', 'mu30'),
        'yeoh': ('mu', 'mu01'),
    }[material]
    for name in unused:
        flat.pop(name)
    try:
        model = BeamModel.from_params(**flat)
    except ValueError as exc:
        raise ScenarioError(str(exc).replace('`', '`beam.', 1)) from None
    config = _integrator(data)
    if config.dt is not None:
        try:
            stability.check_time_step(model, config.dt, config.method)
        except ValueError as exc:
            raise ScenarioError(str(exc).replace('`dt`', '`integrator.dt`', 1)) from None
    q0, v0 = model.initial_state()
    return Scenario(
        data,
        model,
        q0,
        v0,
        ZeroLaw(model.n_free),
        np.zeros(0, dtype=int),
        config,
        None,
        tuple(beam_coordinate_names(model)),
    )


def beam_coordinate_names(model) -> list[str]:
    """``node<k>.<vector>.<x|y|z>`` for every free coordinate (nodes 1-based; vector r, rx,
    ry, rz, ryz)."""
    from ucm_dynamics.beam import elements

    ops = elements.nodal_operators(model.params.element)
    labels = ['r' if op == '1' else f'r{op}' for op in ops]
    names = []
    for e_index in model.clamp.free:
        node, rest = divmod(int(e_index), 3 * len(ops))
        vector, component = divmod(rest, 3)
        names.append(f'node{node + 1}.{labels[vector]}.{"xyz"[component]}')
    return names


def _build_lattice(data: dict) -> Scenario:
    lat = data['lattice']
    n = lat['n']
    boundary = lat['boundary']
    family = lat['random']['family']
    uses_rng = family != 'none' or data['initial']['random_range'] > 0
    seed = lat['random']['seed'] if uses_rng else None
    rng = np.random.default_rng(seed)
    if family == 'toda':
        params = draw_toda_lattice(rng, n, boundary)
    elif family == 'mixed':
        mass_range = lat['random']['mass_range']
        if not (isinstance(mass_range, list) and len(mass_range) == 2):
            raise ScenarioError('`lattice.random.mass_range` must be [low, high]')
        params = draw_mixed_lattice(rng, n, boundary, tuple(mass_range))
    else:
        springs = n + 1 if boundary == 'fixed-fixed' else n
        params = {
            'masses': _expand('lattice.masses', lat['masses'], n),
            'kinds': _expand('lattice.kinds', lat['kinds'], springs).astype(int),
            'a': _expand('lattice.a', lat['a'], springs),
            'b': _expand('lattice.b', lat['b'], springs),
        }
    try:
        model = Lattice(boundary=boundary, **params)
    except ValueError as exc:
        raise ScenarioError(str(exc).replace('`', '`lattice.', 1)) from None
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
    config = _integrator(data)
    run = data['run']
    if run['control_period'] is not None and run['control_period'] > run['duration']:
        raise ScenarioError('`run.control_period` must not exceed `run.duration`')
    names = tuple(f'm{i + 1}' for i in range(n))
    return Scenario(data, model, q0, v0, law, actuated, config, seed, names)


@dataclass(frozen=True)
class ZeroLaw:
    """The uncontrolled plant: ``u = 0``."""

    n: int
    is_zero = True

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return np.zeros(self.n)

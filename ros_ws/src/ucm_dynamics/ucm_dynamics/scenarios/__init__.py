"""Scenarios: the thesis examples as data (YAML), loading, overrides and validation.

A scenario is a nested mapping whose fields are its plant's schema (`ucm_dynamics.plants`,
``docs/scenarios.md``). :func:`load` takes a built-in name or a YAML path plus
``--set``-style overrides, fills the defaults, validates every field at this boundary and
hands the mapping to the plant's ``build``, which returns a :class:`Scenario`: the pure
model, the initial state, the control law and the run settings. Nothing here knows a plant.

YAML is read with YAML 1.2 core-schema scalars (`parse_yaml`): ``1e-12`` is a number and
``yes``/``no``/``on``/``off`` are strings, in files and in ``--set`` values alike.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
import contextlib
import copy
from dataclasses import dataclass
import difflib
from importlib import resources
import math
from pathlib import Path
import re
from typing import Any

import numpy as np
import yaml

from ucm_dynamics import memory, plants
from ucm_dynamics.integrators import IntegratorConfig
from ucm_dynamics.law import Law
from ucm_dynamics.scenarios.base import OBJECTIVE_CONTROLLER, Scenario, ScenarioError, flatten
from ucm_dynamics.scenarios.base import ros_value as ros_value  # a node's parameter values
from ucm_dynamics.scenarios.schema import LEAF_KINDS, OBJECTIVE_LAW, Field, bound_text


def controller_spec(plant: str, law: str) -> plants.ControllerSpec:
    """The controller node of `law` on `plant` (KeyError when the law has none)."""
    if law == OBJECTIVE_LAW:
        return OBJECTIVE_CONTROLLER
    return plants.get(plant).controllers[law]


# ---------------------------------------------------------------------------------------
# YAML 1.2 scalars


#: deepest nesting of YAML collections a scenario may have (the schema's is 4 levels; the
#: composer recurses once per level, and Python's stack ends near 1000)
MAX_YAML_DEPTH = 64


class _YamlRefused(yaml.YAMLError):
    """YAML that parses but is not accepted (a key twice, nesting too deep): the reason and
    the line (1-based)."""

    def __init__(self, reason: str, line: int) -> None:
        super().__init__(reason)
        self.reason, self.line = reason, line


class _Yaml12Loader(yaml.SafeLoader):
    """PyYAML's safe loader with the YAML 1.2 core schema for bool, int and float; a key
    given twice in one mapping and nesting deeper than `MAX_YAML_DEPTH` are refused."""

    _depth = 0

    def compose_node(self, parent, index):
        self._depth += 1
        try:
            if self._depth > MAX_YAML_DEPTH:
                line = self.peek_event().start_mark.line + 1
                raise _YamlRefused(f'nested deeper than {MAX_YAML_DEPTH} levels', line)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node, deep=False):
        first_line: dict = {}
        for key_node, _ in node.value:
            if key_node.tag == 'tag:yaml.org,2002:merge':
                continue
            key = self.construct_object(key_node, deep=True)
            line = key_node.start_mark.line + 1
            with contextlib.suppress(TypeError):  # an unhashable key: PyYAML says so below
                if key in first_line:
                    raise _YamlRefused(
                        f'the key {key!r} appears twice in one mapping (lines '
                        f'{first_line[key]} and {line})',
                        line,
                    )
                first_line[key] = line
        return super().construct_mapping(node, deep)


_Yaml12Loader.yaml_implicit_resolvers = {
    first: [
        (tag, regexp)
        for tag, regexp in resolvers
        if tag
        not in ('tag:yaml.org,2002:bool', 'tag:yaml.org,2002:int', 'tag:yaml.org,2002:float')
    ]
    for first, resolvers in yaml.SafeLoader.yaml_implicit_resolvers.items()
}
_Yaml12Loader.add_implicit_resolver(
    'tag:yaml.org,2002:bool', re.compile(r'^(?:true|True|TRUE|false|False|FALSE)$'), list('tTfF')
)
_Yaml12Loader.add_implicit_resolver(
    'tag:yaml.org,2002:int',
    re.compile(r'^(?:[-+]?[0-9]+|0o[0-7]+|0x[0-9a-fA-F]+)$'),
    list('-+0123456789'),
)
_Yaml12Loader.add_implicit_resolver(
    'tag:yaml.org,2002:float',
    re.compile(
        r'^(?:[-+]?(?:\.[0-9]+|[0-9]+(?:\.[0-9]*)?)(?:[eE][-+]?[0-9]+)?'
        r'|[-+]?\.(?:inf|Inf|INF)|\.(?:nan|NaN|NAN))$'
    ),
    list('-+0123456789.'),
)


def _construct_int(loader: yaml.SafeLoader, node: yaml.Node) -> int:
    text = loader.construct_scalar(node)
    if text.startswith('0o'):
        return int(text[2:], 8)
    if text.startswith('0x'):
        return int(text[2:], 16)
    return int(text, 10)  # YAML 1.2: a leading zero is decimal, not octal


_Yaml12Loader.add_constructor('tag:yaml.org,2002:int', _construct_int)


def parse_yaml(text: str, what: str = '`SCENARIO`') -> Any:
    """Parse YAML text with YAML 1.2 scalars; one-line ScenarioError naming `what`."""
    try:
        return yaml.load(text, Loader=_Yaml12Loader)
    except _YamlRefused as exc:
        raise ScenarioError(f'{what} is not accepted (line {exc.line}): {exc.reason}') from None
    except yaml.YAMLError as exc:
        line = getattr(getattr(exc, 'problem_mark', None), 'line', None)
        where = f' (line {line + 1})' if line is not None else ''
        raise ScenarioError(f'{what} is not valid YAML{where}') from None


# ---------------------------------------------------------------------------------------
# nested-dict helpers


def _set(tree: dict, dotted: str, value: Any) -> None:
    parts = dotted.split('.')
    node = tree
    for part in parts[:-1]:
        node = node.setdefault(part, {})
        if not isinstance(node, dict):
            raise ScenarioError(f'`{dotted}`: `{part}` is not a section')
    node[parts[-1]] = value


def _fields_of(plant: Any) -> dict[str, Field]:
    if not isinstance(plant, str) or not plant:
        raise ScenarioError(f'`plant` must be given: one of {", ".join(plants.names())}')
    try:
        return {f.name: f for f in plants.get(plant).fields}
    except ValueError as exc:
        raise ScenarioError(str(exc)) from None


# ---------------------------------------------------------------------------------------
# built-ins


def _builtin_dir():
    return resources.files('ucm_dynamics.scenarios') / 'builtin'


def builtin_names() -> list[str]:
    """Names of the built-in scenarios, sorted."""
    return sorted(p.name[:-5] for p in _builtin_dir().iterdir() if p.name.endswith('.yaml'))


def _yaml_files(folder) -> dict[str, Any]:
    """Stem -> file of the ``*.yaml`` in `folder` (a resources Traversable), sorted."""
    files = [p for p in folder.iterdir() if p.name.endswith('.yaml')] if folder.is_dir() else []
    return {p.name[:-5]: p for p in sorted(files, key=lambda p: p.name)}


def catalogue() -> dict[str, Any]:
    """Scenario name -> its YAML file (a resources Traversable): the built-ins, then the
    ``scenarios/*.yaml`` beside the ``SPEC`` module of each plant package
    (`ucm_dynamics.plants.package_entries`; ``ucm_double_pendulum/scenarios/`` for
    ``ucm_double_pendulum.plant``), named by file stem. A built-in name, or one an earlier
    package took, is not replaced; a package that does not import has none here (using its
    plant names it, `plants.get`)."""
    out = _yaml_files(_builtin_dir())
    for module in plants.package_entries().values():
        try:
            folder = resources.files(module.rpartition('.')[0] or module) / 'scenarios'
            found = _yaml_files(folder)
        except Exception:  # a broken package must not take the catalogue down
            continue
        for name, path in found.items():
            out.setdefault(name, path)
    return out


def descriptions() -> list[tuple[str, str]]:
    """``(name, one-line description)`` of every scenario of the `catalogue`."""
    return [
        (name, str(parse_yaml(path.read_text(), f'scenario {name}').get('description', '')))
        for name, path in catalogue().items()
    ]


#: largest scenario file read [bytes]: the biggest schema written out (10^5 coordinates
#: with every array explicit, `ucm show --expand`) takes 11 MB
MAX_SCENARIO_BYTES = 32 * 2**20
#: memory the YAML loader takes per byte of text (its nodes and marks; measured ~45) [1]
YAML_BYTES_PER_BYTE = 45


def _check_file_size(path: Path) -> None:
    """Refuse a scenario file too large to parse, from its size (before reading it)."""
    size = path.stat().st_size
    if size > MAX_SCENARIO_BYTES:
        raise ScenarioError(
            f'`SCENARIO` {path} is {size / 1e6:.3g} MB: parsing it would take '
            f'~{size * YAML_BYTES_PER_BYTE / 1e9:.2g} GB of memory; a scenario file may '
            f'hold at most {MAX_SCENARIO_BYTES / 1e6:.3g} MB (10^5 coordinates written out '
            'take 11 MB): draw large arrays from a seed (a `random` field of the plant, '
            '`initial.random_range`) or give a sparse map'
        )


def did_you_mean(word: str, choices: Iterable[str]) -> str:
    """`` (did you mean X?)`` for the closest of `choices` to a mistyped `word` (difflib),
    or '' when none is close."""
    close = difflib.get_close_matches(word, list(choices), n=1, cutoff=0.6)
    return f' (did you mean {close[0]}?)' if close else ''


def read_raw(name_or_path: str) -> dict:
    """The raw mapping of a scenario of the `catalogue` (built-in or a plant package's) or
    a YAML file (no defaults, no checks)."""
    known = catalogue()
    if name_or_path in known:
        text = known[name_or_path].read_text()
        return parse_yaml(text, f'scenario {name_or_path}')
    path = Path(name_or_path)
    if not path.is_file():
        raise ScenarioError(
            f'`SCENARIO` must be a scenario name (see `ucm list`) or a YAML file; '
            f'{name_or_path!r} is neither{did_you_mean(name_or_path, known)}'
        )
    _check_file_size(path)
    raw = parse_yaml(path.read_text(), f'`SCENARIO` {path}')
    if not isinstance(raw, dict):
        raise ScenarioError(f'`SCENARIO` {path} must hold a mapping of fields')
    return raw


# ---------------------------------------------------------------------------------------
# validation


def parse_overrides(pairs: Iterable[str]) -> dict[str, Any]:
    """Turn ``['key=value', ...]`` into ``{key: YAML-1.2-parsed value}``."""
    out: dict[str, Any] = {}
    for pair in pairs:
        if '=' not in pair:
            raise ScenarioError(f'`--set` takes key=value; got {pair!r}')
        key, text = pair.split('=', 1)
        out[key.strip()] = parse_yaml(text, f'`--set {key}`: {_short(text)}')
    return out


def _short(text: str, limit: int = 40) -> str:
    """`text` quoted, cut to `limit` characters (a one-line message stays one line)."""
    return repr(text if len(text) <= limit else text[:limit] + '...')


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
        span = f'{low}{bound_text(field.lo)}, {bound_text(field.hi)}]'
        raise ScenarioError(f'`{field.name}` must lie in {span}{unit}; got {value}')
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
    if field.kind == 'strs':
        if not isinstance(value, list | tuple) or not all(isinstance(s, str) for s in value):
            raise ScenarioError(f'`{field.name}` must be a list of strings; got {value!r}')
        bad = [s for s in value if field.choices and s not in field.choices]
        if bad:
            raise ScenarioError(
                f'`{field.name}` entries must be one of {", ".join(field.choices)}; got {bad[0]!r}'
            )
        return list(value)
    if field.kind == 'mapping':
        if not isinstance(value, Mapping) or not all(isinstance(k, str) for k in value):
            raise ScenarioError(f'`{field.name}` must be a mapping of names to values')
        return dict(value)
    if field.kind == 'mappings':
        if not isinstance(value, list | tuple) or not all(isinstance(x, Mapping) for x in value):
            raise ScenarioError(f'`{field.name}` must be a list of mappings')
        return [dict(x) for x in value]
    if field.kind == 'matrix':
        if not isinstance(value, list | tuple) or not all(
            isinstance(row, list | tuple) for row in value
        ):
            raise ScenarioError(f'`{field.name}` must be a list of lists of numbers')
        return [[_number(field, x, False) for x in row] for row in value]
    integer = field.kind == 'ints'
    if isinstance(value, Mapping):
        if not field.sparse:
            raise ScenarioError(f'`{field.name}` must be a number or a list')
        index = Field(f'{field.name} index', 'int', 1, '', lo=1, strict=False)
        return {int(_number(index, k, True)): _number(field, v, integer) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_number(field, v, integer) for v in value]
    return _number(field, value, integer)


def resolve(raw: Mapping, overrides: Mapping[str, Any] | None = None) -> dict:
    """Fill defaults, apply overrides and check every field; return the nested mapping."""
    raw = copy.deepcopy(dict(raw))
    overrides = dict(overrides or {})
    fields = _fields_of(overrides.pop('plant', raw.get('plant')))
    sparse = frozenset(name for name, f in fields.items() if f.sparse or f.kind in LEAF_KINDS)
    for key, value in overrides.items():
        parent = fields.get(key.rpartition('.')[0])
        if key not in fields and not (parent is not None and parent.kind == 'mapping'):
            raise ScenarioError(
                f'`{key}` is not a scenario field{did_you_mean(key, fields)} '
                '(see docs/scenarios.md)'
            )
        _set(raw, key, value)  # a key of a mapping field (`control.params.A`) sets that key
    flat = flatten(raw, sparse)
    for key in flat:
        if key not in fields:
            raise ScenarioError(
                f'`{key}` is not a scenario field{did_you_mean(key, fields)} '
                '(see docs/scenarios.md)'
            )
    resolved: dict = {}
    for name, field in fields.items():
        value = flat.get(name, copy.deepcopy(field.default))
        _set(resolved, name, _check_field(field, value))
    return resolved


def _from_ros_value(field: Field, value: Any) -> Any:
    if isinstance(value, tuple | np.ndarray) or type(value).__name__ == 'array':
        value = list(value)
    if field.kind == 'optional_float' and not value:
        return None
    if field.kind in ('matrix', *LEAF_KINDS) and isinstance(value, str):
        return parse_yaml(value, f'`{field.name}`')
    if field.kind == 'strs' and value == ['']:
        return []
    return value


def from_ros_params(flat: Mapping[str, Any]) -> Scenario:
    """Rebuild a scenario from flat ROS parameters (the inverse of `to_ros_params`)."""
    fields = _fields_of(flat.get('plant'))
    raw: dict = {}
    for key, value in flat.items():
        field = fields.get(key)
        if field is None:
            raise ScenarioError(
                f'`{key}` is not a scenario field{did_you_mean(key, fields)} '
                '(see docs/scenarios.md)'
            )
        _set(raw, key, _from_ros_value(field, value))
    return build(resolve(raw))


def ros_parameter_specs(plant: str) -> list[Field]:
    """The schema fields a node declares as ROS parameters (for descriptors and ranges)."""
    return list(_fields_of(plant).values())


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
    """Build the model, initial state and law of a resolved scenario mapping (refused first
    when the plant's estimate says it would not fit in memory, `check_build_memory`)."""
    check_build_memory(data)
    if data['control']['law'] == OBJECTIVE_LAW:  # any plant: `ucm_dynamics.objectives`
        from ucm_dynamics.objectives.scenario import build_objective

        scenario = build_objective(data, plants.get(data['plant']).build)
    else:
        scenario = plants.get(data['plant']).build(data)
    run = data['run']
    if run['control_period'] is not None and run['control_period'] > run['duration']:
        raise ScenarioError('`run.control_period` must not exceed `run.duration`')
    return scenario


def check_build_memory(data: dict) -> None:
    """Refuse (one-line ScenarioError with the estimate) a resolved scenario whose model
    would take more memory than a run may (`ucm_dynamics.memory.available_bytes`)."""
    estimate = plants.get(data['plant']).build_memory
    if estimate is None:
        return
    need, name, what = estimate(data)
    try:
        avail = memory.available_bytes()
    except ValueError as exc:
        raise ScenarioError(str(exc)) from None
    if avail is not None and need > avail:
        value = flatten(data).get(name)
        raise ScenarioError(
            f'`{name}` = {value}: this {data["plant"]} would take ~{memory.size_text(need)} '
            f'of memory ({what}), {memory.budget_text()}; make `{name}` smaller'
        )


def integrator_config(data: dict) -> IntegratorConfig:
    """The `IntegratorConfig` of a resolved scenario mapping (one-line ScenarioError)."""
    integ = data['integrator']
    implicit = {  # fields of the plants that declare them (generalized_alpha)
        name: integ[name] for name in ('rho_inf', 'newton_tol', 'max_iterations') if name in integ
    }
    try:
        return IntegratorConfig(
            integ['method'], integ['dt'], integ['rtol'], integ['atol'], **implicit
        )
    except ValueError as exc:
        raise ScenarioError(str(exc).replace('`', '`integrator.', 1)) from None


def reraise_as(prefix: str):
    """A context manager: a model's ``ValueError('`x` ...')`` -> ScenarioError naming
    ``prefix.x`` (the model names its argument; the user knows the scenario field)."""
    return _Reraise(prefix)


class _Reraise:
    def __init__(self, prefix: str) -> None:
        self.prefix = prefix

    def __enter__(self) -> None:
        return None

    def __exit__(self, kind, exc, tb) -> bool:
        if kind is not None and issubclass(kind, ValueError) and kind is not ScenarioError:
            raise ScenarioError(_prefixed(str(exc), self.prefix)) from None
        return False


def _prefixed(message: str, prefix: str) -> str:
    """`message` with its first quoted name under `prefix` (`x` -> `prefix.x`); a name
    already under it stays as it is."""
    first = message.find('`')
    if first >= 0 and message.startswith(f'`{prefix}.', first):
        return message
    return message.replace('`', f'`{prefix}.', 1)


@dataclass(frozen=True)
class ZeroLaw(Law):
    """The uncontrolled plant: ``u = 0``."""

    n: int
    is_zero = True

    def __call__(self, t: float, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        return np.zeros(self.n)

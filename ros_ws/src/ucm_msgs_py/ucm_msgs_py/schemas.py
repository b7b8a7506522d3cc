"""ros2msg schema text and type hashes for MCAP, built from the installed interface files.

MCAP readers of the rosbag2 family (rosbags, mcap_ros2, Foxglove) decode a channel from its
schema alone, so the schema must carry the complete definition, exactly as rosbag2 builds it
(rosbag2_cpp ``LocalMessageDefinitionSource::get_full_text``):

1. the top-level ``share/<pkg>/msg/<Type>.msg`` verbatim;
2. then every dependency once, depth-first, the dependencies of each definition visited in
   sorted order; each is preceded by ``\\n``, a line of 80 ``=`` and ``MSG: <pkg>/<Type>``
   (the name as it appears in a field, completed with the package of the referring file).

The RIHS01 type hash (``topic_type_hash`` channel metadata) is read from the ``.json`` file
that rosidl generates next to the ``.msg``; it equals what a live publisher announces. A
type of a package without a wheel (`VENDORED`: tf2_msgs/msg/TFMessage) carries both here.
"""

from __future__ import annotations

from functools import cache
import importlib
import json
import os
from pathlib import Path
import re
import sys

# A field type at the start of a line, with an optional array suffix ([], [3], [<=3]).
_FIELD_TYPE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_PRIMITIVES = frozenset(
    [
        'bool',
        'byte',
        'char',
        'float32',
        'float64',
        'int8',
        'uint8',
        'int16',
        'uint16',
        'int32',
        'uint32',
        'int64',
        'uint64',
        'string',
    ]
)
#: types of packages without a Jazzy wheel, written by ucm itself (`ucm_msgs_py.tf`): their
#: .msg text (Jazzy's, verbatim) and RIHS01 hash (rosbags' Jazzy type store gives the same:
#: tests/unit/test_tf.py)
VENDORED = {
    ('tf2_msgs', 'TFMessage'): (
        'geometry_msgs/TransformStamped[] transforms\n',
        'RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087',
    ),
}
_NAME = re.compile(r'^([A-Za-z][A-Za-z0-9_]*)/(?:(msg)/)?([A-Za-z][A-Za-z0-9_]*)$')
_DELIMITER = '=' * 80


def split_type_name(type_name: str) -> tuple[str, str]:
    """Split ``pkg/msg/Type`` or ``pkg/Type`` into ``(pkg, Type)``."""
    match = _NAME.match(type_name) if isinstance(type_name, str) else None
    if match is None:
        raise ValueError(
            f'`type_name` must look like "pkg/msg/Type" or "pkg/Type", got {type_name!r}'
        )
    return match.group(1), match.group(3)


def full_type_name(type_name: str) -> str:
    """Return the ``pkg/msg/Type`` form of a message type name."""
    package, name = split_type_name(type_name)
    return f'{package}/msg/{name}'


def _prefixes() -> list[Path]:
    """Install prefixes to search: AMENT_PREFIX_PATH, then this interpreter's prefix."""
    paths = [Path(p) for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    paths.append(Path(sys.prefix))
    return list(dict.fromkeys(paths))


@cache
def interface_file(package: str, name: str, suffix: str) -> Path:
    """Locate ``share/<package>/msg/<name><suffix>`` in the install prefixes."""
    for prefix in _prefixes():
        path = prefix / 'share' / package / 'msg' / f'{name}{suffix}'
        if path.is_file():
            return path
    raise ValueError(
        f'`type_name` {package}/msg/{name}: no {name}{suffix} under share/{package}/msg in '
        f'{[str(p) for p in _prefixes()]}'
    )


@cache
def _definition(package: str, name: str) -> tuple[str, tuple[str, ...]]:
    """Return the .msg text of a type and its dependencies (``pkg/Type``), sorted."""
    if (package, name) in VENDORED:
        text = VENDORED[package, name][0]
    else:
        text = interface_file(package, name, '.msg').read_text()
    deps = set()
    for field_type in _FIELD_TYPE.findall(text):
        if field_type in _PRIMITIVES:
            continue
        deps.add(field_type if '/' in field_type else f'{package}/{field_type}')
    return text, tuple(sorted(deps))


@cache
def schema_text(type_name: str) -> str:
    """Return the complete ros2msg definition of `type_name`, as rosbag2 writes it to MCAP.

    Parameters
    ----------
    type_name : str
        ``pkg/msg/Type`` (or ``pkg/Type``), e.g. ``'sensor_msgs/msg/JointState'``.

    Returns
    -------
    str
        The top-level definition followed by each dependency section.
    """
    seen: set[str] = set()

    def append(package: str, name: str, depth: int) -> str:
        if depth <= 0:
            raise ValueError(f'`type_name` {type_name}: dependency cycle or nesting too deep')
        text, deps = _definition(package, name)
        parts = [text]
        for dep in deps:
            if dep in seen:
                continue
            seen.add(dep)
            dep_package, dep_name = split_type_name(dep)
            parts.append(f'\n{_DELIMITER}\nMSG: {dep}\n')
            parts.append(append(dep_package, dep_name, depth - 1))
        return ''.join(parts)

    package, name = split_type_name(type_name)
    return append(package, name, 50)


@cache
def type_hash(type_name: str) -> str:
    """Return the RIHS01 type hash of `type_name` (``'RIHS01_<64 hex>'``)."""
    package, name = split_type_name(type_name)
    if (package, name) in VENDORED:
        return VENDORED[package, name][1]
    data = json.loads(interface_file(package, name, '.json').read_text())
    wanted = f'{package}/msg/{name}'
    for entry in data['type_hashes']:
        if entry['type_name'] == wanted:
            return entry['hash_string']
    raise ValueError(f'`type_name` {type_name}: no hash for {wanted} in its .json file')


@cache
def message_class(type_name: str) -> type:
    """Import the Python class of a message type: ``sensor_msgs/msg/JointState`` ->
    ``sensor_msgs.msg.JointState`` (no rosidl_runtime_py needed)."""
    package, name = split_type_name(type_name)
    try:
        return getattr(importlib.import_module(f'{package}.msg'), name)
    except (ImportError, AttributeError) as exc:
        raise ValueError(f'`type_name` {type_name}: no Python message class ({exc})') from None


def type_name_of(msg: object) -> str:
    """Return ``pkg/msg/Type`` of a message instance or class."""
    cls = msg if isinstance(msg, type) else type(msg)
    package = cls.__module__.split('.')[0]
    if not hasattr(cls, '_TYPE_SUPPORT') and not hasattr(cls, 'get_fields_and_field_types'):
        raise ValueError(f'`msg` must be a ROS message, got {cls.__name__}')
    return f'{package}/msg/{cls.__name__}'

"""The plant seam: code outside the plant folders never names a plant; every registered
plant is complete.

Every module of ``ros_ws/src`` outside the plant folders (``ucm_dynamics/<plant>/``) is
parsed with `ast`, and its code (names, attributes, arguments, imports, string constants
that are not docstrings) may not hold a plant's word. Docstrings and comments may: they
explain, they do not branch. The plants' own entry points (the one-line node aliases
``ucm_plants.<plant>``, ``ucm_controllers.<law>``) and the registry's `_ENTRIES` lines are
the plants' by definition.
"""

from __future__ import annotations

import ast
from pathlib import Path
import re

import pytest

from ucm_dynamics import plants, scenarios

SRC = Path(__file__).resolve().parents[2] / 'ros_ws' / 'src'
PLANT_FOLDERS = [SRC / 'ucm_dynamics' / 'ucm_dynamics' / d for d in ('lattice', 'gyro', 'beam')]
#: words that name a plant or one plant's physics
PLANT_WORDS = frozenset({'lattice', 'gyro', 'gyros', 'beam', 'toda', 'fpu', 'ancf'})


def _entry_point_modules() -> set[str]:
    """The built-in plants' ``python -m`` aliases (plant node, controllers)."""
    modules = set()
    for name in plants.names():
        spec = plants.get(name)
        modules.add(spec.node_module)
        modules |= {c.module for c in spec.controllers.values()}
    return modules


def _module_name(path: Path) -> str:
    package_root = path.relative_to(SRC).parts[1:]  # drop the ros_ws/src/<pkg>/ level
    return '.'.join(package_root)[: -len('.py')].removesuffix('.__init__')


def generic_modules() -> list[Path]:
    aliases = _entry_point_modules()
    out = []
    for path in sorted(SRC.glob('*/*/**/*.py')):
        if any(folder in path.parents for folder in PLANT_FOLDERS):
            continue
        if _module_name(path) in aliases:
            continue
        out.append(path)
    return out


def _docstrings(tree: ast.AST) -> set[int]:
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef | ast.AsyncFunctionDef):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant):
                found.add(id(body[0].value))
    return found


def _words(text: str) -> set[str]:
    """Lower-case words of an identifier or string (``beam_tracking`` -> beam, tracking;
    ``GyroSystem`` -> gyro, system; ``ucm_dynamics.lattice.plant`` -> ...)."""
    return {w.lower() for w in re.split(r'[^A-Za-z0-9]+|(?<=[a-z0-9])(?=[A-Z])', text) if w}


def _registry_lines(tree: ast.AST) -> set[int]:
    """Line numbers of the registry's built-in entries (`plants._ENTRIES`)."""
    for node in ast.walk(tree):
        if isinstance(node, ast.AnnAssign) and getattr(node.target, 'id', '') == '_ENTRIES':
            return set(range(node.lineno, node.end_lineno + 1))
    return set()


def plant_words_in_code(source: str) -> list[tuple[int, str]]:
    """``(line, text)`` of every piece of code in `source` that names a plant."""
    tree = ast.parse(source)
    docstrings, registry = _docstrings(tree), _registry_lines(tree)
    hits = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Name):
            texts = [node.id]
        elif isinstance(node, ast.Attribute):
            texts = [node.attr]
        elif isinstance(node, ast.arg):
            texts = [node.arg]
        elif isinstance(node, ast.keyword):
            texts = [node.arg or '']
        elif isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            texts = [node.name]
        elif isinstance(node, ast.alias):
            texts = [node.name, node.asname or '']
        elif isinstance(node, ast.ImportFrom):
            texts = [node.module or '']
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            texts = [] if id(node) in docstrings else [node.value]
        else:
            continue
        line = getattr(node, 'lineno', 0)
        if line in registry:
            continue
        hits += [(line, text[:60]) for text in texts if _words(text) & PLANT_WORDS]
    return hits


@pytest.mark.parametrize('path', generic_modules(), ids=lambda p: str(p.relative_to(SRC)))
def test_generic_code_names_no_plant(path):
    hits = plant_words_in_code(path.read_text())
    assert not hits, f'{path.relative_to(SRC)} names a plant in code: {hits}'


def test_the_seam_reads_every_generic_module():
    """The modules a list of files never read are parsed too."""
    read = {p.name for p in generic_modules()}
    for name in ('integrators.py', 'generalized_alpha.py', 'mcap_writer.py', 'sim_clock.py',
                 'cli.py', 'plant_node.py', 'controller_node.py', 'plants.py'):  # fmt: skip
        assert name in read, name


def test_the_checker_sees_code_and_not_docstrings_or_comments():
    clean = (
        '"""The lattice, gyros and beam are plants."""\n# a beam comment\nx = plants.get(name)\n'
    )
    assert plant_words_in_code(clean) == []
    assert plant_words_in_code('if name == "beam":\n    pass\n') == [(1, 'beam')]
    assert plant_words_in_code('from ucm_dynamics.gyro import model\n') == [
        (1, 'ucm_dynamics.gyro')
    ]
    assert plant_words_in_code('def f(lattice_n):\n    return GyroSystem\n') == [
        (1, 'lattice_n'),
        (2, 'GyroSystem'),
    ]


@pytest.mark.parametrize('name', plants.names())
def test_every_plant_entry_is_complete(name):
    spec = plants.get(name)
    assert spec.name == name
    fields = [f.name for f in spec.fields]
    assert len(fields) == len(set(fields)), 'duplicate field'
    for common in ('name', 'plant', 'control.law', 'integrator.method', 'run.duration',
                   'run.record_period', 'run.control_period'):  # fmt: skip
        assert common in fields
    for law, controller in spec.controllers.items():
        assert law in next(f for f in spec.fields if f.name == 'control.law').choices
        __import__(controller.module)  # the entry point exists
    __import__(spec.node_module)


def test_unknown_plant_is_a_one_line_error():
    with pytest.raises(scenarios.ScenarioError, match='`plant` must be one of'):
        scenarios.resolve({'plant': 'pendulum'})

"""Where the beam's compiled functions come from: the ahead-of-time module, else numba's JIT.

A Verlet run calls two compiled functions from Python (the elastic force and energy), a
generalized-alpha run three (the reduced force, the energy and the loop of steps,
`ENTRY_POINTS`). ``scripts/setup`` compiles them ahead of time (``python -m
ucm_dynamics.beam.build_kernels``, ~20 s with numba's cache warm, ~80 s without) into one
extension module (`ucm_dynamics.ahead_of_time`); `function` returns its functions when it
was built from the kernels' sources as they are now, which saves a run through the CLI
about 1 s of start-up (numba's import and initialisation). Otherwise, and for every other
kernel (`jit`), it returns numba's dispatcher, saying first when numba will compile it.
"""

from __future__ import annotations

import importlib
import importlib.util
from pathlib import Path
from types import ModuleType

from ucm_dynamics import ahead_of_time

NAME = 'ucm_beam_kernels'
#: the modules of the kernels, searched in this order by `jit`
KERNEL_MODULES = ('ucm_dynamics.beam.elastic_numba', 'ucm_dynamics.beam.implicit_numba')
#: the functions runs call from Python, compiled ahead of time -> their module
ENTRY_POINTS = {
    '_force_serial': 'ucm_dynamics.beam.elastic_numba',
    '_energy_serial': 'ucm_dynamics.beam.elastic_numba',
    '_reduced_force': 'ucm_dynamics.beam.elastic_numba',
    'advance_steps': 'ucm_dynamics.beam.implicit_numba',
}
#: the files the kernels compile in, and the build's own (the key of the module)
_SOURCE_MODULES = (
    'ucm_dynamics.ahead_of_time',
    'ucm_dynamics.beam.compiled',
    'ucm_dynamics.beam.build_kernels',
    'ucm_dynamics.beam.elastic_numba',
    'ucm_dynamics.beam.elastic_compiled',
    'ucm_dynamics.beam.implicit_numba',
    'ucm_dynamics.band_kernels',
    'ucm_dynamics.generalized_alpha',
)
#: the compile notices of the kernel modules (the first dispatch of a module's kernels)
_NOTICES = {
    'ucm_dynamics.beam.elastic_numba': '_COMPILE_NOTICE',
    'ucm_dynamics.beam.implicit_numba': 'COMPILE_NOTICE',
}

_functions: dict[str, object] = {}
_module: list[ModuleType | None] = []  # [] until looked for, then [module or None]


def sources() -> list[Path]:
    """The kernels' source files, found without importing them (nor numba)."""
    return [Path(importlib.util.find_spec(name).origin) for name in _SOURCE_MODULES]


def ahead_of_time_module() -> ModuleType | None:
    """The module built for the sources as they are, or None (looked for once)."""
    if not _module:
        _module.append(ahead_of_time.load(NAME, sources()))
    return _module[0]


def jit(name: str):
    """numba's dispatcher of kernel `name` (imports numba), after the compile notice of its
    module when numba will compile rather than load it."""
    for module_name in KERNEL_MODULES:
        module = importlib.import_module(module_name)
        if hasattr(module, name):
            notice = getattr(module, _NOTICES[module_name])
            if notice.pending:
                notice()
            return getattr(module, name)
    raise AttributeError(f'no beam kernel named {name!r}')


def function(name: str):
    """Entry point `name` of `ENTRY_POINTS`: compiled ahead of time when built, else `jit`."""
    found = _functions.get(name)
    if found is None:
        if name not in ENTRY_POINTS:
            raise KeyError(f'{name!r} is not an entry point; use jit({name!r})')
        module = ahead_of_time_module()
        found = getattr(module, name) if module is not None else jit(name)
        _functions[name] = found
    return found

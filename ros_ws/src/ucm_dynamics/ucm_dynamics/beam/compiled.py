"""Where the beam's compiled functions come from: the ahead-of-time module, else numba's JIT.

A Verlet run calls two compiled functions from Python (the elastic force and energy), a
generalized-alpha run three (the reduced force, the energy and the loop of steps,
`ENTRY_POINTS`). ``scripts/setup`` compiles them ahead of time (``python -m
ucm_dynamics.beam.compiled``, ~20 s with numba's cache warm, ~80 s without) into one
extension module (`ucm_dynamics.ahead_of_time`); `function` returns its functions when it
was built from the kernels' sources as they are now, which saves a run through the CLI
about 1 s of start-up (numba's import and initialisation). Otherwise, and for every other
kernel (`jit`), it returns numba's dispatcher, saying first when numba will compile it.
"""

from __future__ import annotations

import argparse
import hashlib
import importlib
import importlib.util
from pathlib import Path
import sys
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


def _representative_calls() -> dict[str, object]:
    """Call every entry point once through the JIT (a 2-element beam, both methods): each
    dispatcher then holds the one signature the runs use. Returns name -> dispatcher."""
    from ucm_dynamics.beam import BeamModel
    from ucm_dynamics.beam.implicit import BeamSystem
    from ucm_dynamics.integrators import integrate_implicit

    beam = BeamModel.from_params(n_elements=2, element='classical', integration='sri',
                                 clamp='full', backend='numba')  # fmt: skip
    q0, v0 = beam.initial_state()
    beam.accel(0.0, q0, v0)  # the force
    beam.energy(q0, v0)  # the energy
    integrate_implicit(BeamSystem.of(beam), (0.0, 2e-4), q0, v0, dt=1e-4, record_period=1e-4)
    return {name: getattr(importlib.import_module(module), name)
            for name, module in ENTRY_POINTS.items()}  # fmt: skip


def build(folder: Path) -> Path:
    """Compile `ENTRY_POINTS` ahead of time into `folder` (`ucm_dynamics.ahead_of_time`)."""
    _module[:] = [None]  # this process must use (and so type) the JIT
    return ahead_of_time.build(NAME, _representative_calls(), sources(), folder)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog='python -m ucm_dynamics.beam.compiled',
        description='Compile the beam kernels ahead of time (scripts/setup does this).',
    )
    parser.add_argument(
        '--check', action='store_true', help='exit 0 if the module is up to date, else 1'
    )
    args = parser.parse_args(argv)
    folder = ahead_of_time.directory()
    if folder is None:
        parser.error(f'{ahead_of_time.DIRECTORY_VARIABLE} is not set (scripts/env.sh sets it)')
    if args.check:
        return 0 if ahead_of_time.load(NAME, sources()) is not None else 1
    try:
        path = build(folder)
    except Exception as error:  # any failure leaves the JIT in charge, as without a module
        print(f'[ucm] the ahead-of-time build failed: {type(error).__name__}: {error}',
              file=sys.stderr)  # fmt: skip
        status = 1
    else:
        print(f'[ucm] compiled the beam kernels ahead of time: {path}', file=sys.stderr)
        status = 0
    _stamp(folder)
    return status


def _stamp(folder: Path) -> None:
    """What ``scripts/setup`` compares to decide on a rebuild: the sources' paths
    (``sources.txt``) and the sha256 of their contents in that order (``stamp``)."""
    paths = sources()
    folder.mkdir(parents=True, exist_ok=True)
    (folder / 'sources.txt').write_text(''.join(f'{path}\n' for path in paths))
    digest = hashlib.sha256(b''.join(path.read_bytes() for path in paths)).hexdigest()
    (folder / 'stamp').write_text(digest + '\n')


if __name__ == '__main__':
    sys.exit(main())

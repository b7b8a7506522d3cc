"""numba kernels compiled ahead of time into an extension module that loads without numba.

Why. A process that calls a numba kernel first imports numba (0.3 s on the 2-core machine),
initialises its compiler's registries (0.35 s; they import scipy.linalg for numba's BLAS
check, another 0.3 s) and loads the cached machine code (0.1 s for a large step loop):
about 1 s before the first step, paid by every run through the CLI. For a plant whose run
integrates in ~2 s, that second is a third of the whole process (docs/architecture.md says
which kernels are compiled so, and where the measurements are).

How. `build` compiles chosen entry points with ``numba.pycc`` into one extension module:
the same numba pipeline, LLVM and host CPU as the JIT, each entry point compiled with its
own ``njit`` options, so the module computes the same bits (each user tests it). `load`
imports that module from ``UCM_AOT_DIR`` (``scripts/env.sh``: ``.venv/aot``) when it was
built from the sources as they are now, else returns None and the caller uses the JIT. The
module's name carries a digest of its sources, the numba release and the CPU (`key`): an
edited kernel never loads old machine code. The user's build module (run by
``scripts/setup``) types the entry points and rebuilds the module when its sources change.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
import contextlib
import hashlib
import importlib.util
import inspect
import os
from pathlib import Path
import sys
import tempfile
from types import ModuleType

from ucm_dynamics.jit_cache import sources_digest

#: where the modules are; unset: nothing is loaded or built
DIRECTORY_VARIABLE = 'UCM_AOT_DIR'


def directory() -> Path | None:
    """The directory of the ahead-of-time modules (``$UCM_AOT_DIR``), or None."""
    value = os.environ.get(DIRECTORY_VARIABLE)
    return Path(value) if value else None


def _numba_release() -> list[Path]:
    """numba's version file, found without importing numba (none if numba is missing)."""
    spec = importlib.util.find_spec('numba')
    if spec is None or not spec.origin:
        return []
    return [Path(spec.origin).with_name('_version.py')]


#: numba's target overrides (numba.config): the JIT compiles for these instead of the host
_TARGET_VARIABLES = ('NUMBA_CPU_NAME', 'NUMBA_CPU_FEATURES')


def _target_cpu() -> str:
    """The CPU the JIT compiles for: ``NUMBA_CPU_NAME`` (e.g. ``generic``), else the host."""
    return os.environ.get('NUMBA_CPU_NAME') or 'host'


def _cpu() -> str:
    """The CPU's model and flags, and numba's target overrides if set (the JIT compiles for
    that target, and so does `build`): a module built for another target is not loaded."""
    overrides = ''.join(f'{name}={os.environ[name]}\n' for name in _TARGET_VARIABLES
                        if os.environ.get(name))  # fmt: skip
    return _host_cpu() + overrides


def _host_cpu() -> str:
    """The host CPU's model and flags."""
    try:
        with open('/proc/cpuinfo', encoding='utf-8', errors='replace') as cpuinfo:
            found = {}
            for line in cpuinfo:
                field = line.split(':', 1)[0].strip()
                if field in ('model name', 'flags'):
                    found.setdefault(field, line)
                if len(found) == 2:
                    break
        return ''.join(found.values())
    except OSError:
        import platform

        return platform.processor()


def key(sources: Sequence[str | os.PathLike]) -> str:
    """16 hex digits naming a module built from `sources` with this Python, this numba
    release and for this CPU."""
    parts = [sources_digest([*sources, *_numba_release()]), sys.version, _cpu()]
    return hashlib.sha256('\0'.join(parts).encode()).hexdigest()[:16]


def module_name(name: str, sources: Sequence[str | os.PathLike]) -> str:
    """The extension module's name: `name` and the `key` of its sources."""
    return f'{name}_{key(sources)}'


def load(name: str, sources: Sequence[str | os.PathLike]) -> ModuleType | None:
    """The module `build` made of `sources` as they are now, or None (none built, or
    built from other sources, another numba or another CPU)."""
    folder = directory()
    if folder is None:
        return None
    full = module_name(name, sources)
    if full in sys.modules:
        return sys.modules[full]
    for path in sorted(folder.glob(f'{full}.*.so')) if folder.is_dir() else ():
        spec = importlib.util.spec_from_file_location(full, path)
        if spec is None or spec.loader is None:
            continue
        module = importlib.util.module_from_spec(spec)
        try:
            spec.loader.exec_module(module)
        except ImportError:
            continue  # a broken or foreign file: the JIT serves
        sys.modules[full] = module
        return module
    return None


def build(
    name: str,
    entry_points: Mapping[str, object],
    sources: Sequence[str | os.PathLike],
    folder: Path,
) -> Path:
    """Compile `entry_points` (name -> numba dispatcher, each compiled for exactly one
    signature, e.g. by a representative call) into ``folder/<module_name>.so``; older
    modules of `name` there are removed. Returns the path.

    Each entry point is exported through a wrapper of the same parameters that calls the
    dispatcher: pycc compiles the exported function itself with numba's default options,
    the dispatcher keeps its own (``error_model``, ``fastmath``), hence the JIT's bits.
    The wrappers release the GIL while they compute, as the JIT's ``nogil=True`` kernels
    do: an embedded run writes its last block in a worker thread meanwhile
    (``ucm_bringup.embedded.BlockThread``). pycc has no option for it, so its compiler's
    flags are given ``release_gil`` for the build (`_releasing_the_gil`).
    """
    from numba.core import typing
    from numba.pycc import CC

    full = module_name(name, sources)
    folder.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=folder) as scratch:
        compiler = CC(full, source_module=__name__)
        compiler.output_dir = scratch
        compiler.target_cpu = _target_cpu()  # the JIT's: the same instructions, the same bits
        for export, dispatcher in entry_points.items():
            signatures = dispatcher.signatures
            if len(signatures) != 1:
                raise RuntimeError(
                    f'{export}: expected one compiled signature to export, got {len(signatures)}'
                )
            (argument_types,) = signatures
            result = dispatcher.overloads[argument_types].signature.return_type
            parameters = list(inspect.signature(dispatcher.py_func).parameters)
            arguments = ', '.join(parameters)
            namespace = {'kernel': dispatcher}
            exec(f'def {export}({arguments}):\n    return kernel({arguments})\n', namespace)
            signature = typing.signature(result, *argument_types)
            compiler.export(export, signature)(namespace[export])
        with _releasing_the_gil():
            compiler.compile()
        (made,) = Path(scratch).glob(f'{full}.*.so')
        for old in folder.glob(f'{name}_*.so'):
            old.unlink()
        target = folder / made.name
        made.replace(target)
    return target


@contextlib.contextmanager
def _releasing_the_gil():
    """pycc's exports compiled with numba's ``release_gil`` flag (``nogil=True``): pycc
    builds its compile flags as ``Flags()`` in ``numba.pycc.compiler`` (numba 0.68), so that
    name is replaced by a subclass whose instances release the GIL, for the ``with``."""
    from numba.pycc import compiler

    plain = compiler.Flags

    class ReleasingFlags(plain):
        def __init__(self, *args, **kwargs) -> None:
            super().__init__(*args, **kwargs)
            self.release_gil = True

    compiler.Flags = ReleasingFlags
    try:
        yield
    finally:
        compiler.Flags = plain

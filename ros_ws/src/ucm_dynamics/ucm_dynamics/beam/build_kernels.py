"""Compile the beam's entry points ahead of time: ``python -m ucm_dynamics.beam.build_kernels``.

``scripts/setup`` runs it when the kernels' sources changed (``.venv/aot/stamp``). It types
every entry point of `ucm_dynamics.beam.compiled.ENTRY_POINTS` by one representative call
through numba's JIT (which also fills numba's cache), compiles them into the extension
module of `ucm_dynamics.ahead_of_time`, and stamps the sources. A failure is reported in
one line and stamped too: runs then use the JIT, as without a module.
"""

from __future__ import annotations

import argparse
import hashlib
import importlib
from pathlib import Path
import sys

from ucm_dynamics import ahead_of_time
from ucm_dynamics.beam import compiled


def representative_calls() -> dict[str, object]:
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
            for name, module in compiled.ENTRY_POINTS.items()}  # fmt: skip


def build(folder: Path) -> Path:
    """Compile the entry points ahead of time into `folder` (`ucm_dynamics.ahead_of_time`)."""
    compiled._module[:] = [None]  # this process must use (and so type) the JIT
    return ahead_of_time.build(compiled.NAME, representative_calls(), compiled.sources(), folder)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog='python -m ucm_dynamics.beam.build_kernels',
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
        return 0 if ahead_of_time.load(compiled.NAME, compiled.sources()) is not None else 1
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
    paths = compiled.sources()
    folder.mkdir(parents=True, exist_ok=True)
    (folder / 'sources.txt').write_text(''.join(f'{path}\n' for path in paths))
    digest = hashlib.sha256(b''.join(path.read_bytes() for path in paths)).hexdigest()
    (folder / 'stamp').write_text(digest + '\n')


if __name__ == '__main__':
    sys.exit(main())

"""Work-precision of the beam integrators (issue 13): placeholder, reference only."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys
import time

import numpy as np

from ucm_dynamics.beam import BeamModel
from ucm_dynamics.integrators import integrate

OUT = Path(__file__).resolve().parent / 'out'
N_ELEMENTS = 30
DURATION = 0.5
RECORD = 1e-3
REFERENCE_DT = 1.25e-6


def model() -> BeamModel:
    return BeamModel.from_params(n_elements=N_ELEMENTS, integration='sri', backend='numba')


def reference(duration: float = DURATION, dt: float = REFERENCE_DT) -> dict:
    """Fine Verlet run, cached in benchmarks/out/ (gitignored)."""
    path = OUT / f'beam_reference_{N_ELEMENTS}el_{duration:g}s_verlet_{dt:g}.npz'
    if path.exists():
        data = np.load(path)
        return {k: data[k] for k in data.files}
    beam = model()
    q0, v0 = beam.initial_state()
    wall = time.perf_counter()
    run = integrate(
        lambda t, q, v: beam.accel(t, q, v),
        (0.0, duration),
        q0,
        v0,
        method='verlet',
        dt=dt,
        record_period=RECORD,
    )
    wall = time.perf_counter() - wall
    OUT.mkdir(parents=True, exist_ok=True)
    data = {'t': run.t, 'q': run.q, 'v': run.v, 'wall': np.array(wall)}
    np.savez(path, **data)
    return data


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--reference-only', action='store_true')
    args = parser.parse_args(argv)
    ref = reference()
    print(json.dumps({'reference_wall_s': float(ref['wall']), 'samples': int(ref['t'].size)}))
    return 0 if args.reference_only else 0


if __name__ == '__main__':
    sys.exit(main())

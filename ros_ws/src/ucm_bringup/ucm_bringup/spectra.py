"""``ucm lyapunov SCENARIO [--duration T] [--json]``: Lyapunov spectra of a plant's systems.

The plant's registry entry says which (sub)systems (``lyapunov_systems``: for the gyros the
master and the uncontrolled slave system, spec §3.7); each spectrum comes from
`ucm_dynamics.lyapunov.spectrum` (Benettin with QR every 1 s on the variational equations,
time as a phase coordinate) with the divergence-sum check next to it: the sum of the state
exponents equals the time average of the divergence, whatever the QR details.
"""

from __future__ import annotations

import json
import time

import numpy as np


def spectra(scenario, duration: float) -> list[dict]:
    """One dict per system: label, exponents (θ..., θ'..., τ), sum, mean divergence."""
    from ucm_dynamics import lyapunov

    systems = scenario.spec.analysis.lyapunov_systems
    if systems is None:
        raise ValueError(f'`SCENARIO`: plant {scenario.plant!r} has no Jacobian for `lyapunov`')
    if not duration > 0:
        raise ValueError(f'`--duration` must be positive [s]; got {duration}')
    out = []
    for label, model, q0, v0, variational in systems(scenario):
        start = time.perf_counter()
        result = lyapunov.spectrum(model, q0, v0, duration, variational=variational)
        out.append(
            {
                'system': label,
                'exponents': [float(x) for x in result.state_exponents],
                'tau_exponent': float(result.tau_exponent),
                'sum': float(result.sum),
                'divergence_mean': float(result.divergence_mean),
                'divergence_error': float(result.divergence_error),
                'duration_s': duration,
                'wall_s': time.perf_counter() - start,
            }
        )
    return out


def format_spectra(name: str, rows: list[dict], as_json: bool) -> str:
    if as_json:
        return json.dumps({'scenario': name, 'spectra': rows}, indent=2)
    lines = []
    for row in rows:
        exps = ', '.join(f'{x:+.6f}' for x in row['exponents'])
        lines.append(f'{name} {row["system"]}: [{exps}] 1/s  (tau {row["tau_exponent"]:+.1e})')
        lines.append(
            f'  sum {row["sum"]:+.6f} = <div> {row["divergence_mean"]:+.6f} '
            f'(|difference| {row["divergence_error"]:.1e}); '
            f'{int(np.sum(np.array(row["exponents"]) > 1e-3))} positive; '
            f'T = {row["duration_s"]:g} s, {row["wall_s"]:.1f} s wall'
        )
    return '\n'.join(lines)

"""How reproducible are a lattice run's onset and settling times? (docs/reproduction.md)

Runs one scenario three ways with continuous control and DOP853: the compiled integrator,
scipy's (the same steps to round-off), and scipy's again from q0 changed by one ulp in its
largest entry. Where the three disagree by seconds, the times are set by chaos before the
control acts, not by the model.

    .venv/bin/python benchmarks/lattice_sensitivity.py ex6_mixed 70
"""

from __future__ import annotations

import argparse

import numpy as np

from ucm_dynamics import scenarios
from ucm_dynamics.simulate import simulate_continuous


def settle_time(t: np.ndarray, outside: np.ndarray) -> float | None:
    if outside[-1]:
        return None
    idx = np.flatnonzero(outside)
    return float(t[0] if idx.size == 0 else t[idx[-1] + 1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('scenario')
    parser.add_argument('duration', type=float)
    args = parser.parse_args()
    sc = scenarios.load(args.scenario)
    h_star = sc.data['control']['h_star']
    nudged = sc.q0.copy()
    i = int(np.argmax(np.abs(nudged)))
    nudged[i] = np.nextafter(nudged[i], np.inf)
    runs = (
        ('compiled DOP853', sc.q0, True),
        ('scipy DOP853', sc.q0, False),
        ('scipy DOP853, q0 + 1 ulp', nudged, False),
    )
    for label, q0, compiled in runs:
        rows = []
        simulate_continuous(
            sc.model,
            sc.law,
            q0,
            sc.v0,
            args.duration,
            sc.integrator,
            0.01,
            lambda t, q, v, u, rows=rows: rows.append((t, np.abs(u).max(), sc.model.energy(q, v))),
            compiled=compiled,
        )
        r = np.array(rows)
        onset = r[np.argmax(r[:, 1] > 1), 0]
        error = np.abs(r[:, 2] - h_star)
        print(
            f'{args.scenario}: {label:26s} onset {onset:7.2f} s, 1 % from '
            f'{settle_time(r[:, 0], error > 0.01 * h_star)} s, 0.1 % from '
            f'{settle_time(r[:, 0], error > 0.001 * h_star)} s, H_end {r[-1, 2]:.9f}',
            flush=True,
        )


if __name__ == '__main__':
    main()

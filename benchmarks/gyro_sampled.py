"""Gyro synchronisation under sample-and-hold: sync error versus the control period.

``scripts/bench gyros-sampled [--horizon T] [--periods P,...] [--plot FILE]``: Example 1
(Table 4.1) run as a lockstep ROS graph (clock, plant ``gyros``, controller ``sync``,
recorder) at each control period, the recorded errors e_i = θ_m - θ_i compared with the
continuous (embedded, law inside the right-hand side) run and with the in-process
sample-and-hold simulation of the same period (which the lockstep run equals bit for bit).
Prints a table and writes a PNG (max |e| over the run's last quarter vs P).
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
import tempfile

import numpy as np
from sampled_study import common_stamps, pyplot, record_sampled, run_lockstep

from ucm_dynamics import scenarios


def _sampled_errors(scenario, period: float | None) -> tuple[np.ndarray, np.ndarray]:
    return record_sampled(scenario, period, lambda t, q, v, u: q[0] - q[1:])


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='scripts/bench gyros-sampled')
    parser.add_argument('--horizon', type=float, default=40.0, help='sim time [s]')
    parser.add_argument('--periods', default='0.1,0.05,0.02,0.01,0.005')
    parser.add_argument('--plot', type=Path, default=Path('benchmarks/out/gyro_sampled.png'))
    args = parser.parse_args(argv)
    periods = [float(p) for p in args.periods.split(',')]
    base = {'run.duration': args.horizon, 'run.record_period': 0.1}
    continuous = scenarios.load('gyro_ex1_sine_chain', base)
    rows = []
    with tempfile.TemporaryDirectory(prefix='ucm_gyro_sampled_') as tmp:
        for period in periods:
            sc = scenarios.load('gyro_ex1_sine_chain', {**base, 'run.control_period': period})
            summary, rec = run_lockstep(
                sc, period, Path(tmp) / f'p{period:g}.mcap', 0.1 if period < 0.1 else None
            )
            if not summary.ok:
                print(f'P = {period}: run failed: {summary.reason}', file=sys.stderr)
                return 1
            e_ros = rec.q[:, :1] - rec.q[:, 1:]  # from the states (every kept tick)
            t_in, e_in = _sampled_errors(sc, period)
            keep = common_stamps(t_in, rec.t)
            same = float(np.max(np.abs(e_in[keep] - e_ros)))
            half = rec.t >= 0.75 * args.horizon
            rows.append(
                (period, summary.ticks, summary.ticks_per_s, np.max(np.abs(e_ros[half])), same)
            )
    t_c, e_c = _sampled_errors(continuous, None)
    floor = float(np.max(np.abs(e_c[t_c >= 0.75 * args.horizon])))
    print(f'Ex. 1 (Table 4.1), horizon {args.horizon:g} s; continuous law: max |e| over the '
          f'last quarter {floor:.2e} rad')  # fmt: skip
    print('| P [s] | ticks | ticks/s | max abs(e_i) over the last quarter [rad] | '
          'lockstep - in-process sampled |')  # fmt: skip
    print('|---|---|---|---|---|')
    for period, ticks, rate, err, same in rows:
        print(f'| {period:g} | {ticks} | {rate:.0f} | {err:.2e} | {same:.1f} |')
    plt = pyplot()
    args.plot.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.loglog([r[0] for r in rows], [r[3] for r in rows], 'o-', label='lockstep (sampled)')
    ax.axhline(floor, color='k', ls='--', lw=0.8, label='continuous law')
    ax.set_xlabel('control period P [s]')
    ax.set_ylabel(f'max |e_i| over [{0.75 * args.horizon:g}, {args.horizon:g}] s [rad]')
    ax.set_title('gyro_ex1_sine_chain: synchronisation under sample-and-hold')
    ax.legend()
    fig.tight_layout()
    fig.savefig(args.plot, dpi=110)
    print(f'wrote {args.plot}')
    return 0


if __name__ == '__main__':
    sys.exit(main())

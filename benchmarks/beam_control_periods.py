"""Beam tracking control under sample-and-hold: the longest control period per example.

``scripts/bench beam-control [--examples 1 2 3 4] [--horizon H] [--duration D] [--factor F]
[--tolerance 1e-6] [--bisect N] [--gains A] [--no-ros] [--quick] [--out DIR]``

For each example of thesis ch. 6 (the built-ins ``beam_ctrl_ex1..4``, spec beam.md §12):

1. **Curve.** In-process sample-and-hold runs over H (the law every P, the plant's integrator
   at its fine step in between, `simulate_scenario(control_period=P)`: what the lockstep
   graph does, bit for bit) at P = dt F^j from dt (``--lowest``) to about 1e-3 s. The error is
   ``e = max_t max_rows |phi(t) - phi_ideal(t)|`` over the position rows at the recorded
   ticks, ``phi_ideal = law.ideal_error``: the exact error of the continuous law (zero for
   the examples that start on their constraints, Ex. 3's decaying transient; so the
   transient is subtracted rather than skipped; ``--after T`` also skips t < T). A run that
   trips the `InstabilityGuard` is unstable.
2. **Limit.** P_max: the longest period whose D-second run (0.1 s) stays stable with
   ``e <= tolerance`` (1e-6 m). Grid points from the longest that passed over H downwards
   (a run stops as soon as e exceeds the tolerance), then N geometric bisections between
   the passing point and the next one up.
3. **Over ROS.** The lockstep graph (clock, plant ``beam``, controller ``beam_tracking``,
   recorder) for D at P_max, or, where no period passes, at the longest stable grid period
   (the fewest ticks): its wall time (with the start of the nodes) and ticks/s, the ticking
   time against the in-process run's wall, its error, and its largest difference to the
   in-process run at the common stamps (0: bit for bit).

Writes ``beam_control_periods.png`` (e vs P, the tolerance, the limits), ``.md`` (the table)
and ``.json`` into ``--out`` (benchmarks/out). ``--quick``: two periods, 2 ms, a 2 ms
lockstep run per example (a smoke run, not a result).
"""

from __future__ import annotations

import argparse
from dataclasses import asdict, dataclass, field
import json
import math
from pathlib import Path
import sys
import tempfile
import time

import numpy as np
from sampled_study import common_stamps, pyplot, record_sampled, run_lockstep

from ucm_dynamics import scenarios
from ucm_dynamics.beam.control import BeamInstabilityError
from ucm_dynamics.beam.control_scenario import EXAMPLES

LABELS = (
    'Ex. 1 clamp tip',
    'Ex. 2 pin two nodes',
    'Ex. 3 stabilised circle',
    'Ex. 4 smooth circle',
)


class _ExceededError(Exception):
    """The error passed the tolerance: the run can stop."""


@dataclass
class Point:
    """One sample-and-hold run at `period` [s] over `duration` [s]."""

    period: float
    duration: float
    status: str  # 'ok' | 'exceeded' (e > tolerance, stopped) | 'unstable'
    error: float  # max |phi - phi_ideal| over the position rows up to `t_end` [m]
    t_end: float
    wall_s: float
    message: str = ''
    t: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False)
    phi: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)), repr=False)

    def passes(self, tolerance: float) -> bool:
        return self.status == 'ok' and self.error <= tolerance


def _overrides(duration: float, period: float, record: float, gains: float | None) -> dict:
    out = {
        'run.duration': duration,
        'run.control_period': period,
        'run.record_period': period * max(1, round(record / period)),  # k P: lockstep == here
    }
    if gains is not None:  # (s + A)^2 on every row
        for prefix in ('control.fix_', 'control.track.'):
            out[prefix + 'c'], out[prefix + 'k'] = 2.0 * gains, gains**2
    return out


class Study:
    """The scenario of one example, its position rows and their ideal error."""

    def __init__(self, name: str, record: float, gains: float | None, after: float = 0.0):
        self.name, self.record, self.gains, self.after = name, record, gains, after
        base = scenarios.load(name)
        self.dt, self.method = base.integrator.dt, base.integrator.method
        law = base.law
        self.rows = np.array([n.split('.')[1] == 'r' for n in law.names])
        self.names = law.names
        self.n_rows = law.m
        sc = self.scenario(1e-3, 1e-3)
        _, self.phi0, self.phi0_dot = sc.law.constraint_error(0.0, sc.q0, sc.v0)
        self.law = sc.law  # with the gains of the study

    def scenario(self, duration: float, period: float):
        return scenarios.load(self.name, _overrides(duration, period, self.record, self.gains))

    def deviation(self, t: np.ndarray, phi: np.ndarray) -> np.ndarray:
        """``max_rows |phi - phi_ideal|`` over the position rows per sample, (k,)."""
        ideal = self.law.ideal_error(np.atleast_1d(t), self.phi0, self.phi0_dot)
        return np.max(np.abs(np.atleast_2d(phi) - ideal)[:, self.rows], axis=1)

    def run(self, period: float, duration: float, tolerance: float | None = None) -> Point:
        sc = self.scenario(duration, period)
        law = sc.law
        times, rows, worst = [], [], [0.0]

        def quantity(t, q, v, u):
            phi = law.constraint_error(t, q, v)[1]
            times.append(t)
            rows.append(phi)
            if t >= self.after - 1e-12:
                worst[0] = max(worst[0], float(self.deviation(t, phi)[0]))
            if tolerance is not None and worst[0] > tolerance:
                raise _ExceededError
            return 0.0

        start = time.perf_counter()
        status, message = 'ok', ''
        try:
            record_sampled(sc, period, quantity)
        except _ExceededError:
            status = 'exceeded'
        except BeamInstabilityError as exc:
            status, message, worst[0] = 'unstable', str(exc), math.inf
        wall = time.perf_counter() - start
        t_end = times[-1] if times else 0.0
        return Point(
            period, duration, status, worst[0], t_end, wall, message, np.array(times),
            np.array(rows),
        )  # fmt: skip


def _ns(period: float) -> float:
    return round(period * 1e9) * 1e-9


def grid(dt: float, factor: float, lowest: float, highest: float) -> list[float]:
    """``dt F^j`` from ``lowest * dt`` up to `highest` [s], rounded to the ns."""
    j = math.floor(math.log(lowest) / math.log(factor) + 1e-9)
    out = []
    while dt * factor**j <= highest * (1 + 1e-9):
        out.append(_ns(dt * factor**j))
        j += 1
    return out


def longest_period(study: Study, curve: list[Point], args) -> tuple[Point | None, list[Point]]:
    """The longest P whose D-run passes (None if none) and every D-run made to find it."""
    tol, runs = args.tolerance, []
    passed = [i for i, p in enumerate(curve) if p.passes(tol)]
    if not passed:
        return None, runs
    reuse = args.horizon >= args.duration

    def at(period: float) -> Point:
        point = study.run(period, args.duration, tol)
        runs.append(point)
        print(f'    D-run P = {period:.4g} s: {point.status}, e = {point.error:.3g} m '
              f'(t = {point.t_end:.4g} s, {point.wall_s:.1f} s wall)', flush=True)  # fmt: skip
        return point

    good, above = None, None
    for i in range(passed[-1], -1, -1):
        point = curve[i] if reuse else at(curve[i].period)
        if point.passes(tol):
            good = point
            above = curve[i + 1].period if i + 1 < len(curve) else None
            break
    if good is None:
        return None, runs
    low = good
    high = above
    for _ in range(args.bisect if high is not None else 0):
        mid = _ns(math.sqrt(low.period * high))
        if not low.period < mid < high:
            break
        point = at(mid)
        if point.passes(tol):
            low = point
        else:
            high = mid
    return low, runs


def confirm(study: Study, period: float, inproc: list[Point], args, tmp: Path) -> dict:
    """The lockstep ROS run at `period` over D against the in-process samples."""
    sc = study.scenario(args.duration, period)
    record = sc.record_period
    with open(tmp / f'{study.name}.log', 'w') as log:
        summary, rec = run_lockstep(sc, period, tmp / f'{study.name}_{period:g}.mcap', record, log)
    out = {'period': period, 'ok': summary.ok, 'ticks': summary.ticks, 'wall_s': summary.wall_s,
           'ticks_per_s': summary.ticks_per_s, 'reason': summary.reason}  # fmt: skip
    if summary.ticks_per_s > 0:
        out['ticking_s'] = summary.ticks / summary.ticks_per_s  # the wall without the start
    if rec is None:
        return out
    diag = rec.diagnostics['constraint_error']
    assert tuple(diag.names) == tuple(study.names), diag.names
    e_ros = study.deviation(diag.t, diag.position)
    out['error'] = float(np.max(e_ros[diag.t >= study.after - 1e-12]))
    out['sim_time'] = float(diag.t[-1])
    best = max((p for p in inproc if p.period == period), key=lambda p: p.t_end, default=None)
    if best is not None and best.t.size:
        keep = common_stamps(best.t, diag.t)
        mine = common_stamps(diag.t, best.t)
        out['compared_samples'] = int(np.count_nonzero(keep))
        out['compared_up_to_s'] = float(best.t[keep][-1]) if keep.any() else 0.0
        out['max_abs_diff'] = float(np.max(np.abs(best.phi[keep] - diag.position[mine])))
        if best.status == 'ok':  # the in-process wall for D (scaled from H if need be)
            out['inprocess_wall_s'] = best.wall_s * args.duration / best.duration
            out['inprocess_scaled'] = best.duration != args.duration
    return out


def plot(results: list[dict], args, path: Path) -> None:
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    finite = [p['error'] for r in results for p in r['curve'] if p['status'] != 'unstable']
    top = 3 * max(finite, default=1e-2)  # where the unstable periods are marked
    for k, res in enumerate(results):
        color = f'C{k}'
        curve = res['curve']
        ok = [(p['period'], p['error']) for p in curve if p['status'] != 'unstable']
        bad = [p['period'] for p in curve if p['status'] == 'unstable']
        ax.loglog(*(zip(*ok, strict=True) if ok else ([], [])), 'o-', color=color, ms=4,
                  label=res['label'] + (' (unstable at every P)' if not ok else ''))  # fmt: skip
        if bad:
            ax.loglog(bad, [top * 1.5**k] * len(bad), 'x', color=color, ms=8)
        limit = res['p_max']
        if limit is not None:
            ax.axvline(limit['period'], color=color, ls=':', lw=1.0)
            ax.loglog([limit['period']], [limit['error']], '*', color=color, ms=12)
        ax.axvline(res['dt'], color=color, ls='-', lw=0.3, alpha=0.6)
    ax.axhline(args.tolerance, color='k', ls='--', lw=0.9, label=f'{args.tolerance:g} m')
    ax.set_xlabel('control period P [s]')
    span = f'[{args.after:g}, {args.horizon:g}] s' if args.after else f'{args.horizon:g} s'
    ax.set_ylabel(f'max |phi - phi_ideal|, position rows, over {span} [m]', fontsize=8)
    gains = '' if args.gains is None else f', gains (s + {args.gains:g})^2'
    ax.set_title(f'beam tracking, sample-and-hold{gains}\n(x: unstable; *: P_max and its '
                 f'error over {args.duration:g} s; thin lines: the integrator step)',
                 fontsize=9)  # fmt: skip
    ax.grid(alpha=0.3, which='both')
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _fmt(x, spec='.3g', none='-'):
    return none if x is None else format(x, spec)


def table(results: list[dict], args) -> str:
    lines = [
        f'| example | integrator | P_max [s] (D = {args.duration:g} s) | e at P_max [m] | '
        'longest stable P on the grid [s] | lockstep P [s] | lockstep e [m] | '
        'lockstep - in-process | ticks | wall [s] | ticks/s | ticking / in-process |',
        '|---|---|---|---|---|---|---|---|---|---|---|---|',
    ]
    for res in results:
        limit, ros = res['p_max'], res.get('ros') or {}
        if limit is None:
            p_max = f'none >= {res["curve"][0]["period"]:.3g}'
        elif limit['period'] == res['curve'][-1]['period']:
            p_max = f'>= {limit["period"]:.3g}'
        else:
            p_max = f'{limit["period"]:.3g}'
        stable = [p['period'] for p in res['curve'] if p['status'] != 'unstable']
        unstable = [p['period'] for p in res['curve'] if p['status'] == 'unstable']
        stable_txt = _fmt(max(stable, default=None))
        if unstable:
            stable_txt += f' (unstable at {min(unstable):.3g})'
        ratio = '-'
        if ros.get('inprocess_wall_s') and ros.get('ticking_s'):
            ratio = f'{ros["ticking_s"] / ros["inprocess_wall_s"]:.2f}'
            ratio += ' (H-run x D/H)' if ros['inprocess_scaled'] else ''
        if ros.get('failed_as_in_process'):
            ros = {**ros, 'error': math.inf}
        diff = ros.get('max_abs_diff')
        diff_txt = '-' if diff is None else (
            f'{diff:.1g} ({ros["compared_samples"]} samples to {ros["compared_up_to_s"]:.3g} s)'
        )  # fmt: skip
        lines.append(
            f'| {res["label"]} | {res["method"]} {res["dt"]:g} | {p_max} | '
            f'{_fmt(limit and limit["error"])} | {stable_txt} | {_fmt(ros.get("period"))} | '
            f'{_fmt(ros.get("error"))} | {diff_txt} | {ros.get("ticks", "-")} | '
            f'{_fmt(ros.get("wall_s"), ".1f")} | {_fmt(ros.get("ticks_per_s"), ".0f")} | '
            f'{ratio} |'
        )
    return '\n'.join(lines)


def _plain(point: Point) -> dict:
    out = asdict(point)
    out.pop('t'), out.pop('phi')
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='scripts/bench beam-control', description=__doc__)
    parser.add_argument('--examples', type=int, nargs='*', default=[1, 2, 3, 4])
    parser.add_argument('--horizon', type=float, default=0.01, help='curve runs [s]')
    parser.add_argument('--duration', type=float, default=0.1, help='limit and ROS runs [s]')
    parser.add_argument('--factor', type=float, default=4.0, help='grid ratio')
    parser.add_argument('--lowest', type=float, default=1.0, help='shortest P / dt')
    parser.add_argument('--highest', type=float, default=1.1e-3, help='longest P [s]')
    parser.add_argument('--tolerance', type=float, default=1e-6, help='[m]')
    parser.add_argument('--bisect', type=int, default=3)
    parser.add_argument('--record', type=float, default=5e-5, help='sample spacing [s]')
    parser.add_argument('--gains', type=float, default=None, metavar='A',
                        help='stabilise every row with (s + A)^2: c = 2A, k = A^2')  # fmt: skip
    parser.add_argument('--after', type=float, default=0.0,
                        help='count the error from this time on [s]')  # fmt: skip
    parser.add_argument('--no-ros', action='store_true', help='skip the lockstep runs')
    parser.add_argument('--quick', action='store_true', help='2 periods, 2 ms: smoke run')
    parser.add_argument('--out', type=Path, default=Path('benchmarks/out'))
    parser.add_argument('--replot', type=Path, help="redraw the PNG from a run's JSON")
    args = parser.parse_args(argv)
    if args.replot is not None:  # the options of that run must be given again
        plot(json.loads(args.replot.read_text()), args, args.replot.with_suffix('.png'))
        return 0
    if any(i not in (1, 2, 3, 4) for i in args.examples):
        parser.error('`--examples` takes 1..4')
    for name in ('horizon', 'duration', 'factor', 'lowest', 'highest', 'tolerance', 'record'):
        value = getattr(args, name)
        if not (math.isfinite(value) and value > 0):
            parser.error(f'`--{name}` must be > 0')
    if not 0 <= args.after < min(args.horizon, args.duration):
        parser.error('`--after` must be in [0, horizon)')
    if args.factor <= 1:
        parser.error('`--factor` must be > 1')
    if args.quick:
        args.horizon = args.duration = 2e-3
        args.bisect = 0
    stem = 'beam_control_periods' + ('' if args.gains is None else f'_gains{args.gains:g}')
    stem += '_quick' if args.quick else ''
    results = []
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix='ucm_beam_control_') as tmp:
        for index in args.examples:
            name = EXAMPLES[index - 1]
            study = Study(name, args.record, args.gains, args.after)
            periods = grid(study.dt, args.factor, args.lowest, args.highest)
            if args.quick:
                periods = [study.dt, _ns(study.dt * args.factor)]
            print(f'{name}: {study.method} {study.dt:g} s, {study.n_rows} rows, '
                  f'P = {", ".join(f"{p:.3g}" for p in periods)} s', flush=True)  # fmt: skip
            curve = []
            for period in periods:
                point = study.run(period, args.horizon)
                curve.append(point)
                print(f'  P = {period:.4g} s: {point.status}, e = {point.error:.3g} m '
                      f'({point.wall_s:.1f} s wall) {point.message}', flush=True)  # fmt: skip
            limit, runs = longest_period(study, curve, args)
            res = {
                'example': name,
                'label': LABELS[index - 1],
                'method': study.method,
                'dt': study.dt,
                'rows': study.n_rows,
                'gains': args.gains,
                'curve': [_plain(p) for p in curve],
                'limit_runs': [_plain(p) for p in runs],
                'p_max': None if limit is None else _plain(limit),
            }
            if not args.no_ros:  # at P_max, else at the longest stable period (fewest ticks)
                stable = [p.period for p in curve if p.status != 'unstable'] or periods[:1]
                period = limit.period if limit is not None else stable[-1]
                ros = confirm(study, period, [*curve, *runs], args, Path(tmp))
                res['ros'] = ros
                print(f'  lockstep P = {period:.4g} s over {args.duration:g} s: '
                      + ', '.join(f'{k} = {v:.4g}' if isinstance(v, float) else f'{k} = {v}'
                                  for k, v in ros.items()), flush=True)  # fmt: skip
                # expected: a period that is unstable in-process stops the lockstep run too
                expected = 'BeamInstabilityError' in ros['reason'] and not any(
                    p.status != 'unstable' for p in curve if p.period == period
                )
                ros['failed_as_in_process'] = expected
                if not (ros['ok'] or expected):
                    print(f'lockstep run failed: {ros["reason"]}', file=sys.stderr)
            results.append(res)
    total = time.perf_counter() - started
    args.out.mkdir(parents=True, exist_ok=True)
    text = table(results, args)
    command = 'scripts/bench beam-control ' + ' '.join(argv if argv is not None else sys.argv[1:])
    (args.out / f'{stem}.md').write_text(f'`{command.strip()}` ({total:.0f} s)\n\n{text}\n')
    (args.out / f'{stem}.json').write_text(json.dumps(results, indent=1, default=float))
    plot(results, args, args.out / f'{stem}.png')
    print(text)
    print(f'wrote {args.out / stem}.{{png,md,json}} ({total:.0f} s)')
    rosruns = [r['ros'] for r in results if 'ros' in r]
    return 0 if all(r['ok'] or r['failed_as_in_process'] for r in rosruns) else 1


if __name__ == '__main__':
    sys.exit(main())

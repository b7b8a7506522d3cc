"""Turn a recording into numbers and pictures (``ucm analyze RUN.mcap``).

The same summary serves every mode (embedded, lockstep, realtime): it is computed from
the MCAP, never from the live run. Metrics of an energy-control run (lattice spec §5.2):

- ``H0``, ``H_end`` [J] and ``H_star`` [J];
- ``max_error_last_10pct``: max |H - H*| over the last 10 % of the run [J];
- ``control_onset``: first time max |F_C| exceeds 1 N (the thesis's "around 9 s"), and
  ``control_onset_1e-3`` for the 1e-3 N threshold;
- ``time_to_1pct``: first time after which |H - H*| stays within 1 % of H*;
- ``peak_control`` [N] and when it occurs.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
import json
import os
from pathlib import Path

import numpy as np
import yaml

from ucm_bringup.mcap_io import read_channels, read_metadata, read_run
from ucm_msgs_py import codecs


@dataclass(frozen=True)
class Recording:
    """The arrays of one recorded plant run."""

    plant: str
    metadata: dict
    names: list[str]
    t: np.ndarray  # state stamps [s], shape (k,)
    q: np.ndarray  # (k, n)
    v: np.ndarray  # (k, n)
    effort: np.ndarray  # (k, n): control applied over the interval ending at t
    energy_t: np.ndarray
    energy: dict[str, np.ndarray]
    control_t: np.ndarray
    control: np.ndarray  # (kc, k_actuated)
    control_names: list[str]


def _plant_of(channels) -> str:
    for topic in channels:
        if topic.endswith('/state'):
            return topic.rsplit('/', 2)[-2]
    raise ValueError('`RUN.mcap` holds no /<plant>/state topic')


def load_recording(path: str | os.PathLike) -> Recording:
    """Read the state, control and energy topics of a recording into arrays."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f'`RUN.mcap` {path} does not exist')
    try:
        channels = read_channels(path)
    except Exception as exc:
        raise ValueError(f'`RUN.mcap` {path} is not a finalised MCAP recording ({exc})') from None
    plant = _plant_of(channels)
    base = f'/{plant}'
    run = read_run(path, [f'{base}/state', f'{base}/control', f'{base}/energy'])
    states = [codecs.state_from_msg(m) for _, m in run.topics.get(f'{base}/state', [])]
    if not states:
        raise ValueError(f'`RUN.mcap` {path} has no state messages')
    first = run.topics[f'{base}/state'][0][1]
    t = np.array([s[0] for s in states]) * 1e-9
    q = np.array([s[1] for s in states])
    v = np.array([s[2] for s in states])
    effort = np.array([s[3] for s in states])
    energies = [codecs.energy_from_msg(m) for _, m in run.topics.get(f'{base}/energy', [])]
    energy_t = np.array([e[0] for e in energies]) * 1e-9
    labels = list(energies[0][1]) if energies else []
    energy = {k: np.array([e[1][k] for e in energies]) for k in labels}
    controls = [codecs.control_from_msg(m) for _, m in run.topics.get(f'{base}/control', [])]
    control_t = np.array([c[0] for c in controls]) * 1e-9
    control = np.array([c[2] for c in controls]) if controls else np.zeros((0, 0))
    control_names = list(controls[0][1]) if controls else []
    return Recording(
        plant,
        read_metadata(path),
        list(first.name),
        t,
        q,
        v,
        effort,
        energy_t,
        energy,
        control_t,
        control,
        control_names,
    )


def _first_time(t: np.ndarray, mask: np.ndarray) -> float | None:
    idx = np.flatnonzero(mask)
    return float(t[idx[0]]) if idx.size else None


def _settling_time(t: np.ndarray, outside: np.ndarray) -> float | None:
    """First time after which ``outside`` is False for good (None if it never settles)."""
    if outside[-1]:
        return None
    idx = np.flatnonzero(outside)
    return float(t[0]) if idx.size == 0 else float(t[idx[-1] + 1])


def recorded_scenario(rec: Recording):
    """The scenario a recording was made from (its ``ucm_scenario`` metadata)."""
    from ucm_dynamics import scenarios

    text = rec.metadata.get('ucm_scenario', {}).get('yaml')
    if not text:
        raise ValueError('`RUN.mcap` carries no ucm_scenario metadata (not a ucm recording)')
    return scenarios.build(scenarios.resolve(yaml.safe_load(text)))


def beam_tip(rec: Recording) -> np.ndarray:
    """Tip centroid position (k, 3) [m] from the recorded free-end node coordinates."""
    last = max(int(name.split('.')[0][4:]) for name in rec.names if name.startswith('node'))
    idx = [rec.names.index(f'node{last}.r.{axis}') for axis in 'xyz']
    return rec.q[:, idx]


def write_tip_csv(rec: Recording, path: str | os.PathLike) -> Path:
    """Beam recordings: tip and mid-span centroid history as CSV (beam diagnostics)."""
    from ucm_dynamics.beam.diagnostics import tip_history_csv

    if rec.plant != 'beam':
        raise ValueError('`--tip-csv` applies to beam recordings only')
    path = Path(path)
    tmp = path.with_name(path.name + '.part')
    tip_history_csv(recorded_scenario(rec).model, rec.t, rec.q, tmp)
    tmp.replace(path)
    return path


def _beam_metrics(rec: Recording) -> dict:
    tip = beam_tip(rec)
    low = int(np.argmin(tip[:, 2]))
    out = {
        'tip_end': [float(x) for x in tip[-1]],
        'tip_lowest_z': float(tip[low, 2]),
        'tip_lowest_time': float(rec.t[low]),
        'tip_max_abs_y': float(np.max(np.abs(tip[:, 1]))),
    }
    if 'total' in rec.energy and rec.energy['total'].size:
        total = rec.energy['total']
        scale = max(np.max(np.abs(rec.energy.get('gravitational', total))), 1e-300)
        out['energy_drift'] = float(np.max(np.abs(total - total[0])))
        out['energy_drift_relative'] = out['energy_drift'] / scale
    return out


def summarize(rec: Recording) -> dict:
    """The run's metrics (see the module docstring)."""
    out: dict = {
        'plant': rec.plant,
        'scenario': rec.metadata.get('ucm_run', {}).get('scenario', ''),
        'mode': rec.metadata.get('ucm_run', {}).get('mode', ''),
        'seed': rec.metadata.get('ucm_run', {}).get('seed', 'none'),
        'samples': int(rec.t.size),
        't_end': float(rec.t[-1]),
    }
    if rec.plant == 'beam':
        out.update(_beam_metrics(rec))
    elif 'total' in rec.energy and rec.energy['total'].size:
        h, t = rec.energy['total'], rec.energy_t
        h_star = float(rec.energy['target'][0]) if 'target' in rec.energy else float('nan')
        tail = t >= t[0] + 0.9 * (t[-1] - t[0])
        out.update(
            H0=float(h[0]),
            H_end=float(h[-1]),
            H_star=h_star,
            max_error_last_10pct=float(np.max(np.abs(h[tail] - h_star))),
            time_to_1pct=_settling_time(t, np.abs(h - h_star) > 0.01 * h_star),
            time_to_0p1pct=_settling_time(t, np.abs(h - h_star) > 0.001 * h_star),
        )
    if rec.control.size:
        mag = np.max(np.abs(rec.control), axis=1)
        out.update(
            control_onset=_first_time(rec.control_t, mag > 1.0),
            control_onset_1e_3=_first_time(rec.control_t, mag > 1e-3),
            peak_control=float(mag.max()),
            peak_control_time=float(rec.control_t[int(np.argmax(mag))]),
        )
    return out


def format_summary(summary: dict) -> str:
    """Human-readable lines of a summary."""

    def fmt(value):
        if value is None:
            return 'never'
        if isinstance(value, float):
            return f'{value:.6g}'
        if isinstance(value, list):
            return ', '.join(f'{x:.6g}' for x in value)
        return str(value)

    labels = [
        ('scenario', 'scenario'),
        ('mode', 'mode'),
        ('seed', 'seed'),
        ('t_end', 'sim time [s]'),
        ('H0', 'H0 [J]'),
        ('H_end', 'H at the end [J]'),
        ('H_star', 'H* [J]'),
        ('max_error_last_10pct', 'max |H - H*| over the last 10% [J]'),
        ('control_onset', 'control onset, max|F_C| > 1 N [s]'),
        ('time_to_1pct', 'time to reach 1% of H* (and stay) [s]'),
        ('time_to_0p1pct', 'time to reach 0.1% of H* (and stay) [s]'),
        ('peak_control', 'peak |F_C| [N]'),
        ('tip_lowest_z', 'beam tip lowest z [m]'),
        ('tip_lowest_time', 'beam tip lowest at [s]'),
        ('tip_end', 'beam tip at the end (x, y, z) [m]'),
        ('tip_max_abs_y', 'beam tip max |y| (symmetry) [m]'),
        ('energy_drift', 'max |E - E0| (total energy) [J]'),
        ('energy_drift_relative', 'relative to max |V_grav|'),
    ]
    width = max(len(label) for _, label in labels)
    return '\n'.join(
        f'  {label:<{width}}  {fmt(summary[key])}' for key, label in labels if key in summary
    )


def write_csv(rec: Recording, path: str | os.PathLike) -> Path:
    """Write t, q_i, v_i, effort_i of every state sample as CSV (one row per stamp)."""
    path = Path(path)
    tmp = path.with_name(path.name + '.part')
    with open(tmp, 'w', newline='') as handle:
        writer = csv.writer(handle)
        writer.writerow(
            ['t']
            + [f'q_{n}' for n in rec.names]
            + [f'v_{n}' for n in rec.names]
            + [f'effort_{n}' for n in rec.names]
        )
        for row in zip(rec.t, rec.q, rec.v, rec.effort, strict=True):
            writer.writerow(
                [repr(float(row[0]))] + [repr(float(x)) for x in np.concatenate(row[1:])]
            )
    tmp.replace(path)
    return path


def make_plots(rec: Recording, directory: str | os.PathLike) -> list[Path]:
    """PNG plots: energy, energy error (log), control forces, space-time displacements."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    out_dir = Path(directory)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    title = rec.metadata.get('ucm_run', {}).get('scenario', rec.plant)
    if 'total' in rec.energy:
        h, t = rec.energy['total'], rec.energy_t
        fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
        if 'target' in rec.energy:  # energy control: H against H*, then |H - H*|
            ax1.plot(t, h, label='H')
            ax1.plot(t, rec.energy['target'], '--', label='H*')
            err, err_label = np.abs(h - rec.energy['target']), '|H - H*| [J]'
        else:  # an uncontrolled plant: the parts and the drift of the total
            for label, values in rec.energy.items():
                ax1.plot(t, values, label=label)
            err, err_label = np.abs(h - h[0]), '|E - E(0)| [J]'
        ax1.set_ylabel('energy [J]')
        ax1.legend()
        ax1.set_title(f'{title}: energy')
        ax2.semilogy(t, np.where(err > 0, err, np.nan))
        ax2.set_ylabel(err_label)
        ax2.set_xlabel('t [s]')
        fig.tight_layout()
        written.append(out_dir / 'energy.png')
        fig.savefig(written[-1], dpi=110)
        plt.close(fig)
    if rec.control.size:
        fig, ax = plt.subplots(figsize=(8, 3.5))
        for j, name in enumerate(rec.control_names[:12]):
            ax.plot(rec.control_t, rec.control[:, j], lw=0.8, label=name)
        ax.set_xlabel('t [s]')
        ax.set_ylabel('control force [N]')
        ax.set_title(f'{title}: UK control forces')
        ax.legend(fontsize=7, ncol=4)
        fig.tight_layout()
        written.append(out_dir / 'control.png')
        fig.savefig(written[-1], dpi=110)
        plt.close(fig)
    if rec.plant == 'beam':
        tip = beam_tip(rec)
        fig, ax = plt.subplots(figsize=(6, 5))
        ax.plot(tip[:, 0], tip[:, 2])
        ax.set_xlabel('tip x [m]')
        ax.set_ylabel('tip z [m]')
        ax.set_aspect('equal')
        ax.set_title(f'{title}: tip path')
        fig.tight_layout()
        written.append(out_dir / 'tip.png')
        fig.savefig(written[-1], dpi=110)
        plt.close(fig)
    elif rec.q.shape[1] > 1:
        fig, ax = plt.subplots(figsize=(8, 4))
        limit = float(np.max(np.abs(rec.q))) or 1.0
        image = ax.imshow(
            rec.q.T,
            aspect='auto',
            origin='lower',
            cmap='RdBu_r',
            vmin=-limit,
            vmax=limit,
            extent=(rec.t[0], rec.t[-1], 0.5, rec.q.shape[1] + 0.5),
            interpolation='nearest',
        )
        fig.colorbar(image, ax=ax, label='displacement q [m]')
        ax.set_xlabel('t [s]')
        ax.set_ylabel('mass')
        ax.set_title(f'{title}: displacements in space and time')
        fig.tight_layout()
        written.append(out_dir / 'spacetime.png')
        fig.savefig(written[-1], dpi=110)
        plt.close(fig)
    return written


def summary_json(summary: dict) -> str:
    return json.dumps(summary, indent=2, sort_keys=True)

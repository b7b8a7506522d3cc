"""The lattice's numbers and pictures of a recording (``ucm analyze``; lattice spec §5.2).

- ``H0``, ``H_end`` [J] and ``H_star`` [J] (the target in force at the end);
- ``H_star_changed``: the times [s] at which the target changed (a live ``control.h_star``),
  when it did;
- ``max_error_last_10pct``: max |H - H*| over the last 10 % of the run [J];
- ``time_to_1pct`` / ``time_to_0p1pct``: first time after which |H - H*| stays within 1 % /
  0.1 % of H*;

H* is the energy's ``target`` at each sample (the plant's view, which follows a live change
of the law), so every error is against the target in force at that instant.
- a space-time picture of the displacements.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ucm_dynamics.recording import Recording

#: `metrics` key -> ``ucm analyze --json`` key (unit suffix, `Analysis.json_keys`)
JSON_KEYS = {
    'H0': 'H0_J',
    'H_end': 'H_end_J',
    'H_star': 'H_star_J',
    'H_star_changed': 'H_star_changed_s',
    'max_error_last_10pct': 'max_energy_error_last_10pct_J',
    'time_to_1pct': 't_reach_1pct_s',
    'time_to_0p1pct': 't_reach_0p1pct_s',
    'peak_control': 'peak_control_N',  # a force on a mass
}

SUMMARY_LABELS = (
    ('H0', 'H0 [J]'),
    ('H_end', 'H at the end [J]'),
    ('H_star', 'H* [J]'),
    ('H_star_changed', 'H* changed at [s]'),
    ('max_error_last_10pct', 'max |H - H*| over the last 10% [J]'),
    ('time_to_1pct', 'time to reach 1% of H* (and stay) [s]'),
    ('time_to_0p1pct', 'time to reach 0.1% of H* (and stay) [s]'),
)


def settling_time(t: np.ndarray, outside: np.ndarray) -> float | None:
    """First time after which ``outside`` is False for good (None if it never settles)."""
    if outside[-1]:
        return None
    idx = np.flatnonzero(outside)
    return float(t[0]) if idx.size == 0 else float(t[idx[-1] + 1])


def metrics(rec: Recording) -> dict:
    """The energy-control numbers of a lattice recording (empty without energies)."""
    if 'total' not in rec.energy or not rec.energy['total'].size:
        return {}
    h, t = rec.energy['total'], rec.energy_t
    h_star = rec.energy.get('target', np.full(h.size, np.nan))  # in force at each sample
    tail = t >= t[0] + 0.9 * (t[-1] - t[0])
    out = {
        'H0': float(h[0]),
        'H_end': float(h[-1]),
        'H_star': float(h_star[-1]),
        'max_error_last_10pct': float(np.max(np.abs(h[tail] - h_star[tail]))),
        'time_to_1pct': settling_time(t, np.abs(h - h_star) > 0.01 * h_star),
        'time_to_0p1pct': settling_time(t, np.abs(h - h_star) > 0.001 * h_star),
    }
    changed = np.flatnonzero(h_star[1:] != h_star[:-1]) + 1
    if changed.size:
        out['H_star_changed'] = [float(x) for x in t[changed]]
    return out


def outline(rec: Recording):
    """The displacement profile q_i over the mass index for ``ucm analyze --animate``."""
    index = np.broadcast_to(np.arange(1, rec.q.shape[1] + 1), rec.q.shape)
    return 'mass', 'displacement q [m]', index, rec.q


def plots(rec: Recording, directory: Path) -> list[Path]:
    """``spacetime.png``: displacement of every mass over time (colour: q [m])."""
    if rec.q.shape[1] < 2:
        return []
    import matplotlib.pyplot as plt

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
    ax.set_title(f'{rec.title}: displacements in space and time')
    fig.tight_layout()
    path = Path(directory) / 'spacetime.png'
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return [path]


def coordinate_units(name: str) -> tuple[str, str, str]:
    """Units of a mass's displacement, velocity and applied force (``ucm analyze --csv``)."""
    return 'm', 'm/s', 'N'

"""The beam's numbers and pictures of a recording (``ucm analyze``; beam spec §13, §15).

- ``tip_lowest_z`` [m] and when (the locking study's number), the tip at the end, the
  largest |y| of the tip (zero by symmetry for an in-plane load);
- ``energy_drift``: max |E - E0| of the total energy [J], and relative to max |V_grav|.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ucm_dynamics.recording import Recording

SUMMARY_LABELS = (
    ('tip_lowest_z', 'beam tip lowest z [m]'),
    ('tip_lowest_time', 'beam tip lowest at [s]'),
    ('tip_end', 'beam tip at the end (x, y, z) [m]'),
    ('tip_max_abs_y', 'beam tip max |y| (symmetry) [m]'),
    ('energy_drift', 'max |E - E0| (total energy) [J]'),
    ('energy_drift_relative', 'relative to max |V_grav|'),
)


def tip(rec: Recording) -> np.ndarray:
    """Tip centroid position (k, 3) [m] from the recorded free-end node coordinates."""
    last = max(int(name.split('.')[0][4:]) for name in rec.names if name.startswith('node'))
    idx = [rec.names.index(f'node{last}.r.{axis}') for axis in 'xyz']
    return rec.q[:, idx]


def metrics(rec: Recording) -> dict:
    tip_xyz = tip(rec)
    low = int(np.argmin(tip_xyz[:, 2]))
    out = {
        'tip_end': [float(x) for x in tip_xyz[-1]],
        'tip_lowest_z': float(tip_xyz[low, 2]),
        'tip_lowest_time': float(rec.t[low]),
        'tip_max_abs_y': float(np.max(np.abs(tip_xyz[:, 1]))),
    }
    if 'total' in rec.energy and rec.energy['total'].size:
        total = rec.energy['total']
        scale = max(np.max(np.abs(rec.energy.get('gravitational', total))), 1e-300)
        out['energy_drift'] = float(np.max(np.abs(total - total[0])))
        out['energy_drift_relative'] = out['energy_drift'] / scale
    return out


def plots(rec: Recording, directory: Path) -> list[Path]:
    """``tip.png``: the tip's path in the xz-plane."""
    import matplotlib.pyplot as plt

    tip_xyz = tip(rec)
    fig, ax = plt.subplots(figsize=(6, 5))
    ax.plot(tip_xyz[:, 0], tip_xyz[:, 2])
    ax.set_xlabel('tip x [m]')
    ax.set_ylabel('tip z [m]')
    ax.set_aspect('equal')
    ax.set_title(f'{rec.title}: tip path')
    fig.tight_layout()
    path = Path(directory) / 'tip.png'
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return [path]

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


def node_positions(rec: Recording) -> np.ndarray:
    """Node positions r (k, n_nodes, 3) [m]; a clamped node's fixed coordinates read as 0
    (the root of the thesis's beam is at the origin)."""
    nodes = sorted({int(n.split('.')[0][4:]) for n in rec.names if n.startswith('node')})
    out = np.zeros((rec.t.size, max(nodes), 3))
    index = {name: i for i, name in enumerate(rec.names)}
    for k in range(1, max(nodes) + 1):
        for a, axis in enumerate('xyz'):
            column = index.get(f'node{k}.r.{axis}')
            if column is not None:
                out[:, k - 1, a] = rec.q[:, column]
    return out


def outline(rec: Recording):
    """The deformed centreline in the xz-plane for ``ucm analyze --animate``."""
    r = node_positions(rec)
    return 'x [m]', 'z [m]', r[:, :, 0], r[:, :, 2]


def snapshot_times(t: np.ndarray, count: int = 5) -> np.ndarray:
    """Indices of `count` instants spread over the run (the thesis shows 4-5 per figure)."""
    return np.unique(np.round(np.linspace(0, t.size - 1, count)).astype(int))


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
    """``tip.png``: the tip's path in the xz-plane with time marks, and z_tip(t);
    ``shapes.png``: the deformed centreline in the xz-plane at five instants."""
    import matplotlib.pyplot as plt

    directory = Path(directory)
    tip_xyz = tip(rec)
    fig, (path_ax, z_ax) = plt.subplots(1, 2, figsize=(11, 4.5))
    path_ax.plot(tip_xyz[:, 0], tip_xyz[:, 2], lw=1.0)
    for i in snapshot_times(rec.t, 6):
        path_ax.plot(tip_xyz[i, 0], tip_xyz[i, 2], 'o', ms=4, color='tab:red')
        path_ax.annotate(f'{rec.t[i]:.3g} s', tip_xyz[i, [0, 2]], fontsize=7,
                         xytext=(4, 4), textcoords='offset points')  # fmt: skip
    path_ax.set_xlabel('tip x [m]')
    path_ax.set_ylabel('tip z [m]')
    path_ax.set_aspect('equal', adjustable='datalim')
    path_ax.set_title(f'{rec.title}: tip path')
    z_ax.plot(rec.t, tip_xyz[:, 2])
    z_ax.set_xlabel('t [s]')
    z_ax.set_ylabel('tip z [m]')
    z_ax.set_title('tip height')
    z_ax.grid(alpha=0.3)
    fig.tight_layout()
    tip_path = directory / 'tip.png'
    fig.savefig(tip_path, dpi=110)
    plt.close(fig)

    r = node_positions(rec)
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for i in snapshot_times(rec.t, 5):
        ax.plot(r[i, :, 0], r[i, :, 2], '.-', lw=1.2, label=f't = {rec.t[i]:.3g} s')
    ax.set_xlabel('x [m]')
    ax.set_ylabel('z [m]')
    ax.set_aspect('equal', adjustable='datalim')
    ax.legend(fontsize=8)
    ax.set_title(f'{rec.title}: deformed centreline (xz-plane)')
    fig.tight_layout()
    shapes_path = directory / 'shapes.png'
    fig.savefig(shapes_path, dpi=110)
    plt.close(fig)
    return [tip_path, shapes_path]

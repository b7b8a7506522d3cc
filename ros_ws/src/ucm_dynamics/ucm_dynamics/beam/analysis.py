"""The beam's numbers and pictures of a recording (``ucm analyze``; beam spec §13, §15).

- ``tip_lowest_z`` [m] and when (the locking study's number), the tip at the end, the
  largest |y| of the tip (zero by symmetry for an in-plane load; free fall only);
- ``energy_drift``: max |E - E0| of the total energy [J], and relative to max |V_grav|
  (free fall only: under control the energy changes by the control's work).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ucm_dynamics.analysis import log_rows
from ucm_dynamics.recording import Recording

#: `metrics` key -> ``ucm analyze --json`` key (unit suffix, `Analysis.json_keys`; ``_si``:
#: m for position rows, 1 for gradient rows, N and N m for their forces)
JSON_KEYS = {
    'tip_end': 'tip_end_m',
    'tip_lowest_z': 'tip_lowest_z_m',
    'tip_lowest_time': 'tip_lowest_time_s',
    'tip_max_abs_y': 'tip_max_abs_y_m',
    'energy_drift': 'energy_drift_J',
    'constraint_error_second_half': 'constraint_error_per_row_second_half_si',
    'constraint_error_max_second_half': 'max_constraint_error_second_half_si',
    'constraint_error_end_max': 'max_constraint_error_end_si',
    'peak_control': 'peak_control_si',  # generalised forces of mixed unit
}

SUMMARY_LABELS = (
    ('tip_lowest_z', 'beam tip lowest z [m]'),
    ('tip_lowest_time', 'beam tip lowest at [s]'),
    ('tip_end', 'beam tip at the end (x, y, z) [m]'),
    ('tip_max_abs_y', 'beam tip max |y| (symmetry) [m]'),
    ('energy_drift', 'max |E - E0| (total energy) [J]'),
    ('energy_drift_relative', 'relative to max |V_grav|'),
    ('constraint_error_max_second_half', 'max |phi| over the second half (all rows)'),
    ('constraint_error_end_max', 'max |phi| at the end (all rows)'),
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
    # the free fall's checks (symmetry, energy) mean nothing under control
    free = rec.control.size == 0
    out = {
        'tip_end': [float(x) for x in tip_xyz[-1]],
        'tip_lowest_z': float(tip_xyz[low, 2]),
        'tip_lowest_time': float(rec.t[low]),
    }
    if free:
        out['tip_max_abs_y'] = float(np.max(np.abs(tip_xyz[:, 1])))
    error = rec.diagnostics.get('constraint_error')
    if error is not None and error.t.size:
        late = error.t >= error.t[0] + 0.5 * (error.t[-1] - error.t[0])
        per_row = np.max(np.abs(error.position[late]), axis=0)
        out['constraint_rows'] = list(error.names)
        out['constraint_error_second_half'] = [float(x) for x in per_row]
        out['constraint_error_max_second_half'] = float(per_row.max())
        out['constraint_error_end_max'] = float(np.max(np.abs(error.position[-1])))
    if free and 'total' in rec.energy and rec.energy['total'].size:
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
    written = [tip_path, shapes_path]
    error = rec.diagnostics.get('constraint_error')
    if error is not None and error.t.size:
        written += _control_plots(rec, error, directory, plt)
    return written


def _control_plots(rec: Recording, error, directory: Path, plt) -> list[Path]:
    """``constraint_error.png`` (|phi| per row, log), ``tip_yz.png`` (tip path against the
    target in the yz-plane), ``control_forces.png`` (force per actuated coordinate)."""
    fig, ax = plt.subplots(figsize=(8, 4))
    log_rows(ax, error.t, error.position, error.names, lw=0.8)
    ax.set_xlabel('t [s]')
    ax.set_ylabel('|phi| [m or -]')
    ax.set_title(f'{rec.title}: constraint errors')
    ax.legend(fontsize=6, ncol=4)
    fig.tight_layout()
    paths = [directory / 'constraint_error.png']
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    tip_xyz = tip(rec)
    last = max(int(n.split('.')[0][4:]) for n in rec.names if n.startswith('node'))
    rows = {n: j for j, n in enumerate(error.names)}
    y_row, z_row = rows.get(f'node{last}.r.y'), rows.get(f'node{last}.r.z')
    if y_row is not None and z_row is not None:
        at = np.searchsorted(rec.t, error.t).clip(0, rec.t.size - 1)
        target_y = tip_xyz[at, 1] - error.position[:, y_row]
        target_z = tip_xyz[at, 2] - error.position[:, z_row]
        fig, ax = plt.subplots(figsize=(5.5, 5))
        ax.plot(target_y, target_z, 'k--', lw=0.8, label='target')
        ax.plot(tip_xyz[:, 1], tip_xyz[:, 2], lw=1.0, label='tip')
        ax.set_xlabel('tip y [m]')
        ax.set_ylabel('tip z [m]')
        ax.set_aspect('equal', adjustable='datalim')
        ax.legend()
        ax.set_title(f'{rec.title}: tip path (yz-plane)')
        fig.tight_layout()
        paths.append(directory / 'tip_yz.png')
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)

    if rec.control.size:
        positions = [j for j, n in enumerate(rec.control_names) if '.r.' in n]
        fig, ax = plt.subplots(figsize=(8, 3.5))
        for j in positions:
            ax.plot(rec.control_t, rec.control[:, j], lw=0.8, label=rec.control_names[j])
        ax.set_xlabel('t [s]')
        ax.set_ylabel('control force [N]')
        ax.set_title(f'{rec.title}: control force on the nodes (x, y, z)')
        ax.legend(fontsize=6, ncol=4)
        fig.tight_layout()
        paths.append(directory / 'control_forces.png')
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    return paths


def coordinate_units(name: str) -> tuple[str, str, str]:
    """Units of an ANCF coordinate (``node31.r.x``: a position [m]; ``node31.rx.y``: a
    gradient component [1]), its rate and its generalised force (``ucm analyze --csv``)."""
    if '.r.' in name:
        return 'm', 'm/s', 'N'
    return '1', '1/s', 'N m'

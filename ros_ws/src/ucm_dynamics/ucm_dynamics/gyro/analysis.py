"""The gyroscopes' numbers and pictures of a recording (``ucm analyze``; spec §3.5, §5.5).

- per slave: time to synchronise (|e_i| < 1e-6 for good), final |e_i|, peak |torque|;
- ``max_sync_error_after_60s``: the floor the thesis reports (~1e-13);
- plots: nutation histories, phase portraits over the last 50 s, sync errors (log), torques.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ucm_dynamics.analysis import log_rows
from ucm_dynamics.recording import Recording

SYNC_TOLERANCE = 1e-6  # [rad]
#: `metrics` key -> ``ucm analyze --json`` key (unit suffix, `Analysis.json_keys`)
JSON_KEYS = {
    'sync_time': 'sync_time_s',
    'sync_time_max': 'sync_time_max_s',
    'sync_error_final': 'sync_error_final_rad',
    'sync_error_final_max': 'sync_error_final_max_rad',
    'max_sync_error_after_60s': 'max_sync_error_after_60s_rad',
    'peak_torque': 'peak_torque_Nm',
    'peak_torque_max': 'peak_torque_max_Nm',
    'peak_control': 'peak_control_rad_s2',  # a generalised acceleration of the angle
}

SUMMARY_LABELS = (
    ('sync_time_max', 'slowest slave synchronised (|e| < 1e-6 for good) at [s]'),
    ('sync_error_final_max', 'largest final |e_i| [rad]'),
    ('max_sync_error_after_60s', 'max |e_i| after 60 s [rad]'),
    ('peak_torque_max', 'peak control torque |I_i F_c,i| [N m]'),
)


def _errors(rec: Recording):
    series = rec.diagnostics.get('constraint_error')
    if series is not None:
        return series.t, series.names, series.position
    # a recording without the controller's diagnostic: e_i from the states
    return rec.t, rec.names[1:], rec.q[:, :1] - rec.q[:, 1:]


def metrics(rec: Recording) -> dict:
    t, slaves, e = _errors(rec)
    if e.size == 0:
        return {}
    out: dict = {'slaves': list(slaves)}
    sync_times = []
    for j in range(e.shape[1]):
        outside = np.abs(e[:, j]) >= SYNC_TOLERANCE
        if outside[-1]:
            sync_times.append(None)
        else:
            idx = np.flatnonzero(outside)
            sync_times.append(float(t[0] if idx.size == 0 else t[idx[-1] + 1]))
    out['sync_time'] = sync_times
    out['sync_time_max'] = None if None in sync_times else max(sync_times)
    out['sync_error_final'] = [float(x) for x in np.abs(e[-1])]
    out['sync_error_final_max'] = float(np.max(np.abs(e[-1])))
    late = t >= 60.0
    if np.any(late):
        out['max_sync_error_after_60s'] = float(np.max(np.abs(e[late])))
    if rec.effort.size:
        peaks = np.max(np.abs(rec.effort[:, 1:]), axis=0)
        out['peak_torque'] = [float(x) for x in peaks]
        out['peak_torque_max'] = float(peaks.max())
    return out


def outline(rec: Recording):
    """θ of every gyro over its index for ``ucm analyze --animate``."""
    index = np.broadcast_to(np.arange(rec.q.shape[1]), rec.q.shape)
    return 'gyro (0 = master)', 'nutation θ [rad]', index, rec.q


def plots(rec: Recording, directory: Path) -> list[Path]:
    """``nutation.png``, ``phase.png`` (last 50 s), ``sync_error.png`` (log), ``torque.png``."""
    import matplotlib.pyplot as plt

    directory = Path(directory)
    written = []

    def save(fig, name):
        fig.tight_layout()
        written.append(directory / name)
        fig.savefig(written[-1], dpi=110)
        plt.close(fig)

    early = rec.t <= min(rec.t[-1], 20.0)
    fig, ax = plt.subplots(figsize=(8, 4))
    for j, name in enumerate(rec.names):
        ax.plot(rec.t[early], rec.q[early, j], lw=1.6 if j == 0 else 0.9, label=name)
    ax.set_xlabel('t [s]')
    ax.set_ylabel('θ [rad]')
    ax.set_title(f'{rec.title}: nutation (first 20 s)')
    ax.legend(fontsize=7, ncol=3)
    save(fig, 'nutation.png')

    last = rec.t >= rec.t[-1] - 50.0
    fig, ax = plt.subplots(figsize=(6, 5))
    for j, name in enumerate(rec.names):
        ax.plot(rec.q[last, j], rec.v[last, j], lw=1.6 if j == 0 else 0.7, label=name)
    ax.set_xlabel('θ [rad]')
    ax.set_ylabel("θ' [rad/s]")
    ax.set_title(f'{rec.title}: phase portraits (last 50 s)')
    ax.legend(fontsize=7)
    save(fig, 'phase.png')

    t, slaves, e = _errors(rec)
    fig, ax = plt.subplots(figsize=(8, 4))
    log_rows(ax, t, e, list(slaves), lw=0.8)
    ax.axhline(SYNC_TOLERANCE, color='k', lw=0.6, ls='--')
    ax.set_xlabel('t [s]')
    ax.set_ylabel('|e_i| = |θ_m - θ_i| [rad]')
    ax.set_title(f'{rec.title}: synchronisation errors')
    ax.legend(fontsize=7, ncol=3)
    save(fig, 'sync_error.png')

    if rec.effort.size:
        fig, ax = plt.subplots(figsize=(8, 3.5))
        for j, name in enumerate(rec.names[1:], start=1):
            ax.plot(rec.t, rec.effort[:, j], lw=0.7, label=name)
        ax.set_xlabel('t [s]')
        ax.set_ylabel('control torque [N m]')
        ax.set_title(f'{rec.title}: control torques I_i F_c,i')
        ax.legend(fontsize=7, ncol=3)
        save(fig, 'torque.png')
    return written


def coordinate_units(name: str) -> tuple[str, str, str]:
    """Units of a gyroscope's nutation angle, its rate and the state's effort, the torque
    I_i F_c,i (``ucm analyze --csv``)."""
    return 'rad', 'rad/s', 'N m'

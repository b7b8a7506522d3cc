"""Numbers of a recording that ``ucm analyze`` does not print, named by a probe of
`table.Example.probes` (a tuple: the probe's name, then its arguments), and the short
series the overlay figures draw.

Every key carries its unit, as the ``ucm analyze --json`` keys do. Probes read the same
`ucm_dynamics.recording.Recording` that ``ucm analyze`` reads (states, energies, the
controller's ``constraint_error`` diagnostic); none simulates anything.
"""

from __future__ import annotations

import numpy as np

from ucm_dynamics.recording import Recording

#: samples kept per series for the overlay figures (the plots of the plants are whole)
SERIES_POINTS = 2000


def _at(t: np.ndarray, when: float) -> int | None:
    """Index of the sample nearest `when` [s]; None when the run ended before it."""
    if when > t[-1] + 1e-9 * max(1.0, abs(when)):
        return None
    return int(np.argmin(np.abs(t - when)))


def _error(rec: Recording):
    error = rec.diagnostics.get('constraint_error')
    if error is None or not error.t.size:
        raise ValueError('the recording has no constraint_error diagnostic')
    return error


def sync_error_at(rec: Recording, when: float) -> dict:
    """|e_i(when)| = |θ_m − θ_i| of each slave [rad] (spec §5.5)."""
    error = _error(rec)
    k = _at(error.t, when)
    value = None if k is None else np.abs(error.position[k]).tolist()
    return {f'sync_error_at_{when:g}_s_rad': value}


def theta_range(rec: Recording) -> dict:
    """Smallest and largest nutation angle of any gyro over the run [rad]."""
    return {'theta_min_rad': float(rec.q.min()), 'theta_max_rad': float(rec.q.max())}


def energy_change(rec: Recording) -> dict:
    """max |H(t) − H(0)| [J]: a control that must not act (App. F)."""
    h = rec.energy['total']
    return {'max_abs_H_minus_H0_J': float(np.max(np.abs(h - h[0])))}


def _position_rows(names) -> np.ndarray:
    """Rows that constrain a node's position (``nodeK.r.x``), not its slopes."""
    return np.array([name.split('.')[1] == 'r' for name in names])


def max_phi(rec: Recording) -> dict:
    """max |φ| over the run of the position rows [m] and of the slope rows [-]."""
    error = _error(rec)
    position = _position_rows(error.names)
    phi = np.abs(error.position)
    out = {'max_phi_position_m': float(phi[:, position].max())}
    if np.any(~position):
        out['max_phi_slope'] = float(phi[:, ~position].max())
    return out


def phi_at(rec: Recording, when: float) -> dict:
    """max |φ| over the rows at `when` [m or -]."""
    error = _error(rec)
    k = _at(error.t, when)
    value = None if k is None else float(np.max(np.abs(error.position[k])))
    return {f'phi_at_{when:g}_s_m': value}


def circle_error_minus_exact(rec: Recording, radius: float, omega: float, rate: float) -> dict:
    """max |φ − φ_exact| [m] of a stabilised circle (beam Ex. 3, spec §13): with
    φ0 = (0, 0, −R), φ0' = (0, −Rω, 0) and c = 2 rate, k = rate², the error is exactly
    φ(t) = (φ0 + (φ0' + rate φ0) t) e^{−rate t}."""
    error = _error(rec)
    rows = {name.rsplit('.', 1)[-1]: j for j, name in enumerate(error.names)}
    t = error.t
    exact_y = -radius * omega * t * np.exp(-rate * t)
    exact_z = (-radius - rate * radius * t) * np.exp(-rate * t)
    worst = max(
        np.max(np.abs(error.position[:, rows['y']] - exact_y)),
        np.max(np.abs(error.position[:, rows['z']] - exact_z)),
    )
    return {'max_phi_minus_exact_m': float(worst)}


def _tip(rec: Recording) -> np.ndarray:
    from ucm_dynamics.beam.analysis import tip

    return tip(rec)


def tip_on_circle_from(rec: Recording, radius: float, fraction: float) -> dict:
    """First time [s] after which the tip's distance from the x-axis stays within
    `fraction` of `radius` (beam Ex. 4: "reaches the circle")."""
    from ucm_dynamics.lattice.analysis import settling_time

    xyz = _tip(rec)
    off = np.abs(np.hypot(xyz[:, 1], xyz[:, 2]) - radius) > fraction * radius
    return {f'tip_within_{fraction:g}_of_R_from_s': settling_time(rec.t, off)}


def force_y_share(rec: Recording) -> dict:
    """max |F_y| / max |F| over the node position forces (Ex. 1-2: control in x and z)."""
    rows = [j for j, name in enumerate(rec.control_names) if '.r.' in name]
    forces = np.abs(rec.control[:, rows])
    y = [k for k, j in enumerate(rows) if rec.control_names[j].endswith('.r.y')]
    return {'max_Fy_over_max_F': float(forces[:, y].max() / forces.max())}


PROBES = {
    'sync_error_at': sync_error_at,
    'theta_range': theta_range,
    'energy_change': energy_change,
    'max_phi': max_phi,
    'phi_at': phi_at,
    'circle_error_minus_exact': circle_error_minus_exact,
    'tip_on_circle_from': tip_on_circle_from,
    'force_y_share': force_y_share,
}


def measure(probe: tuple, rec: Recording) -> dict:
    """The numbers of `probe` = ``(name, *arguments)``."""
    name, *arguments = probe
    return PROBES[name](rec, *arguments)


def _thin(t: np.ndarray, *columns: np.ndarray) -> list[list[float]]:
    stride = max(1, -(-t.size // SERIES_POINTS))
    return [t[::stride].tolist(), *(c[::stride].tolist() for c in columns)]


def series(rec: Recording) -> dict:
    """Short series for the overlay figures: energy and target (lattice), |e_i| (gyros),
    the tip (beam), each as lists of floats (picklable, plain)."""
    out: dict = {}
    if rec.plant == 'lattice' and 'total' in rec.energy:
        target = rec.energy.get('target', np.full(rec.energy_t.size, np.nan))
        out['energy'] = _thin(rec.energy_t, rec.energy['total'], target)
    if rec.plant == 'gyros' and 'constraint_error' in rec.diagnostics:
        error = rec.diagnostics['constraint_error']
        out['sync_error'] = _thin(error.t, *np.abs(error.position).T)
    if rec.plant == 'beam':
        xyz = _tip(rec)
        out['tip'] = _thin(rec.t, xyz[:, 0], xyz[:, 1], xyz[:, 2])
    return out

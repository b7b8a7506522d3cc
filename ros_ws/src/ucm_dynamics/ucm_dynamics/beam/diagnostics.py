"""Beam diagnostics: energies, J = det F and PK2 stress at material points, positions,
trajectory comparison (LRMS, eq. 5.46) and CSV export of a tip history (spec §10, §13).

Material points are given in beam coordinates X = (x, y, z) with x ∈ [0, L] along the
undeformed axis; the element holding x is found here (x = L lies in the last element).
"""

from __future__ import annotations

import io
import os

import numpy as np

from ucm_dynamics.beam import elements, materials
from ucm_dynamics.beam.physics import BeamPhysics

# --- energies (spec §10) ---------------------------------------------------------------


def energy_history(model: BeamPhysics, q: np.ndarray, v: np.ndarray) -> dict[str, np.ndarray]:
    """`BeamPhysics.energies` along a recorded trajectory q, v of shape (k, n_f): arrays of
    shape (k,)."""
    rows = [model.energies(qi, vi) for qi, vi in zip(q, v, strict=True)]
    return {key: np.array([row[key] for row in rows]) for key in rows[0]}


# --- material points ----------------------------------------------------------------------


def _locate(model: BeamPhysics, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Element index (0-based) and element-local points for beam points (n, 3)."""
    points = np.atleast_2d(np.asarray(points, dtype=float))
    p = model.params
    l = p.element_length
    if np.any(points[:, 0] < -1e-12 * p.length) or np.any(points[:, 0] > p.length * (1 + 1e-12)):
        raise ValueError(f'`points` x must lie in [0, {p.length}] m')
    k = np.clip(np.floor(points[:, 0] / l).astype(int), 0, p.n_elements - 1)
    local = points.copy()
    local[:, 0] -= k * l
    return k, local


def axis_points(x: np.ndarray) -> np.ndarray:
    """Centreline material points (x, 0, 0), shape (n, 3), for x of shape (n,) [m]."""
    x = np.atleast_1d(np.asarray(x, dtype=float))
    return np.stack((x, np.zeros_like(x), np.zeros_like(x)), axis=-1)


def element_midpoints(model: BeamPhysics, element_numbers) -> np.ndarray:
    """Centreline midpoints of 1-based elements (thesis Fig. 5.20 uses 37, 75, 112, 150)."""
    numbers = np.atleast_1d(np.asarray(element_numbers))
    if np.any(numbers < 1) or np.any(numbers > model.params.n_elements):
        raise ValueError(f'`element_numbers` must lie in 1..{model.params.n_elements}')
    return axis_points((numbers - 0.5) * model.params.element_length)


def deformation_gradients(model: BeamPhysics, f: np.ndarray, points: np.ndarray) -> np.ndarray:
    """F = ∂r/∂X at beam material points, shape (n, 3, 3) (spec §5)."""
    k, local = _locate(model, points)
    element_nodes = elements.element_coordinates(model.nodes(f))[k]  # (n, 2P, 3)
    G = elements.shape_gradients(model.params.element, local, model.params.element_length)
    return np.einsum('nai,naj->nij', element_nodes, G)


def jacobians(model: BeamPhysics, f: np.ndarray, points: np.ndarray) -> np.ndarray:
    """J = det F at beam material points, shape (n,); ≈ 1 for the penalised beam."""
    return materials.jacobian(deformation_gradients(model, f, points))


def second_piola(model: BeamPhysics, f: np.ndarray, points: np.ndarray) -> np.ndarray:
    """PK2 stress S [Pa] at points, shape (n, 3, 3); (5.47) for Neo-Hookean [R-8]."""
    F = deformation_gradients(model, f, points)
    return materials.second_piola(F, model.material_code, model.material_params)


def free_end_stress(model: BeamPhysics, f: np.ndarray) -> np.ndarray:
    """PK2 S (3, 3) [Pa] at the free end's centroid (L, 0, 0); S[0, 0] is Fig. 5.21's S_xx."""
    return second_piola(model, f, axis_points([model.params.length]))[0]


def positions(model: BeamPhysics, f: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Current positions r(X) [m] of beam material points, shape (n, 3)."""
    k, local = _locate(model, points)
    element_nodes = elements.element_coordinates(model.nodes(f))[k]
    s = elements.shape_functions(
        model.params.element, local[:, 0], local[:, 1], local[:, 2], model.params.element_length
    )
    return np.einsum('na,nai->ni', s, element_nodes)


def tip_position(model: BeamPhysics, f: np.ndarray) -> np.ndarray:
    """Tip centroid r(L, 0, 0) [m], the last node's position vector."""
    return model.nodes(f)[-1, 0].copy()


def mid_position(model: BeamPhysics, f: np.ndarray) -> np.ndarray:
    """Mid-span centroid r(L/2, 0, 0) [m]."""
    return positions(model, f, axis_points([model.params.length / 2.0]))[0]


def position_history(model: BeamPhysics, q: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Positions of material points along a trajectory q (k, n_f): shape (k, n_points, 3)."""
    k, local = _locate(model, points)
    s = elements.shape_functions(
        model.params.element, local[:, 0], local[:, 1], local[:, 2], model.params.element_length
    )  # (n_points, 2P)
    E = np.stack([elements.element_coordinates(model.nodes(qi))[k] for qi in q])
    return np.einsum('na,tnai->tni', s, E)


# --- comparison and export ----------------------------------------------------------------


def lrms_error(reference: np.ndarray, other: np.ndarray) -> np.ndarray:
    """log10 RMS error per direction (eq. 5.46, [R-18]).

    log10 √( 1/(N_x N_t) Σ_i Σ_j (x^ref_i(t_j) − x_i(t_j))² ) for each of x, y, z.

    Parameters
    ----------
    reference, other : ndarray, shape (N_t, N_x, 3), [m]
        Positions of the same material points at the same times.

    Returns
    -------
    ndarray, shape (3,)
        log10 of the RMS difference in x, y and z (−inf where identical).
    """
    reference, other = np.asarray(reference), np.asarray(other)
    if reference.shape != other.shape or reference.ndim != 3:
        raise ValueError('`reference` and `other` must both have shape (N_t, N_x, 3)')
    rms = np.sqrt(np.mean((reference - other) ** 2, axis=(0, 1)))
    with np.errstate(divide='ignore'):
        return np.log10(rms)


TIP_CSV_COLUMNS = ('t', 'tip_x', 'tip_y', 'tip_z', 'mid_x', 'mid_y', 'mid_z')


def tip_history_csv(model: BeamPhysics, t: np.ndarray, q: np.ndarray, path=None) -> str:
    """Tip and mid-span centroid history as CSV (columns `TIP_CSV_COLUMNS`, SI units).

    Parameters
    ----------
    model : BeamPhysics
    t : ndarray, shape (k,), [s]
    q : ndarray, shape (k, n_f)
        Recorded reduced coordinates (e.g. ``Trajectory.q``).
    path : str or os.PathLike, optional
        Where to write the file; the CSV text is returned either way.
    """
    t = np.asarray(t, dtype=float)
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape[0] != t.size or q.shape[1] != model.n_free:
        raise ValueError(f'`q` must have shape ({t.size}, {model.n_free}), got {q.shape}')
    points = axis_points([model.params.length, model.params.length / 2.0])
    xyz = position_history(model, q, points)  # (k, 2, 3)
    table = np.column_stack((t, xyz[:, 0], xyz[:, 1]))
    buffer = io.StringIO()
    np.savetxt(
        buffer, table, delimiter=',', header=','.join(TIP_CSV_COLUMNS), comments='', fmt='%.17g'
    )
    text = buffer.getvalue()
    if path is not None:
        with open(os.fspath(path), 'w', encoding='utf-8') as handle:
            handle.write(text)
    return text

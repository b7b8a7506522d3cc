"""Turn a recording into numbers and pictures (``ucm analyze RUN.mcap``).

The same summary serves every mode (embedded, lockstep, realtime): it is computed from
the MCAP, never from the live run. Generic metrics: scenario, mode, seed, sim time;
``control_onset`` (first time max |F_C| exceeds 1 in the plant's unit of F_C, `control_unit`:
the thesis's "around 9 s" of ch. 3; and
``control_onset_1e_3``), ``peak_control`` and when it occurs. Each plant adds its own
numbers, plots and CSV exports through its registry entry (`ucm_dynamics.plants`).
``--json`` writes the same numbers with their units in the key names (`json_summary`:
``t_reach_1pct_s``, ``H0_J``, ``tip_lowest_z_m``, ...); ``--plots`` adds ``markers.png``, one
recorded ``/<plant>/markers`` frame drawn in 3-D (`plot_marker_frame`).
"""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path

import numpy as np

from ucm_bringup.mcap_reader import (
    DamagedRecordingError,
    read_channels,
    read_columns,
    read_metadata,
)
from ucm_dynamics import plants
from ucm_dynamics.analysis import log_rows
from ucm_dynamics.recording import Recording, Series
from ucm_msgs_py import topics


def _plant_of(channels) -> tuple[str, str]:
    """``(plant, namespace)`` of the recorded ``[/ns]/<plant>/state``."""
    for topic in channels:
        if topic.endswith('/state'):
            ns, name = topics.split_namespace(topic)
            return name.rsplit('/', 2)[-2], ns
    raise ValueError('`RUN.mcap` holds no /<plant>/state topic')


#: states kept by `load_recording` (decimated beyond: analysis memory stays bounded,
#: ~3 x 8 n bytes per state; energies, controls and diagnostics are read whole)
MAX_STATES = 200_000


def load_recording(
    path: str | os.PathLike, max_states: int | None = MAX_STATES, summary_only: bool = False
) -> Recording:
    """Read a recording's state, control, energy and diagnostic topics into arrays.

    One streaming pass without rclpy (`mcap_reader.read_columns`): memory is the arrays; a file
    whose CRCs do not match raises `mcap_reader.DamagedRecordingError` (no numbers from it). The
    states are decimated by a whole stride when there are more than `max_states`
    (``metadata['ucm_analysis']['state_stride']`` says by how much). `summary_only` reads
    of the states only the arrays the plant's metrics use (`Analysis.summary_fields`; the
    others are ``(k, 0)``): what `summarize` needs, at a fraction of the memory.
    """
    path = Path(path)
    if not path.is_file():
        what = 'is a directory, not a recording' if path.is_dir() else 'does not exist'
        raise ValueError(f'`RUN.mcap` {path} {what}')
    try:
        channels = read_channels(path)
    except DamagedRecordingError:
        raise
    except Exception as exc:
        raise ValueError(f'`RUN.mcap` {path} is not a finalised MCAP recording ({exc})') from None
    plant, ns = _plant_of(channels)
    state_t, control_t, energy_t = (
        topics.state_topic(plant, ns),
        topics.control_topic(plant, ns),
        topics.energy_topic(plant, ns),
    )
    diagnostic_topics = [t for t in channels if _is_diagnostic(t, plant, ns)]
    wanted = [t for t in (state_t, control_t, energy_t, *diagnostic_topics) if t in channels]
    limits = {state_t: max_states} if max_states else None
    state_fields = ['position', 'velocity', 'effort']
    if summary_only:
        from ucm_dynamics import plants

        state_fields = [f for f in state_fields if f in plants.get(plant).analysis.summary_fields]
    run = read_columns(
        path,
        wanted,
        max_samples=limits,
        fields={
            state_t: state_fields,
            control_t: ['effort'],
            energy_t: ['position'],
            **{t: ['position', 'velocity'] for t in diagnostic_topics},
        },
    )
    state = run.get(state_t)
    if state is None or state.t_ns.size == 0:
        raise ValueError(f'`RUN.mcap` {path} has no state messages')
    metadata = read_metadata(path)
    stride = max(1, -(-channels[state_t].count // state.t_ns.size))
    in_file = str(channels[state_t].count)
    metadata['ucm_analysis'] = {'state_stride': str(stride), 'states_in_file': in_file}
    energy = run.get(energy_t)
    control = run.get(control_t)
    diagnostics = {
        topic.rsplit('/', 1)[-1]: Series(
            run[topic].t_ns * 1e-9,
            list(run[topic].names),
            run[topic].position,
            run[topic].velocity,
        )
        for topic in diagnostic_topics
        if run[topic].t_ns.size
    }
    has_control = control is not None and control.t_ns.size > 0
    none = np.zeros((state.t_ns.size, 0))
    return Recording(
        plant,
        metadata,
        list(state.names),
        state.t_ns * 1e-9,
        none if state.position is None else state.position,
        none if state.velocity is None else state.velocity,
        none if state.effort is None else state.effort,
        np.zeros(0) if energy is None else energy.t_ns * 1e-9,
        {} if energy is None else {k: energy.position[:, i] for i, k in enumerate(energy.names)},
        control.t_ns * 1e-9 if has_control else np.zeros(0),
        control.effort if has_control else np.zeros((0, 0)),
        list(control.names) if has_control else [],
        diagnostics,
    )


def load(path: str | os.PathLike, max_states: int | None = MAX_STATES):
    """A recording's histories as one `xarray.Dataset`, for analysis in a notebook.

    Variables, each with its ``units`` attribute (``'SI'``: each coordinate's own, named in
    the ``*_unit`` coordinates), along their own time axis [s]:

    - ``q``, ``v``, ``effort`` (``t``, ``coordinate``): the states (`load_recording`, decimated
      beyond `max_states`); ``q_unit``, ``v_unit``, ``effort_unit`` per coordinate;
    - ``energy_<label>`` (``energy_t``) [J]: each energy of ``/<plant>/energy``;
    - ``control`` (``control_t``, ``actuated``): the controller's answers, in the plant's unit
      of F_C (`control_unit`);
    - ``<suffix>``, ``<suffix>_rate`` (``<suffix>_t``, ``<suffix>_row``): each diagnostic
      (``constraint_error``: phi and phi' per row).

    The attributes carry the plant, the run's ``ucm_run`` metadata (scenario, mode, run id,
    ...). ``load(RUN).to_dataframe()`` and ``ds['q'].to_pandas()`` give pandas tables.
    """
    import xarray as xr

    rec = load_recording(path, max_states=max_states)
    units = [coordinate_units(rec.plant, n) for n in rec.names]
    coords = {
        't': ('t', rec.t, {'units': 's'}),
        'coordinate': rec.names,
        'energy_t': ('energy_t', rec.energy_t, {'units': 's'}),
        'control_t': ('control_t', rec.control_t, {'units': 's'}),
        'actuated': rec.control_names,
    }
    data = {}
    for i, name in enumerate(('q', 'v', 'effort')):
        per_coordinate = [u[i] for u in units]
        coords[f'{name}_unit'] = ('coordinate', per_coordinate)
        uniform = per_coordinate[0] if len(set(per_coordinate)) == 1 else 'SI'
        data[name] = (('t', 'coordinate'), getattr(rec, name), {'units': uniform})
    for label, values in rec.energy.items():
        data[f'energy_{label}'] = ('energy_t', values, {'units': 'J'})
    data['control'] = (
        ('control_t', 'actuated'),
        rec.control.reshape(rec.control_t.size, len(rec.control_names)),
        {'units': control_unit(rec.plant)},
    )
    for suffix, series in rec.diagnostics.items():
        coords[f'{suffix}_t'] = (f'{suffix}_t', series.t, {'units': 's'})
        coords[f'{suffix}_row'] = series.names
        dims = (f'{suffix}_t', f'{suffix}_row')
        data[suffix] = (dims, series.position, {'units': 'SI'})
        data[f'{suffix}_rate'] = (dims, series.velocity, {'units': 'SI/s'})
    attrs = {'plant': rec.plant, **rec.metadata.get('ucm_run', {})}
    return xr.Dataset(data, coords=coords, attrs=attrs)


def _is_diagnostic(topic: str, plant: str, ns: str = '') -> bool:
    """A JointState diagnostic of a controller (``[/ns]/<controller>/constraint_error``)."""
    if ns and not topic.startswith(ns + '/'):
        return False
    parts = topic[len(ns) :].strip('/').split('/')
    return (
        len(parts) == 2
        and parts[0] != plant
        and parts[1] != 'parameter_changes'
        and topics.type_for_topic(topic) is not None
    )


def _first_time(t: np.ndarray, mask: np.ndarray) -> float | None:
    idx = np.flatnonzero(mask)
    return float(t[idx[0]]) if idx.size else None


def _analysis(rec: Recording):
    """The plant's `ucm_dynamics.analysis.Analysis`."""
    from ucm_dynamics import plants

    return plants.get(rec.plant).analysis


GENERIC_LABELS = (
    ('scenario', 'scenario'),
    ('mode', 'mode'),
    ('seed', 'seed'),
    ('t_end', 'sim time [s]'),
)
#: the unit suffix of a ``--json`` key (`Analysis.json_keys`) as the summary writes it
UNIT_TEXT = {'N': 'N', 'Nm': 'N m', 'rad_s2': 'rad/s²', 'si': 'SI'}


def control_unit(plant: str) -> str:
    """The unit of the plant's control F_C, from its ``peak_control`` json key
    (`Analysis.json_keys`: ``peak_control_rad_s2`` -> ``rad/s²``); ``SI`` (each coordinate's
    own) for a plant that names none."""
    own = plants.get(plant).analysis.json_keys if plant in plants.names() else {}
    suffix = own.get('peak_control', 'peak_control_si').removeprefix('peak_control_')
    return UNIT_TEXT.get(suffix, suffix)


def coordinate_units(plant: str, name: str) -> tuple[str, str, str]:
    """Units of coordinate `name` of `plant`: (q, q', effort) (`Analysis.coordinate_units`;
    ``SI`` for each when the plant names none)."""
    units = plants.get(plant).analysis.coordinate_units if plant in plants.names() else None
    return ('SI', 'SI', 'SI') if units is None else units(name)


def control_labels(plant: str) -> tuple[tuple[str, str], ...]:
    """The summary labels of the control's numbers, in the plant's unit of F_C."""
    unit = control_unit(plant)
    return (
        ('control_onset', f'control onset, max|F_C| > 1 {unit} [s]'),
        ('peak_control', f'peak |F_C| [{unit}]'),
    )


def summarize(rec: Recording) -> dict:
    """The run's metrics: the generic ones, the control's, and the plant's own."""
    run = rec.metadata.get('ucm_run', {})
    out: dict = {
        'plant': rec.plant,
        'scenario': run.get('scenario', ''),
        'mode': run.get('mode', ''),
        'seed': run.get('seed', 'none'),
        'samples': int(rec.t.size),
        't_end': float(rec.t[-1]),
    }
    from ucm_dynamics.objectives import analysis as objective

    metrics = objective.metrics if objective.is_objective_run(rec) else _analysis(rec).metrics
    if metrics is not None:  # a written objective's rows, else the plant's own numbers
        out.update(metrics(rec))
    if rec.control.size:
        mag = np.max(np.abs(rec.control), axis=1)
        out.update(
            control_onset=_first_time(rec.control_t, mag > 1.0),
            control_onset_1e_3=_first_time(rec.control_t, mag > 1e-3),
            peak_control=float(mag.max()),
            peak_control_time=float(rec.control_t[int(np.argmax(mag))]),
        )
    return out


#: a sampled constraint error above this [m, rad or 1 per row] is reported after a
#: sample-and-hold run (a continuous law holds it at round-off, ~1e-14)
CONSTRAINT_WARNING = 1e-6


def held_control_warning(rec: Recording, hold: float | None) -> str | None:
    """One warning line when a sample-and-hold run (control held for `hold` [s]; None: the
    continuous law) let its constraint error grow past `CONSTRAINT_WARNING` and beyond
    twice its value at the start: the peak, when, the period and what to try. A law that
    converges from a large initial error (the gyroscopes' synchronisation) says nothing."""
    error = rec.diagnostics.get('constraint_error')
    if hold is None or error is None or not error.t.size or not error.position.size:
        return None
    size = np.abs(error.position)
    at, row = np.unravel_index(int(np.argmax(size)), size.shape)
    peak, start = float(size[at, row]), float(size[0].max())
    if not (peak > CONSTRAINT_WARNING and peak > 2.0 * start):
        return None
    return (
        f'[ucm] warning: the constraint error reached {peak:.2g} (row {error.names[row]}; '
        f'> {CONSTRAINT_WARNING:g}) at t = {float(error.t[at]):.6g} s, from {start:.2g} at '
        f'the start: the control period {hold:g} s is too coarse for this law (the force is '
        f'held between samples); try `--control-period {hold / 10:g}` or smaller, or '
        '`--mode embedded` for the continuous law'
    )


def format_summary(summary: dict) -> str:
    """Human-readable lines of a summary."""
    from ucm_dynamics import plants

    def fmt(value):
        if value is None:
            return 'never'
        if isinstance(value, float):
            return f'{value:.6g}'
        if isinstance(value, list):
            return ', '.join(f'{x:.6g}' for x in value)
        return str(value)

    from ucm_dynamics.objectives import analysis as objective

    labels = [*GENERIC_LABELS, *control_labels(summary.get('plant', ''))]
    if summary.get(objective.LAW_KEY) == objective.LAW:
        labels[4:4] = objective.summary_labels(summary)
    elif summary.get('plant') in plants.names():
        labels[4:4] = plants.get(summary['plant']).analysis.summary_labels
    width = max(len(label) for _, label in labels)
    return '\n'.join(
        f'  {label:<{width}}  {fmt(summary[key])}' for key, label in labels if key in summary
    )


def _write_table(path: Path, header: list[str], columns: list[np.ndarray]) -> Path:
    """CSV with exact float text (repr), written to ``path.part`` and renamed."""
    tmp = path.with_name(path.name + '.part')
    with open(tmp, 'w', newline='') as handle:
        writer = csv.writer(handle)
        writer.writerow(header)
        table = np.column_stack(columns) if columns else np.zeros((0, 0))
        for row in table:
            writer.writerow([repr(float(x)) for x in row])
    tmp.replace(path)
    return path


def write_csv(rec: Recording, path: str | os.PathLike) -> list[Path]:
    """State samples (t, q_i, v_i, effort_i) to ``path``; next to it ``<stem>_energy.csv``,
    ``<stem>_control.csv``, one file per diagnostic, and the plant's own exports."""
    path = Path(path)
    if not path.parent.is_dir():
        raise ValueError(f'`--csv` {path}: the directory {path.parent} does not exist')
    stem = path.with_suffix('')
    units = [coordinate_units(rec.plant, n) for n in rec.names]
    written = [
        _write_table(
            path,
            ['t [s]']
            + [f'q_{n} [{u[0]}]' for n, u in zip(rec.names, units, strict=True)]
            + [f'v_{n} [{u[1]}]' for n, u in zip(rec.names, units, strict=True)]
            + [f'effort_{n} [{u[2]}]' for n, u in zip(rec.names, units, strict=True)],
            [rec.t, rec.q, rec.v, rec.effort],
        )
    ]
    if rec.energy:
        labels = list(rec.energy)
        written.append(
            _write_table(
                stem.with_name(stem.name + '_energy.csv'),
                ['t [s]'] + [f'{k} [J]' for k in labels],
                [rec.energy_t, *[rec.energy[k] for k in labels]],
            )
        )
    if rec.control.size:
        written.append(
            _write_table(
                stem.with_name(stem.name + '_control.csv'),
                ['t [s]'] + [f'{n} [{control_unit(rec.plant)}]' for n in rec.control_names],
                [rec.control_t, rec.control],
            )
        )
    for suffix, series in rec.diagnostics.items():
        written.append(
            _write_table(
                stem.with_name(f'{stem.name}_{suffix}.csv'),
                ['t [s]'] + [f'{n}' for n in series.names] + [f'{n}_rate' for n in series.names],
                [series.t, series.position, series.velocity],
            )
        )
    exports = _analysis(rec).exports
    if exports is not None:
        written += exports(rec, stem)
    return written


def make_plots(rec: Recording, directory: str | os.PathLike) -> list[Path]:
    """PNG plots: energy (and its error), control forces, then the plant's own."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    out_dir = Path(directory)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    title = rec.title
    if 'total' in rec.energy:
        h, t = rec.energy['total'], rec.energy_t
        fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
        if 'target' in rec.energy and np.any(rec.energy['target']):  # H against H*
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
        ax.set_ylabel(f'control F_C [{control_unit(rec.plant)}]')
        ax.set_title(f'{title}: UK control forces')
        ax.legend(fontsize=7, ncol=4)
        fig.tight_layout()
        written.append(out_dir / 'control.png')
        fig.savefig(written[-1], dpi=110)
        plt.close(fig)
    plots = _analysis(rec).plots
    if plots is not None:
        written += plots(rec, out_dir)
    error = rec.diagnostics.get('constraint_error')
    path = out_dir / 'constraint_error.png'
    if error is not None and error.t.size and path not in written:  # a written objective's
        written.append(_constraint_error_plot(plt, error, title, path))
    return written


def _constraint_error_plot(plt, error, title: str, path: Path) -> Path:
    """Each row's |phi| (solid) and |phi'| (dashed) on a log axis, named by label."""
    fig, ax = plt.subplots(figsize=(8, 3.5))
    names = error.names[:12]
    lines = log_rows(ax, error.t, error.position[:, : len(names)], names, lw=0.9)
    for j, line in enumerate(lines):
        rate = _positive(error.velocity[:, j])
        if line is not None and np.isfinite(rate).any():
            ax.semilogy(error.t, rate, '--', lw=0.6, color=line.get_color())
    ax.set_xlabel('t [s]')
    ax.set_ylabel("|phi| (solid), |phi'| (dashed)")
    ax.set_title(f'{title}: constraint error')
    ax.legend(fontsize=7, ncol=4)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _positive(values: np.ndarray) -> np.ndarray:
    """|values| with exact zeros as gaps (a log axis has no 0)."""
    size = np.abs(values)
    return np.where(size > 0, size, np.nan)


def animate(
    rec: Recording, path: str | os.PathLike, *, seconds: float = 6.0, fps: int = 20
) -> Path:
    """A GIF of the plant's outline over time (matplotlib + pillow; the registry's
    ``outline``: a displacement profile, a deformed shape), about `seconds` long.

    The axes are drawn once; each frame restores them and draws only the outline and the
    title (blitting), so a frame costs milliseconds rather than a full redraw (0.4 s of
    CPU, most of it tick labels: 120 frames took 50 s with FuncAnimation).
    """
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from PIL import Image

    path = Path(path)
    if path.suffix.lower() != '.gif':
        raise ValueError(f'`--animate` must name a .gif file; got {path}')
    if not path.parent.is_dir():
        raise ValueError(f'`--animate` {path}: the directory {path.parent} does not exist')
    outline = _analysis(rec).outline
    if outline is None:
        raise ValueError(f'`--animate`: plant {rec.plant!r} has no outline to animate')
    x_label, y_label, xs, ys = outline(rec)
    frames = np.unique(np.linspace(0, rec.t.size - 1, max(2, int(seconds * fps))).astype(int))
    fig, ax = plt.subplots(figsize=(7, 4))
    pad = 0.05 * (max(np.ptp(ys), np.ptp(xs)) or 1.0)
    ax.set_xlim(np.min(xs) - pad, np.max(xs) + pad)
    ax.set_ylim(np.min(ys) - pad, np.max(ys) + pad)
    if x_label.endswith('[m]') and y_label.endswith('[m]'):
        ax.set_aspect('equal', adjustable='box')  # keep the limits: the whole path shows
    ax.set_xlabel(x_label)
    ax.set_ylabel(y_label)
    ax.grid(alpha=0.3)
    (line,) = ax.plot([], [], '.-', lw=1.5, animated=True)
    title = ax.set_title(f'{rec.title}: t = {rec.t[-1]:.4g} s', animated=True)
    fig.canvas.draw()  # the static part, once
    background = fig.canvas.copy_from_bbox(fig.bbox)
    images = []
    for i in frames:
        fig.canvas.restore_region(background)
        line.set_data(xs[i], ys[i])
        title.set_text(f'{rec.title}: t = {rec.t[i]:.4g} s')
        ax.draw_artist(line)
        fig.draw_artist(title)
        rgba = np.asarray(fig.canvas.buffer_rgba())
        images.append(Image.fromarray(rgba[..., :3].copy()).quantize(colors=64))
    plt.close(fig)
    tmp = path.with_name(path.stem + '.part.gif')
    images[0].save(tmp, save_all=True, append_images=images[1:], duration=round(1000 / fps),
                   loop=0)  # fmt: skip
    tmp.replace(path)
    return path


def load_marker_frame(
    path: str | os.PathLike, rec: Recording, t: float | None = None
) -> tuple[float, object] | None:
    """The recorded ``/<plant>/markers`` frame (a ``visualization_msgs/MarkerArray``) nearest
    sim time `t` [s]; by default the instant of the peak control (the actuators at work), or
    the last frame of an uncontrolled run. ``(t_frame, array)``, or None without markers.

    One streaming pass over the topic; only the chosen message is deserialized.
    """
    from rclpy.serialization import deserialize_message

    from ucm_bringup.mcap_reader import iter_raw
    from ucm_msgs_py import schemas

    topic = topics.markers_topic(rec.plant)
    if topic not in read_channels(path):
        return None
    if t is None and rec.control.size:
        t = float(rec.control_t[int(np.argmax(np.max(np.abs(rec.control), axis=1)))])
    best = None
    for _, type_name, _, publish_ns, raw in iter_raw(path, [topic]):
        # the frame's stamp is its sim time (the publish time of a recorded message)
        if best is None or t is None or abs(publish_ns * 1e-9 - t) <= abs(best[0] - t):
            best = (publish_ns * 1e-9, type_name, raw)
    if best is None:
        return None
    return best[0], deserialize_message(best[2], schemas.message_class(best[1]))


def _quaternion_z(q) -> np.ndarray:
    """The image of +z under the rotation of quaternion `q` (x, y, z, w)."""
    x, y, z, w = q.x, q.y, q.z, q.w
    return np.array([2 * (x * z + w * y), 2 * (y * z - w * x), 1 - 2 * (x * x + y * y)])


def plot_marker_frame(frame: tuple[float, object], title: str, path: str | os.PathLike) -> Path:
    """Draw a MarkerArray in 3-D as Foxglove's 3-D panel shows it (frame ``world``, equal
    axes): sphere lists as points of their diameter and colours, line strips, arrows and
    cylinders. Writes the PNG `path`."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    t, array = frame
    pieces = []  # (kind, namespace, points (k, 3), colours (k, 4), scale, vectors)
    for m in array.markers:
        colour = np.array([m.color.r, m.color.g, m.color.b, m.color.a or 1.0])
        if m.type in (m.SPHERE_LIST, m.LINE_STRIP):
            pts = np.array([[p.x, p.y, p.z] for p in m.points]).reshape(-1, 3)
            cols = np.array([[c.r, c.g, c.b, c.a] for c in m.colors]).reshape(-1, 4)
            if cols.shape[0] != pts.shape[0]:
                cols = np.broadcast_to(colour, (pts.shape[0], 4))
            kind = 'spheres' if m.type == m.SPHERE_LIST else 'line'
            pieces.append((kind, m.ns, pts, cols, m.scale.x, None))
        elif m.type == m.ARROW and len(m.points) == 2:
            tail = np.array([m.points[0].x, m.points[0].y, m.points[0].z])
            head = np.array([m.points[1].x, m.points[1].y, m.points[1].z])
            pieces.append(('arrow', m.ns, tail[None], colour[None], m.scale.x, head - tail))
        elif m.type == m.CYLINDER:
            c = np.array([m.pose.position.x, m.pose.position.y, m.pose.position.z])
            half = 0.5 * m.scale.z * _quaternion_z(m.pose.orientation)
            pts = np.array([c - half, c + half])
            pieces.append(('line', m.ns, pts, colour[None].repeat(2, 0), m.scale.x, None))
    if not pieces:
        raise ValueError('the markers frame has nothing to draw')
    lo, hi = _bounds(pieces)
    span = float(np.max(hi - lo)) or 1.0
    arrows = [p for p in pieces if p[0] == 'arrow']
    longest = max((float(np.linalg.norm(p[5])) for p in arrows), default=0.0)
    # arrows below DETAIL_ARROW of the picture's size vanish in it: a second view around them
    detail = bool(arrows) and longest < DETAIL_ARROW * span
    row = 3.8 if _extent(lo, hi)[0] > CHAIN * _extent(lo, hi)[1:].max() else 4.6  # [in]
    fig = plt.figure(figsize=(10, row * (1.5 if detail else 1.0) + 0.4))
    ax = fig.add_subplot(2 if detail else 1, 1, 1, projection='3d', computed_zorder=False)
    _draw_pieces(ax, pieces, lo, hi)
    ax.set_title(f'{title}: /markers at t = {t:.4g} s (frame world)')
    ax.legend(loc='upper left', fontsize=8, bbox_to_anchor=(0.0, 1.0))
    if detail:
        box_lo, box_hi = _bounds(arrows)
        pad = max(2.0 * longest, 0.04 * span)
        box_lo, box_hi = box_lo - pad, box_hi + pad
        near = _within(pieces, box_lo, box_hi)
        zoom = fig.add_subplot(2, 1, 2, projection='3d', computed_zorder=False)
        lo2, hi2 = _bounds(near)
        _draw_pieces(zoom, near, lo2, hi2)
        zoom.set_title(
            f'around the control force arrows (x {box_lo[0]:.4g} to {box_hi[0]:.4g} m)', fontsize=9
        )
    fig.subplots_adjust(left=0.0, right=0.9, bottom=0.02, top=0.92, hspace=0.05)
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


#: an arrow shorter than this fraction of the frame's size gets a detail view (`plot_marker_frame`)
DETAIL_ARROW = 0.05


def _bounds(pieces) -> tuple[np.ndarray, np.ndarray]:
    """Lowest and highest corner [m] of the pieces' points (and arrow heads)."""
    every = np.vstack([p[2] for p in pieces] + [p[2] + p[5] for p in pieces if p[0] == 'arrow'])
    return every.min(axis=0), every.max(axis=0)


def _within(pieces, lo: np.ndarray, hi: np.ndarray) -> list:
    """The pieces' points inside the box [lo, hi] (a line keeps its segments that touch it)."""
    kept = []
    for kind, ns, pts, cols, scale, vec in pieces:
        inside = np.all((pts >= lo) & (pts <= hi), axis=1)
        if kind == 'line':  # a segment stays if either end is inside
            inside[:-1] |= inside[1:]
            inside[1:] |= inside[:-1].copy()
        if inside.any():
            kept.append((kind, ns, pts[inside], cols[inside], scale, vec))
    return kept


#: a picture this many times longer along x than across is a chain, seen from the front
CHAIN = 4.0


def _extent(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The drawn box's size [m]: the points' with a margin; a flat picture (a chain along
    x) keeps some depth, as a 3-D view does."""
    span = float(np.max(hi - lo)) or 1.0
    return np.maximum(hi - lo, 0.06 * span) + 0.1 * span


def _draw_pieces(ax, pieces, lo: np.ndarray, hi: np.ndarray) -> None:
    """Draw the pieces on the 3-D axes `ax` with equal axes over the box [lo, hi]."""
    extent = _extent(lo, hi)
    centre = 0.5 * (lo + hi)
    ax.set_xlim(centre[0] - extent[0] / 2, centre[0] + extent[0] / 2)
    ax.set_ylim(centre[1] - extent[1] / 2, centre[1] + extent[1] / 2)
    ax.set_zlim(centre[2] - extent[2] / 2, centre[2] + extent[2] / 2)
    # a long box along x (a chain) is seen from the front and fills the canvas's width
    chain = extent[0] > CHAIN * extent[1:].max()
    ax.set_box_aspect(tuple(extent), zoom=2.2 if chain else 1.0)
    ax.view_init(elev=14, azim=-82) if chain else ax.view_init(elev=22, azim=-62)
    fig = ax.get_figure()
    points_per_m = 0.75 * fig.get_figwidth() * 72 / float(np.max(extent))
    seen = set()
    for kind, ns, pts, cols, scale, vec in pieces:
        label = None if ns in seen else ns
        seen.add(ns)
        if kind == 'spheres':
            size = max(scale * points_per_m, 5.0) ** 2  # at least 5 pt across
            ax.scatter(*pts.T, s=size, c=np.clip(cols, 0, 1), edgecolors='0.3',
                       linewidths=0.3, depthshade=False, label=label, clip_on=False)  # fmt: skip
        elif kind == 'line':
            width = float(np.clip(scale * points_per_m, 1.0, 12.0))
            ax.plot(*pts.T, color=np.clip(cols[0], 0, 1), lw=width, label=label, clip_on=False)
        else:
            for tail, arrow in zip(pts, np.broadcast_to(vec, pts.shape), strict=True):
                ax.quiver(*tail, *arrow, color=np.clip(cols[0, :3], 0, 1), lw=3.0,
                          arrow_length_ratio=0.3, label=label)  # fmt: skip
                label = None
    ax.set_xlabel('x [m]', labelpad=14)  # clear of the tick labels
    ax.set_ylabel('y [m]')
    ax.set_zlabel('z [m]')
    ax.locator_params(axis='y', nbins=3)
    ax.locator_params(axis='z', nbins=3)
    if chain:  # the depth is seen edge-on: no ticks; z's label inside the canvas
        ax.set_yticks([])
        ax.set_ylabel('')
        ax.zaxis.set_rotate_label(False)
        ax.set_zlabel('z [m]', labelpad=-6)


#: generic `summarize` key -> ``--json`` key: every number carries its unit as a suffix; each
#: plant adds its own (`Analysis.json_keys`). Keys not listed (names, counts, ratios) keep
#: their name.
JSON_KEYS: dict[str, str] = {
    't_end': 't_end_s',
    'control_onset': 'control_onset_s',
    'control_onset_1e_3': 'control_onset_1e_3_s',
    'peak_control_time': 'peak_control_time_s',
}
#: keys that are names, counts or ratios (no unit)
UNITLESS_KEYS = frozenset(
    ('plant', 'scenario', 'mode', 'seed', 'samples', 'slaves', 'constraint_rows',
     'energy_drift_relative')
)  # fmt: skip


def json_summary(summary: dict) -> dict:
    """`summary` with the ``--json`` keys (`JSON_KEYS` and the plant's): units in the names."""
    plant = summary.get('plant')
    own = plants.get(plant).analysis.json_keys if plant in plants.names() else {}
    keys = {**JSON_KEYS, **own}
    return {keys.get(key, key): value for key, value in summary.items()}


def summary_json(summary: dict) -> str:
    """The ``ucm analyze --json`` text: `json_summary` of `summary`, sorted keys."""
    return json.dumps(json_summary(summary), indent=2, sort_keys=True)

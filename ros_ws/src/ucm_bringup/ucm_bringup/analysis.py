"""Turn a recording into numbers and pictures (``ucm analyze RUN.mcap``).

The same summary serves every mode (embedded, lockstep, realtime): it is computed from
the MCAP, never from the live run. Generic metrics: scenario, mode, seed, sim time;
``control_onset`` (first time max |F_C| exceeds 1, the thesis's "around 9 s" of ch. 3; and
``control_onset_1e-3``), ``peak_control`` and when it occurs. Each plant adds its own
numbers, plots and CSV exports through its registry entry (`ucm_dynamics.plants`).
"""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path

import numpy as np

from ucm_bringup.mcap_io import read_channels, read_columns, read_metadata
from ucm_dynamics.recording import Recording, Series
from ucm_msgs_py import topics


def _plant_of(channels) -> str:
    for topic in channels:
        if topic.endswith('/state'):
            return topic.rsplit('/', 2)[-2]
    raise ValueError('`RUN.mcap` holds no /<plant>/state topic')


#: states kept by `load_recording` (decimated beyond: analysis memory stays bounded,
#: ~3 x 8 n bytes per state; energies, controls and diagnostics are read whole)
MAX_STATES = 200_000


def load_recording(
    path: str | os.PathLike, max_states: int | None = MAX_STATES, summary_only: bool = False
) -> Recording:
    """Read a recording's state, control, energy and diagnostic topics into arrays.

    One streaming pass without rclpy (`mcap_io.read_columns`): memory is the arrays. The
    states are decimated by a whole stride when there are more than `max_states`
    (``metadata['ucm_analysis']['state_stride']`` says by how much). `summary_only` reads
    of the states only the arrays the plant's metrics use (`PlantSpec.summary_fields`; the
    others are ``(k, 0)``): what `summarize` needs, at a fraction of the memory.
    """
    path = Path(path)
    if not path.is_file():
        what = 'is a directory, not a recording' if path.is_dir() else 'does not exist'
        raise ValueError(f'`RUN.mcap` {path} {what}')
    try:
        channels = read_channels(path)
    except Exception as exc:
        raise ValueError(f'`RUN.mcap` {path} is not a finalised MCAP recording ({exc})') from None
    plant = _plant_of(channels)
    state_t, control_t, energy_t = (
        topics.state_topic(plant),
        topics.control_topic(plant),
        topics.energy_topic(plant),
    )
    diagnostic_topics = [t for t in channels if _is_diagnostic(t, plant)]
    wanted = [t for t in (state_t, control_t, energy_t, *diagnostic_topics) if t in channels]
    limits = {state_t: max_states} if max_states else None
    state_fields = ['position', 'velocity', 'effort']
    if summary_only:
        from ucm_dynamics import plants

        state_fields = [f for f in state_fields if f in plants.get(plant).summary_fields]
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


def _is_diagnostic(topic: str, plant: str) -> bool:
    """A JointState diagnostic of a controller (``/<controller>/constraint_error``)."""
    parts = topic.strip('/').split('/')
    return len(parts) == 2 and parts[0] != plant and topics.type_for_topic(topic) is not None


def _first_time(t: np.ndarray, mask: np.ndarray) -> float | None:
    idx = np.flatnonzero(mask)
    return float(t[idx[0]]) if idx.size else None


def _spec(rec: Recording):
    from ucm_dynamics import plants

    return plants.get(rec.plant)


GENERIC_LABELS = (
    ('scenario', 'scenario'),
    ('mode', 'mode'),
    ('seed', 'seed'),
    ('t_end', 'sim time [s]'),
)
CONTROL_LABELS = (
    ('control_onset', 'control onset, max|F_C| > 1 N [s]'),
    ('peak_control', 'peak |F_C| [N]'),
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
    spec = _spec(rec)
    if spec.metrics is not None:
        out.update(spec.metrics(rec))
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
    from ucm_dynamics import plants

    def fmt(value):
        if value is None:
            return 'never'
        if isinstance(value, float):
            return f'{value:.6g}'
        if isinstance(value, list):
            return ', '.join(f'{x:.6g}' for x in value)
        return str(value)

    labels = [*GENERIC_LABELS, *CONTROL_LABELS]
    if summary.get('plant') in plants.names():
        labels[4:4] = plants.get(summary['plant']).summary_labels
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
    written = [
        _write_table(
            path,
            ['t']
            + [f'q_{n}' for n in rec.names]
            + [f'v_{n}' for n in rec.names]
            + [f'effort_{n}' for n in rec.names],
            [rec.t, rec.q, rec.v, rec.effort],
        )
    ]
    if rec.energy:
        labels = list(rec.energy)
        written.append(
            _write_table(
                stem.with_name(stem.name + '_energy.csv'),
                ['t'] + [f'{k} [J]' for k in labels],
                [rec.energy_t, *[rec.energy[k] for k in labels]],
            )
        )
    if rec.control.size:
        written.append(
            _write_table(
                stem.with_name(stem.name + '_control.csv'),
                ['t', *rec.control_names],
                [rec.control_t, rec.control],
            )
        )
    for suffix, series in rec.diagnostics.items():
        written.append(
            _write_table(
                stem.with_name(f'{stem.name}_{suffix}.csv'),
                ['t'] + [f'{n}' for n in series.names] + [f'{n}_rate' for n in series.names],
                [series.t, series.position, series.velocity],
            )
        )
    exports = _spec(rec).exports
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
        ax.set_ylabel('control force')
        ax.set_title(f'{title}: UK control forces')
        ax.legend(fontsize=7, ncol=4)
        fig.tight_layout()
        written.append(out_dir / 'control.png')
        fig.savefig(written[-1], dpi=110)
        plt.close(fig)
    plots = _spec(rec).plots
    if plots is not None:
        written += plots(rec, out_dir)
    return written


def animate(
    rec: Recording, path: str | os.PathLike, *, seconds: float = 6.0, fps: int = 20
) -> Path:
    """A GIF of the plant's outline over time (matplotlib + pillow; the registry's
    ``outline``: a displacement profile, a deformed shape), about `seconds` long."""
    import matplotlib

    matplotlib.use('Agg')
    from matplotlib.animation import FuncAnimation, PillowWriter
    import matplotlib.pyplot as plt

    path = Path(path)
    if path.suffix.lower() != '.gif':
        raise ValueError(f'`--animate` must name a .gif file; got {path}')
    if not path.parent.is_dir():
        raise ValueError(f'`--animate` {path}: the directory {path.parent} does not exist')
    outline = _spec(rec).outline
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
    (line,) = ax.plot([], [], '.-', lw=1.5)
    title = ax.set_title('')

    def draw(i):
        line.set_data(xs[i], ys[i])
        title.set_text(f'{rec.title}: t = {rec.t[i]:.4g} s')
        return line, title

    tmp = path.with_name(path.stem + '.part.gif')
    FuncAnimation(fig, draw, frames=frames, blit=False).save(tmp, writer=PillowWriter(fps=fps))
    plt.close(fig)
    tmp.replace(path)
    return path


def summary_json(summary: dict) -> str:
    return json.dumps(summary, indent=2, sort_keys=True)

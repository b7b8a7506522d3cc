"""The report's figures: each example's own plots (the plants' ``ucm analyze --plots``,
drawn in the worker) and overlays of several runs with the thesis's numbers marked where
the text gives them (the thesis prints no curve data, so its figures are not redrawn from
data: their readings are the markers).

A `Figure` is a PNG (bytes) with a file name and a caption naming the scenario and the
command; `figures` returns them in report order, drawn from the outcomes alone.
"""

from __future__ import annotations

from dataclasses import dataclass
import io

import numpy as np

from ucm_bringup.reproduce.runner import Outcome
from ucm_bringup.reproduce.table import EXAMPLES, ROWS, Example

_BY_NAME = {e.name: e for e in EXAMPLES}

#: thesis Figs. of the plants' own plots, by plot file (the caption names them)
THESIS_FIGURE = {
    ('lattice', 'energy.png'): 'thesis Fig. 3.12 (energy) / 3.14-3.23',
    ('lattice', 'control.png'): 'thesis Fig. 3.11 (control forces)',
    ('lattice', 'spacetime.png'): 'thesis Figs. 3.9-3.10 (the wave field in space and time)',
    ('gyros', 'phase.png'): 'thesis Figs. 4.7, 4.13, 4.19 (phase portraits)',
    ('gyros', 'sync_error.png'): 'thesis Figs. 4.8, 4.14, 4.20 (synchronisation errors)',
    ('beam', 'shapes.png'): 'thesis Figs. 5.3, 5.14-5.20 (deformed beam)',
    ('beam', 'tip.png'): 'thesis Sec. 5.8 (tip path)',
    ('beam', 'tip_yz.png'): 'thesis Figs. 6.9-6.14 (tip on the circle)',
    ('beam', 'constraint_error.png'): 'thesis Figs. 6.3-6.6 (constraint errors)',
}


@dataclass(frozen=True)
class Figure:
    name: str  # file name in the report's figures/ directory
    png: bytes
    caption: str
    group: str


def _pyplot():
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    return plt


def small_png(png: bytes) -> bytes:
    """`png` with a 256-colour palette (a plot has few colours; a third of the bytes)."""
    from PIL import Image

    with Image.open(io.BytesIO(png)) as image:
        buffer = io.BytesIO()
        image.convert('RGB').quantize(256).save(buffer, format='PNG', optimize=True)
    return buffer.getvalue()


def _png(fig) -> bytes:
    buffer = io.BytesIO()
    fig.tight_layout()
    fig.savefig(buffer, format='png', dpi=100, metadata={'Software': None})
    _pyplot().close(fig)
    return small_png(buffer.getvalue())


def _series(outcomes: dict[str, Outcome], name: str) -> dict:
    """The series of example `name` ({} when it did not run or failed)."""
    outcome = outcomes.get(name)
    return outcome.series if outcome is not None else {}


def _command(example: Example, quick: bool) -> str:
    return example.command(example.duration(quick))


def _reference(example: str, value: str):
    """The thesis's numeric reference of a row (None when the thesis has no number)."""
    for row in ROWS:
        numeric = isinstance(row.reference, float | int) and not row.combine
        if row.example == example and row.value == value and row.source == 'thesis' and numeric:
            return row.reference
    return None


def _lattice_energy(outcomes: dict[str, Outcome], quick: bool) -> Figure | None:
    names = [n for n in ('ex1_homogeneous', 'ex1_inhomogeneous') if n in outcomes]
    runs = [n for n in names if 'energy' in outcomes[n].series]
    if not runs:
        return None
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(runs), figsize=(5.5 * len(runs), 4), squeeze=False)
    for ax, name in zip(axes[0], runs, strict=True):
        t, h, target = (np.asarray(c) for c in outcomes[name].series['energy'])
        early = t <= 25.0
        ax.plot(t[early], h[early], label='ucm H(t)')
        ax.plot(t[early], target[early], 'k--', lw=0.8, label='H* = 150 J')
        onset = _reference(name, 'control_onset_s')
        if onset is not None:
            ax.axvline(onset, color='tab:red', ls=':', label=f'thesis: control from ≈ {onset:g} s')
        ax.set_xlabel('t [s]')
        ax.set_ylabel('H [J]')
        ax.set_title(_BY_NAME[name].title, fontsize=9)
        ax.legend(fontsize=8)
    commands = '; '.join(_command(_BY_NAME[n], quick) for n in runs)
    caption = (
        "Ex. 1 energy over 0-25 s, ucm (solid) with the thesis's onset reading "
        f'(Sec. 3.6.1.1, thesis Fig. 3.12). Scenarios {", ".join(runs)}: `{commands}`'
    )
    return Figure('lattice_ex1_energy.png', _png(fig), caption, 'lattice')


EX2 = (
    ('ex2a_m1', '(a) {m1}', None),
    ('ex2b_m75_m76', '(b) {m75, m76}', None),
    ('ex2c_m50_m51', '(c) {m50, m51}', 140.0),
    ('ex2d_every10th', '(d) every 10th', 80.0),
    ('ex2e_every5th', '(e) every 5th', 45.0),
)


def _lattice_ex2(outcomes: dict[str, Outcome], quick: bool) -> Figure | None:
    runs = [(n, label, ref) for n, label, ref in EX2 if 'energy' in _series(outcomes, n)]
    if not runs:
        return None
    plt = _pyplot()
    fig, (ax, err_ax) = plt.subplots(1, 2, figsize=(11, 4))
    for k, (name, label, ref) in enumerate(runs):
        t, h, target = (np.asarray(c) for c in outcomes[name].series['energy'])
        color = f'C{k}'
        ax.plot(t, h, color=color, lw=1.0, label=f'ucm {label}')
        error = np.abs(h - target) / target
        err_ax.semilogy(t, np.where(error > 0, error, np.nan), color=color, lw=0.8, label=label)
        if ref is not None:
            ax.axvline(ref, color=color, ls=':', lw=1.0)
    ax.axhline(150.0, color='k', ls='--', lw=0.8)
    ax.set_xlabel('t [s]')
    ax.set_ylabel('H [J]')
    ax.set_title("energy; dotted: thesis's times to H* (≈ 140, 80, 45 s)", fontsize=9)
    ax.legend(fontsize=7)
    err_ax.axhline(1e-3, color='k', ls=':', lw=0.8)
    err_ax.set_xlabel('t [s]')
    err_ax.set_ylabel('|H − H*| / H*')
    err_ax.set_title('relative energy error (0.1 % dotted)', fontsize=9)
    commands = '; '.join(_command(_BY_NAME[n], quick) for n, _, _ in runs)
    caption = (
        'Ex. 2, the five actuator sets on the seed-17711 random Toda lattice (α0 = 0.01), '
        'against thesis Fig. 3.13 (its times marked; a different random lattice, so the ratios '
        f'are what carry over). Commands: `{commands}`'
    )
    return Figure('lattice_ex2_actuators.png', _png(fig), caption, 'lattice')


def _lyapunov(outcomes: dict[str, Outcome], quick: bool) -> Figure | None:
    tables = [n for n in ('lyap_4_1', 'lyap_4_2', 'lyap_4_3') if n in outcomes]
    tables = [n for n in tables if not outcomes[n].error]
    if not tables:
        return None
    plt = _pyplot()
    fig, axes = plt.subplots(1, len(tables), figsize=(5 * len(tables), 4), squeeze=False)
    for ax, name in zip(axes[0], tables, strict=True):
        key = 'slaves (uncontrolled).exponents'
        ours = np.asarray(outcomes[name].numbers[key])
        thesis = [r.reference for r in ROWS if r.example == name and r.source == 'thesis'
                  and r.value.startswith(key)]  # fmt: skip
        index = np.arange(1, ours.size + 1)
        ax.bar(index - 0.2, ours, 0.4, label='ucm')
        if len(thesis) == ours.size:
            ax.bar(index + 0.2, thesis, 0.4, label='thesis (signs: spec §3.7)')
        ax.axhline(0.0, color='k', lw=0.6)
        ax.set_xlabel('exponent i')
        ax.set_ylabel('λ_i [1/s]')
        ax.set_title(f'{_BY_NAME[name].title} (slaves)', fontsize=9)
        ax.legend(fontsize=8)
    commands = '; '.join(_command(_BY_NAME[n], quick) for n in tables)
    caption = (f'Lyapunov spectra of the uncontrolled slave systems, ucm and the thesis '
               f'(Tables 4.1-4.3 sections), side by side. Commands: `{commands}`')  # fmt: skip
    return Figure('gyros_lyapunov.png', _png(fig), caption, 'gyros')


def _beam_locking(outcomes: dict[str, Outcome], quick: bool) -> Figure | None:
    names = ('beam_locking_full', 'beam_locking_partial', 'beam_locking_sri')
    runs = [n for n in names if 'tip' in _series(outcomes, n)]
    if not runs:
        return None
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 4))
    for name in runs:
        t, _, _, z = (np.asarray(c) for c in outcomes[name].series['tip'])
        ax.plot(t, z, lw=1.0, label=f'ucm: {_BY_NAME[name].title}')
    ax.plot(
        [0.115], [-0.04], 'kx', ms=9, mew=2, label='thesis Fig. 5.3: lowest −0.04 m at 0.115 s'
    )
    ax.set_xlabel('t [s]')
    ax.set_ylabel('tip z [m]')
    ax.legend(fontsize=8)
    commands = '; '.join(_command(_BY_NAME[n], quick) for n in runs)
    caption = (
        'Locking (thesis Sec. 5.8.1, Fig. 5.3): the tip height of the 5-element beam '
        f'with full integration (both clamps) and with SRI. Commands: `{commands}`'
    )
    return Figure('beam_locking.png', _png(fig), caption, 'beam')


def _beam_materials(outcomes: dict[str, Outcome], quick: bool) -> Figure | None:
    names = ('beam_neo_hookean', 'beam_mooney_rivlin', 'beam_yeoh')
    runs = [n for n in names if 'tip' in _series(outcomes, n)]
    if not runs:
        return None
    plt = _pyplot()
    fig, (path_ax, z_ax) = plt.subplots(1, 2, figsize=(11, 4))
    for name in runs:
        t, x, _, z = (np.asarray(c) for c in outcomes[name].series['tip'])
        path_ax.plot(x, z, lw=1.0, label=_BY_NAME[name].title)
        z_ax.plot(t, z, lw=1.0, label=_BY_NAME[name].title)
    path_ax.set_xlabel('tip x [m]')
    path_ax.set_ylabel('tip z [m]')
    path_ax.set_aspect('equal', adjustable='datalim')
    path_ax.set_title('tip paths (xz-plane)', fontsize=9)
    z_ax.axhline(-1 / 3, color='k', ls=':', lw=0.8, label='spec §15: about a third of a metre')
    z_ax.set_xlabel('t [s]')
    z_ax.set_ylabel('tip z [m]')
    z_ax.legend(fontsize=8)
    commands = '; '.join(_command(_BY_NAME[n], quick) for n in runs)
    caption = (f'The three materials (thesis Sec. 5.8.7, qualitative): tip paths and heights '
               f'of the 30-element SRI beam. Commands: `{commands}`')  # fmt: skip
    return Figure('beam_materials.png', _png(fig), caption, 'beam')


OVERLAYS = (_lattice_energy, _lattice_ex2, _lyapunov, _beam_locking, _beam_materials)


def plant_plots(outcomes: dict[str, Outcome], quick: bool) -> list[Figure]:
    """Each example's own plots, in table order, captioned with the scenario, the thesis
    figure they correspond to and the command."""
    out = []
    for name, outcome in outcomes.items():
        example = _BY_NAME[name]
        for plot in example.plots:
            png = outcome.plots.get(plot)
            if png is None:
                continue
            where = THESIS_FIGURE.get((example.group, plot), '')
            caption = (f'{example.title}: {plot[:-4].replace("_", " ")} (cf. {where}); scenario '
                       f'{example.scenario}: `{_command(example, quick)}`')  # fmt: skip
            out.append(Figure(f'{name}_{plot}', small_png(png), caption, example.group))
    return out


def figures(outcomes: dict[str, Outcome], quick: bool) -> list[Figure]:
    """The overlays, then the plants' plots."""
    overlays = [f for draw in OVERLAYS if (f := draw(outcomes, quick)) is not None]
    return overlays + plant_plots(outcomes, quick)

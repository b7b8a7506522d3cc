"""The report's figures: each example's own plots (the plants' ``ucm analyze --plots``,
drawn in the worker) and each plant's overlays of several runs with the thesis's numbers
marked where the text gives them (`ucm_dynamics.reproduction.Reproduction.overlays`; the
thesis prints no curve data, so its figures are not redrawn from data: their readings are
the markers).

A `Figure` is a PNG (bytes) with a file name, a caption naming the scenario and the command,
and its plant's group; `figures` returns them in report order, drawn from the outcomes alone.
"""

from __future__ import annotations

from dataclasses import dataclass
import io

from ucm_bringup.reproduce.runner import Outcome
from ucm_bringup.reproduce.table import EXAMPLES, REPRODUCTIONS
from ucm_dynamics.reproduction import pyplot

_BY_NAME = {e.name: e for e in EXAMPLES}


@dataclass(frozen=True)
class Figure:
    name: str  # file name in the report's figures/ directory
    png: bytes
    caption: str
    group: str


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
    pyplot().close(fig)
    return small_png(buffer.getvalue())


def overlays(outcomes: dict[str, Outcome], quick: bool) -> list[Figure]:
    """Each plant's overlays, in registry order, of the runs that ran."""
    out = []
    for group, part in REPRODUCTIONS.items():
        for draw in part.overlays:
            overlay = draw(outcomes, quick)
            if overlay is not None:
                out.append(Figure(overlay.name, _png(overlay.figure), overlay.caption, group))
    return out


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
            where = REPRODUCTIONS[example.group].plot_figures.get(plot, '')
            caption = (f'{example.title}: {plot[:-4].replace("_", " ")} (cf. {where}); scenario '
                       f'{example.scenario}: `{example.command_in(quick)}`')  # fmt: skip
            out.append(Figure(f'{name}_{plot}', small_png(png), caption, example.group))
    return out


def figures(outcomes: dict[str, Outcome], quick: bool) -> list[Figure]:
    """The overlays, then the plants' plots."""
    return overlays(outcomes, quick) + plant_plots(outcomes, quick)

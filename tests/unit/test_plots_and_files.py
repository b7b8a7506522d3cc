"""``ucm analyze``'s pictures and files say what they show (issue 27, #10): the lattice's
markers.png fills its canvas and shows the control force arrows, control.png has the unit
of F_C on its axis, the state CSV's headers carry units, and a constraint-error row that is
0 at every sample is named as such instead of a legend entry without a line."""

from __future__ import annotations

import matplotlib

matplotlib.use('Agg')
from matplotlib.backends.backend_agg import FigureCanvasAgg
import matplotlib.figure
import matplotlib.image
import numpy as np
import pytest

from ucm_bringup import analysis
from ucm_bringup.embedded import run_embedded
from ucm_dynamics import scenarios

#: the actuated lattice's control force arrows, as the markers colour them (opaque)
ARROW_RGB = np.array([1.0, 0.85, 0.1])


@pytest.fixture(scope='module')
def runs(tmp_path_factory) -> dict:
    """Short embedded runs: the lattice through its control onset (8.56 s), a beam under
    control, the gyroscopes."""
    out = {}
    for key, name, duration, period in (
        ('lattice', 'ex1_homogeneous', 9.5, None),
        ('beam', 'beam_ctrl_ex1_clamp_tip', 0.01, None),
        ('gyros', 'gyro_ex1_sine_chain', 0.5, None),
    ):
        path = tmp_path_factory.mktemp(key) / 'run.mcap'
        run_embedded(scenarios.load(name), path, duration=duration, control_period=period)
        out[key] = (path, analysis.load_recording(path))
    return out


@pytest.fixture
def saved(monkeypatch) -> dict:
    """File name -> the figure saved there (its axes read back after `make_plots`)."""
    figures = {}
    original = matplotlib.figure.Figure.savefig

    def savefig(fig, path, *args, **kwargs):
        figures[str(path).rsplit('/', 1)[-1]] = fig
        return original(fig, path, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, 'savefig', savefig)
    return figures


def test_the_lattice_markers_fill_the_canvas_and_show_the_arrows(runs, tmp_path):
    path, rec = runs['lattice']
    png = analysis.plot_marker_frame(
        analysis.load_marker_frame(path, rec), rec.title, tmp_path / 'markers.png'
    )
    image = matplotlib.image.imread(png)[..., :3]
    ink = (image < 0.97).any(axis=2).any(axis=0)
    drawn = np.flatnonzero(ink)
    assert (drawn[-1] - drawn[0]) / image.shape[1] > 0.7  # not half of the width
    arrows = (np.abs(image - ARROW_RGB).max(axis=2) < 0.08).sum()
    assert arrows > 300, arrows  # the arrows (and the legend's short line) in their colour


@pytest.mark.parametrize('plant', ['lattice', 'beam'])
def test_a_chain_seen_from_the_front_keeps_its_axis_labels_on_the_canvas(
    runs, tmp_path, saved, plant
):
    path, rec = runs[plant]
    analysis.plot_marker_frame(
        analysis.load_marker_frame(path, rec), rec.title, tmp_path / 'm.png'
    )
    fig = saved['m.png']
    FigureCanvasAgg(fig).draw()  # the saved figure was closed: lay it out again
    canvas, renderer = fig.bbox, fig.canvas.get_renderer()
    for ax in fig.axes:
        for label in (ax.xaxis.label, ax.zaxis.label):
            box = label.get_window_extent(renderer)
            assert label.get_text(), 'an axis without its label'
            assert canvas.x0 <= box.x0 and box.x1 <= canvas.x1, (label.get_text(), box, canvas)
        assert not ax.get_yticks().size  # the depth, seen edge-on, has no ticks to pile up


@pytest.mark.parametrize(('plant', 'unit'), [('lattice', '[N]'), ('gyros', '[rad/s²]')])
def test_control_png_has_the_unit_of_the_control(runs, tmp_path, saved, plant, unit):
    _, rec = runs[plant]
    analysis.make_plots(rec, tmp_path)
    (ax,) = saved['control.png'].axes
    assert ax.get_ylabel().endswith(unit), ax.get_ylabel()


def test_a_row_zero_at_every_sample_is_named_not_a_legend_entry(runs, tmp_path, saved):
    _, rec = runs['beam']
    error = rec.diagnostics['constraint_error']
    zero = [n for j, n in enumerate(error.names) if not np.any(error.position[:, j])]
    assert zero, 'the clamp keeps some rows at exactly 0 (the premise of this test)'
    analysis.make_plots(rec, tmp_path)
    (ax,) = saved['constraint_error.png'].axes
    legend = [text.get_text() for text in ax.get_legend().get_texts()]
    assert not set(zero) & set(legend), legend
    for line in ax.get_lines():
        assert np.isfinite(line.get_ydata()).any(), line.get_label()  # every line is seen
    notes = ' '.join(text.get_text() for text in ax.texts)
    assert 'exactly 0 at every sample' in notes and all(name in notes for name in zero), notes


@pytest.mark.parametrize(
    ('plant', 'expected'),
    [
        ('lattice', ['t [s]', 'q_m1 [m]', 'v_m1 [m/s]', 'effort_m1 [N]']),
        ('gyros', ['t [s]', 'q_master [rad]', 'v_master [rad/s]', 'effort_master [N m]']),
        ('beam', ['t [s]', 'q_node2.r.x [m]', 'q_node2.rx.x [1]', 'effort_node2.rx.x [N m]']),
    ],
)
def test_the_state_csv_headers_carry_units(runs, tmp_path, plant, expected):
    _, rec = runs[plant]
    written = analysis.write_csv(rec, tmp_path / 's.csv')
    header = written[0].read_text().splitlines()[0].split(',')
    assert all(name in header for name in expected), header[:8]
    assert all(name.endswith(']') for name in header), header
    if rec.control.size:
        control = (tmp_path / 's_control.csv').read_text().splitlines()[0].split(',')
        assert control[0] == 't [s]' and all(n.endswith(']') for n in control), control

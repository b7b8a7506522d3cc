"""`ucm analyze` output: units in the ``--json`` keys, and the 3-D still of a markers frame."""

import json

import numpy as np
import pytest
from visualization_msgs.msg import MarkerArray

from ucm_bringup import analysis
from ucm_dynamics import plants, scenarios
from ucm_msgs_py import markers

UNITS = ('_s', '_J', '_m', '_rad', '_Nm', '_N', '_rad_s2', '_si')


def test_every_renamed_key_names_its_unit():
    for key, renamed in analysis.JSON_KEYS.items():
        assert renamed.endswith(UNITS), (key, renamed)
    for name in plants.names():
        keys = plants.get(name).analysis.json_keys
        assert 'peak_control' in keys, name  # the control's unit is the plant's
        for key, renamed in keys.items():
            assert renamed.endswith(UNITS), (name, key, renamed)


def test_json_keys_carry_units_and_the_values_are_unchanged():
    summary = {'plant': 'lattice', 'H0': 36.27, 'time_to_1pct': 9.22, 'peak_control': 52.8,
               'control_onset': None, 'samples': 3}  # fmt: skip
    out = json.loads(analysis.summary_json(summary))
    assert out == {'plant': 'lattice', 'H0_J': 36.27, 't_reach_1pct_s': 9.22,
                   'peak_control_N': 52.8, 'control_onset_s': None, 'samples': 3}  # fmt: skip
    assert 'peak_control_rad_s2' in analysis.json_summary({'plant': 'gyros', 'peak_control': 1})


@pytest.mark.parametrize('name', ['beam_8_verlet', 'ex1_homogeneous', 'gyro_ex1_sine_chain'])
def test_a_markers_frame_is_drawn_to_a_png(tmp_path, name):
    sc = scenarios.load(name)
    u = np.ones(sc.q0.size)
    array = markers.marker_array(sc.spec.outputs.markers(sc, 0.0, sc.q0, sc.v0, u), 0)
    path = analysis.plot_marker_frame((0.0, array), name, tmp_path / 'markers.png')
    assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and path.stat().st_size > 10_000


def test_an_empty_frame_is_refused(tmp_path):
    with pytest.raises(ValueError, match='nothing to draw'):
        analysis.plot_marker_frame((0.0, MarkerArray()), 'x', tmp_path / 'm.png')

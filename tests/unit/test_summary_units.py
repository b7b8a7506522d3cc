"""The summary says what it measures (issue 27, #4): the control's unit is the plant's
(`Analysis.json_keys`: the gyroscopes' control is a generalised acceleration, rad/s², the
lattice's a force, N), and a controlled beam's summary carries no free-fall checks."""

from __future__ import annotations

import pytest

from ucm_bringup.analysis import format_summary, load_recording, summarize
from ucm_bringup.embedded import run_embedded
from ucm_dynamics import scenarios

#: (scenario, duration [s], control period [s]): short embedded runs
RUNS = {
    'gyro': ('gyro_ex1_sine_chain', 0.5, None),
    'lattice': ('ex1_homogeneous', 0.5, None),
    'beam_control': ('beam_ctrl_ex1_clamp_tip', 0.003, 0.001),
    'beam_free': ('beam_5_locking', 0.003, None),
}


@pytest.fixture(scope='module')
def summaries(tmp_path_factory) -> dict[str, str]:
    out = {}
    for key, (name, duration, period) in RUNS.items():
        path = tmp_path_factory.mktemp(key) / 'run.mcap'
        run_embedded(scenarios.load(name), path, duration=duration, control_period=period)
        out[key] = format_summary(summarize(load_recording(path)))
    return out


def test_the_gyro_control_reads_in_rad_per_s2(summaries):
    text = summaries['gyro']
    assert 'peak |F_C| [rad/s²]' in text and 'max|F_C| > 1 rad/s² [s]' in text, text
    assert '[N]' not in text and '1 N ' not in text


def test_the_lattice_control_reads_in_newtons(summaries):
    text = summaries['lattice']
    assert 'peak |F_C| [N]' in text and 'max|F_C| > 1 N [s]' in text, text


def test_a_controlled_beam_has_no_free_fall_checks(summaries):
    controlled, free = summaries['beam_control'], summaries['beam_free']
    for label in ('(symmetry)', 'E - E0', 'V_grav'):
        assert label not in controlled, controlled
        assert label in free, free
    assert 'peak |F_C| [SI]' in controlled

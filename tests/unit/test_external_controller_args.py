"""``--controller external``: the graph it describes (a foreign controller counted in the
barrier, never started) and the bad input it refuses before anything starts."""

from __future__ import annotations

from pathlib import Path
import subprocess
import sys

import pytest

from ucm_bringup.launch import RunConfig, graph_nodes, graph_parameters, run_graph
from ucm_dynamics import scenarios

SET = {'lattice.n': 11, 'initial.q': {6: 3.0}, 'control.law': 'none', 'control.actuators': [6]}


def test_the_foreign_controller_is_in_the_barrier_but_has_no_parameters():
    sc = scenarios.load('ex1_homogeneous', SET)
    nodes = graph_nodes(sc, record=True, controller='external')
    external = [n for n in nodes if n.external]
    assert [n.name for n in external] == ['external_controller']
    assert external[0].publishes[0] == '/lattice/control'
    params = graph_parameters(sc, nodes, RunConfig(), duration=1.0, control_period=0.01,
                              out=Path('x.mcap'))  # fmt: skip
    assert 'external_controller' not in params
    assert params['sim_clock']['followers'] == ['external_controller=lattice/control']
    assert params['ucm_recorder']['durable_topics'] == ['lattice/control']
    assert params['lattice']['controlled'] is True
    # the plant's first state waits for the foreign reader too (and the recorder's)
    assert params['lattice']['wait_matched'][0] == 'lattice/state=2'
    # ucm's own run: no durable topic, its controller has parameters
    own = graph_nodes(sc, record=True)
    assert not any(n.external for n in own)


@pytest.mark.parametrize(
    ('fields', 'needle'),
    [
        ({'mode': 'realtime'}, '`controller` external needs mode lockstep'),
        ({'single_process': True}, '`single_process` must be off'),
        ({'controller': 'mine'}, "`controller` must be one of ('ucm', 'external')"),
    ],
)
def test_run_graph_refuses_in_one_line_before_anything_starts(tmp_path, fields, needle):
    sc = scenarios.load('ex1_homogeneous', SET)
    fields = {'controller': 'external', **fields}
    with pytest.raises(ValueError) as error:
        run_graph(sc, out=tmp_path / 'r.mcap', duration=0.1, control_period=0.01, **fields)
    assert needle in str(error.value) and '\n' not in str(error.value)
    assert not list(tmp_path.iterdir())


def test_the_cli_refuses_an_external_controller_with_an_embedded_run(tmp_path):
    out = tmp_path / 'e.mcap'
    proc = subprocess.run(
        [sys.executable, '-m', 'ucm_bringup.cli', 'run', 'ex1_homogeneous', '--mode',
         'embedded', '--controller', 'external', '--out', str(out)],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and '`--controller` applies to --mode lockstep only' in lines[0]
    assert not out.exists()

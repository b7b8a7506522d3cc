"""The ``ucm_graph`` fixture of `ucm_bringup.testing` (docs/testing.md): a paused graph
stepped tick by tick whose states are the recording's, and a teardown that leaves no process
behind even when the test fails."""

from __future__ import annotations

import subprocess
import sys

from graph_helpers import PERIOD, REPO, SMALL_SET, recorded_states
import numpy as np
import pytest

from ucm_bringup.testing import alive

pytestmark = pytest.mark.ros


def test_step_and_state_are_the_runs_ticks(ucm_graph):
    graph = ucm_graph('ex1_homogeneous', set=SMALL_SET, duration=10.0, control_period=PERIOD)
    assert graph.topics['state'] == '/lattice/state' and graph.namespace == ''
    first = graph.step(3)
    assert first.stamp_ns == 3 * round(PERIOD * 1e9) and first.names[0] == 'm1'
    assert graph.state().stamp_ns == first.stamp_ns  # paused: nothing after the steps
    later = graph.step(2)
    assert later.stamp_ns == 5 * round(PERIOD * 1e9)
    assert graph.stop() == 130
    rec = recorded_states(graph.recording)
    assert np.array_equal(rec['stamp'], np.arange(6) * round(PERIOD * 1e9))
    seen = {s.stamp_ns: s for s in graph.states()}
    for k, stamp in enumerate(rec['stamp']):
        assert np.array_equal(seen[stamp].q, rec['q'][k]), stamp
        assert np.array_equal(seen[stamp].v, rec['v'][k]), stamp


_FAILING = """
from pathlib import Path


def test_fails_with_a_graph_up(ucm_graph):
    graph = ucm_graph('ex1_homogeneous', set={set!r}, duration=10.0, control_period={period!r})
    graph.step(2)
    graph.popen(['sleep', '600'])  # a node of the test's own
    Path('pids.txt').write_text(' '.join(map(str, graph.pids())))
    assert False, 'the test fails with the graph running'
"""


def test_a_failing_test_leaves_no_process_behind(tmp_path):
    (tmp_path / 'test_inner.py').write_text(_FAILING.format(set=SMALL_SET, period=PERIOD))
    proc = subprocess.run(
        [sys.executable, '-m', 'pytest', '-q', '-p', 'ucm_bringup.testing',
         '-p', 'no:cacheprovider', 'test_inner.py'],
        cwd=tmp_path, capture_output=True, text=True, timeout=900,
    )  # fmt: skip
    assert proc.returncode == 1, proc.stdout[-3000:]
    assert 'the test fails with the graph running' in proc.stdout
    pids = [int(p) for p in (tmp_path / 'pids.txt').read_text().split()]
    assert len(pids) >= 6, pids  # launcher, recorder, plant, controller, clock, sleep
    assert not [pid for pid in pids if alive(pid)]


def test_the_example_of_docs_testing_passes(tmp_path):
    """docs/testing.md's complete example, run as it is written (from a checkout)."""
    text = (REPO / 'docs' / 'testing.md').read_text()
    code = text.split('```python\n# test_my_controller.py\n', 1)[1].split('```', 1)[0]
    (tmp_path / 'test_my_controller.py').write_text(code)
    (tmp_path / 'examples').symlink_to(REPO / 'examples')
    proc = subprocess.run(
        [sys.executable, '-m', 'pytest', '-q', '-p', 'ucm_bringup.testing',
         '-p', 'no:cacheprovider', 'test_my_controller.py'],
        cwd=tmp_path, capture_output=True, text=True, timeout=900,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stdout[-3000:]
    assert '2 passed' in proc.stdout

"""Across machines, for real: two network namespaces joined by a veth pair stand for two hosts.

Host ``ucm-a`` (10.200.0.1) runs the sim clock and the plant, host ``ucm-b`` (10.200.0.2)
the controller and the recorder, every node started by hand from the `ucm show
--ros-params` files with ``--discovery subnet`` semantics (`ucm_bringup.launch.node_env`):
the lockstep recording equals the embedded sample-and-hold run bit for bit, and the
traffic went over the veth pair. The addresses exist only inside the two namespaces;
nothing leaves the machine. Skipped unless ``ip netns add`` works (root).
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
import re
import shutil
import subprocess

from graph_helpers import PERIOD, PYTHON, small_scenario, stop_nodes
import pytest
from test_citizen import assert_same_run, embedded_states, states_of

from ucm_bringup.launch import node_env, write_node_params
from ucm_msgs_py import topics

pytestmark = pytest.mark.ros

HOSTS = {'ucm-a': ('ucm-va', '10.200.0.1/24'), 'ucm-b': ('ucm-vb', '10.200.0.2/24')}
DURATION = 2.0


def _ip(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    return subprocess.run(['ip', *args], capture_output=True, text=True, check=check)


def _delete_hosts() -> None:
    for name in HOSTS:  # deleting a namespace deletes its end of the veth pair, and the pair
        _ip('netns', 'delete', name, check=False)


@contextlib.contextmanager
def two_hosts():
    """Namespaces ucm-a and ucm-b joined by a veth pair; always removed again."""
    if os.geteuid() != 0 or shutil.which('ip') is None:
        pytest.skip('network namespaces need root and iproute2')
    _delete_hosts()  # a leftover of a killed earlier run
    try:
        for name in HOSTS:
            if _ip('netns', 'add', name, check=False).returncode != 0:
                pytest.skip('`ip netns add` is not available here')
        (a, (va, addr_a)), (b, (vb, addr_b)) = HOSTS.items()
        _ip('link', 'add', va, 'type', 'veth', 'peer', 'name', vb)
        for ns, dev, addr in ((a, va, addr_a), (b, vb, addr_b)):
            _ip('link', 'set', dev, 'netns', ns)
            _ip('-n', ns, 'addr', 'add', addr, 'dev', dev)
            _ip('-n', ns, 'link', 'set', 'lo', 'up')
            _ip('-n', ns, 'link', 'set', dev, 'up')
            # DDS discovery is multicast (239.255.0.1): route it out of the veth
            _ip('-n', ns, 'route', 'add', '224.0.0.0/4', 'dev', dev)
        yield
    finally:
        _delete_hosts()


def _veth_bytes(ns: str, dev: str) -> int:
    out = _ip('-n', ns, '-s', 'link', 'show', dev).stdout.split('\n')
    rx = out[out.index(next(line for line in out if 'RX:' in line)) + 1].split()
    return int(rx[0])


def run_by_hand(tmp: Path, hosts: dict[str, str] | None, discovery: str) -> tuple[str, Path]:
    """Start recorder, plant, controller and clock from their params files; `hosts`: node
    module -> network namespace (None: all on this host). Returns the clock's output."""
    scenario = small_scenario(**{'run.duration': DURATION, 'run.control_period': PERIOD})
    tmp.mkdir(parents=True, exist_ok=True)
    files = write_node_params(scenario, tmp / 'params')
    env = node_env(None, discovery)
    procs = []
    try:
        for node, path in files:
            prefix = ['ip', 'netns', 'exec', hosts[node.module]] if hosts else []
            cmd = [*prefix, PYTHON, '-m', node.module, '--ros-args', '--params-file', str(path)]
            procs.append(subprocess.Popen(cmd, cwd=tmp, env=env, stdout=subprocess.PIPE,
                                          stderr=subprocess.STDOUT, text=True))  # fmt: skip
        out, _ = procs[-1].communicate(timeout=180)  # the clock ends the run
        assert procs[-1].returncode == 0, out
    finally:
        stop_nodes(procs)
    return out, tmp / 'run.mcap'


def _ticks_per_s(clock_output: str) -> float:
    return float(re.search(r'ucm_clock done .*ticks_per_s=([0-9.]+)', clock_output).group(1))


def test_plant_and_controller_on_two_hosts_equal_the_embedded_run(tmp_path):
    """Clock + plant on host ucm-a, controller + recorder on host ucm-b (subnet discovery):
    the recording equals the embedded sample-and-hold run bit for bit; the state and
    control crossed the veth pair; ticks/s against the same nodes on one host is printed."""
    where = {'ucm_plants.sim_clock': 'ucm-a', 'ucm_plants.lattice': 'ucm-a',
             'ucm_controllers.energy': 'ucm-b', 'ucm_bringup.record': 'ucm-b'}  # fmt: skip
    with two_hosts():
        before = _veth_bytes('ucm-b', 'ucm-vb')
        out, recording = run_by_hand(tmp_path / 'two', where, 'subnet')
        crossed = _veth_bytes('ucm-b', 'ucm-vb') - before
    scenario = small_scenario()
    expected = embedded_states(scenario, tmp_path, 'emb', duration=DURATION)
    got = states_of(recording, topics.state_topic('lattice'))
    assert got[0].size == round(DURATION / PERIOD) + 1
    assert_same_run(got, expected)
    # every state (>= 3 x 11 float64 + names) went from ucm-a to the controller on ucm-b
    assert crossed > got[0].size * 3 * 11 * 8, crossed
    local_out, local = run_by_hand(tmp_path / 'one', None, 'localhost')
    assert_same_run(states_of(local, topics.state_topic('lattice')), expected)
    two, one = _ticks_per_s(out), _ticks_per_s(local_out)
    print(f'\nticks/s: two hosts (veth, subnet) {two:.0f}, one host (localhost) {one:.0f}, '
          f'ratio {two / one:.2f}; {crossed} bytes into ucm-b')  # fmt: skip

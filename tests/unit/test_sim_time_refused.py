"""The sim clock is the time source: ``use_sim_time:=true`` on it is refused in one line
(it would wait for a /clock that only it publishes, and the run would never start)."""

from __future__ import annotations

import subprocess
import sys

import pytest
from rclpy.parameter import Parameter

from ucm_plants.sim_clock import SIM_TIME_REFUSED


def test_sim_clock_alone_refuses_use_sim_time():
    proc = subprocess.run(
        [
            sys.executable,
            '-m',
            'ucm_plants.sim_clock',
            '--ros-args',
            '-p',
            'use_sim_time:=true',
            '-p',
            'mode:=lockstep',
            '-p',
            'duration:=1.0',
            '-p',
            'participants:=["lattice=lattice/state"]',
        ],
        capture_output=True,
        text=True,
        timeout=120,  # rclpy start-up only; the refusal comes before any spinning
    )
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert lines == [f'sim_clock: {SIM_TIME_REFUSED}'], proc.stderr
    assert 'Traceback' not in proc.stderr


def test_sim_clock_refuses_use_sim_time_while_running(sim_clocks):
    clock = sim_clocks(mode='lockstep', period=0.01, duration=1.0,
                       participants=['lattice=lattice/state'])  # fmt: skip
    (result,) = clock.set_parameters([Parameter('use_sim_time', value=True)])
    assert not result.successful
    assert result.reason == SIM_TIME_REFUSED
    (result,) = clock.set_parameters([Parameter('use_sim_time', value=False)])
    assert result.successful


def test_sim_clock_built_with_use_sim_time_is_refused(sim_clocks):
    with pytest.raises(ValueError, match='`use_sim_time` must be false'):
        sim_clocks(mode='lockstep', period=0.01, duration=1.0,
                   participants=['lattice=lattice/state'], use_sim_time=True)  # fmt: skip

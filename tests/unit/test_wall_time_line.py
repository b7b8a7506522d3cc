"""The graph run's wall-time line says what each figure covers: its parts add up to the wall
time, and the rate is the loop's ticks over the loop's time."""

from __future__ import annotations

import re

from ucm_bringup.cli import wall_time_line
from ucm_bringup.launch import RunSummary


def test_the_parts_add_up_and_the_rate_is_the_loop_s():
    result = RunSummary(
        exit_code=0, mode='lockstep', out=None, ticks=2500, wall_s=4.8, ticks_per_s=1390.0,
        first_tick_s=1.2, start_s=0.1,
    )  # fmt: skip
    line = wall_time_line(result)
    found = dict(re.findall(r'(start-up|loop|finalising) ([0-9.]+) s', line))
    start, loop, rest = (float(found[k]) for k in ('start-up', 'loop', 'finalising'))
    assert abs(start + loop + rest - 4.8) < 0.15  # rounding of three one-decimal figures
    assert abs(2500 / loop - 1390) / 1390 < 0.05
    assert line.startswith(
        '[ucm] 2500 ticks in 4.8 s wall: start-up 1.3 s, loop 1.8 s (1390 ticks/s)'
    )

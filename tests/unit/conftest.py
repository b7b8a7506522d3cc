"""Fixtures shared by the unit tests."""

from __future__ import annotations

import os

import pytest


@pytest.fixture
def sim_clocks():
    """``make(**parameters) -> SimClock``: sim-clock nodes in an rclpy context of their own
    (this test run's ``ROS_DOMAIN_ID``), destroyed after the test. Their callbacks are fed
    by hand (`tests/unit/test_clock_inference.py`, `test_clock_grants.py`)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.parameter import Parameter

    from ucm_plants.sim_clock import SimClock

    context = Context()
    rclpy.init(context=context, domain_id=int(os.environ['ROS_DOMAIN_ID']))
    nodes = []

    def make(**parameters) -> SimClock:
        overrides = [Parameter(k, value=v) for k, v in parameters.items()]
        node = SimClock(context=context, parameter_overrides=overrides)
        nodes.append(node)
        return node

    yield make
    for node in nodes:
        node.destroy_node()
    rclpy.shutdown(context=context)

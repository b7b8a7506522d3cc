"""The one place that chooses the rclpy executor for every ucm node.

Measured on this machine (``scripts/bench ros``, see ``docs/ros_graph.md``): a cross-process
JointState ping-pong takes roughly 3x less time per round trip through
``rclpy.experimental.EventsExecutor`` than through ``SingleThreadedExecutor``. Its ``spin()``
delivers nothing from another process in this rclpy (7.1.6); every node spins it in slices
(`spin_slice`: ``spin_until_future_complete`` on a future that only a stop completes), in
which it runs every ready callback without returning to Python; one ``spin_once`` per
message costs an extra ~0.1 ms of executor time per delivery. The EventsExecutor is the default;
``UCM_EXECUTOR=single`` selects the SingleThreadedExecutor (for comparison, or if a
future rclpy breaks the experimental one).
"""

from __future__ import annotations

import os

import rclpy
from rclpy.executors import Executor, SingleThreadedExecutor
from rclpy.task import Future

EXECUTOR_KINDS = ('events', 'single')
DEFAULT_EXECUTOR = 'events'


def executor_kind() -> str:
    """The executor kind in force: ``UCM_EXECUTOR`` if set, else the default ('events')."""
    kind = os.environ.get('UCM_EXECUTOR', DEFAULT_EXECUTOR)
    if kind not in EXECUTOR_KINDS:
        raise ValueError(f'`UCM_EXECUTOR` must be one of {EXECUTOR_KINDS}, got {kind!r}')
    return kind


def make_executor(kind: str | None = None, context: rclpy.Context | None = None) -> Executor:
    """Return a new executor of ``kind`` ('events' | 'single'; None = :func:`executor_kind`).

    Every ucm process (nodes, launcher in single-process mode, benchmarks) gets its executor
    here, so that the choice can change in one place.
    """
    kind = executor_kind() if kind is None else kind
    if kind == 'events':
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    if kind == 'single':
        return SingleThreadedExecutor(context=context)
    raise ValueError(f'`kind` must be one of {EXECUTOR_KINDS}, got {kind!r}')


def spin_slice(executor: Executor, seconds: float, until: Future | None = None) -> None:
    """Run `executor`'s callbacks for up to `seconds` [s] in one call, or until `until`
    (a future a callback completes, e.g. when a run has finished) is done."""
    executor.spin_until_future_complete(Future() if until is None else until, seconds)

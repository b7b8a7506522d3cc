"""Hold a node's first messages until every reader is matched (docs/ros_graph.md, "Start").

DDS matching trails graph discovery: a publisher that sends before its readers are matched
loses those messages for them (the recorder would miss tick 0, a lockstep barrier would
stall). `MatchGate` polls the matched-subscription counts of a node's publishers on a wall
timer (the node's own clock is sim time, which stands still before tick 0) and runs the
held action once each listed topic has its count; it warns every 2 s while it waits.
"""

from __future__ import annotations

from collections.abc import Callable

from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.node import Node

POLL_PERIOD = 0.02  # [s]
WARN_EVERY = 100  # polls (2 s)


class MatchGate:
    """Runs actions once ``publisher.get_subscription_count() >= required[topic]``.

    Parameters
    ----------
    node : Node
    publishers : list
        The node's publishers; those whose topic is in `required` are checked.
    required : dict topic -> count
        The ``wait_matched`` parameter (`ucm_nodes.params.declare_wait_matched`).
    """

    def __init__(self, node: Node, publishers: list, required: dict[str, int]) -> None:
        self.node = node
        # topic_name is the resolved name; the required names may be relative to the node
        self.publishers = {p.topic_name: p for p in publishers}
        resolved = {node.resolve_topic_name(t): c for t, c in required.items()}
        self.required = {t: c for t, c in resolved.items() if t in self.publishers}
        self.held: list[Callable[[], None]] = []
        self.timer = None
        self.polls = 0
        self.opened = not self.required

    def matched(self) -> bool:
        return all(
            self.publishers[t].get_subscription_count() >= c for t, c in self.required.items()
        )

    def run(self, action: Callable[[], None]) -> None:
        """Run `action` now if the gate is open, else when it opens (in order)."""
        if self.opened or (not self.held and self.matched()):
            self.opened = True
            action()
            return
        self.held.append(action)
        if self.timer is None:
            steady = Clock(clock_type=ClockType.STEADY_TIME)
            self.timer = self.node.create_timer(POLL_PERIOD, self._poll, clock=steady)

    @property
    def waiting(self) -> bool:
        return bool(self.held)

    def _poll(self) -> None:
        self.polls += 1
        if not self.matched():
            if self.polls % WARN_EVERY == 0:
                counts = {t: p.get_subscription_count() for t, p in self.publishers.items()}
                self.node.get_logger().warning(
                    f'waiting for readers: matched {counts}, required {self.required}'
                )
            return
        self.node.destroy_timer(self.timer)
        self.timer = None
        self.opened = True
        held, self.held = self.held, []
        for action in held:
            action()

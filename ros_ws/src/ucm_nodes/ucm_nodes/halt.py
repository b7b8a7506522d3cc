"""Stop a ucm node from inside: a failed callback or a signal ends its spin, never a stack.

rclpy's EventsExecutor logs an exception that leaves a callback (``[FATAL] ... Exception in
'subscriptions' callback: ...`` and ``Error occurred at:`` with the stack) before re-raising
it; a Ctrl-C that lands while a callback runs (a long tick can integrate for a second or more)
is such an exception too. A `HaltingNode` guards its subscription and timer callbacks with
its `Halt`: an exception is kept (`Halt.error`) and a SIGINT/SIGTERM (`Halt.on_signal`,
installed by `ucm_nodes.main.run_node`) aborts the callback it lands in; either completes
`Halt.future`, which ends the spin, and from then on no callback runs (nothing more is
applied). `run_node` then prints the error as one line or returns the interrupt code.
"""

from __future__ import annotations

from collections.abc import Callable
import functools
import signal
from typing import Any

from rclpy.node import Node
from rclpy.task import Future


class Halt:
    """Why a node stopped: `error` (a callback raised) or `signal` (its name); `future`
    completes on the first of them."""

    def __init__(self) -> None:
        self.future = Future()
        self.error: Exception | None = None
        self.signal: str | None = None
        self._in_callback = False

    @property
    def halted(self) -> bool:
        return self.future.done()

    def _complete(self) -> None:
        if not self.future.done():
            self.future.set_result(True)

    def on_signal(self, signum: int, frame: Any) -> None:
        """A SIGINT/SIGTERM handler: halt, and abort the guarded callback running now."""
        self.signal = self.signal or signal.Signals(signum).name
        self._complete()
        if self._in_callback:
            raise KeyboardInterrupt  # caught by `guard`: it never reaches the executor

    def guard(self, callback: Callable) -> Callable:
        """`callback` that never raises into the executor and does nothing once halted."""

        @functools.wraps(callback)
        def guarded(*args):
            if self.future.done():
                return None
            try:
                self._in_callback = True
                return callback(*args)
            except KeyboardInterrupt:  # `on_signal`, or Python's own SIGINT handler
                self.signal = self.signal or 'SIGINT'
                self._complete()
            except Exception as exc:
                self.error = exc
                self._complete()
            finally:
                self._in_callback = False
            return None

        return guarded


class HaltingNode(Node):
    """A `Node` whose subscription and timer callbacks are guarded by its `halt`."""

    def __init__(self, *args, **kwargs) -> None:
        self.halt = Halt()  # before Node.__init__, which may create timers
        super().__init__(*args, **kwargs)

    def create_subscription(self, msg_type, topic: str, callback: Callable, *args, **kwargs):
        return super().create_subscription(
            msg_type, topic, self.halt.guard(callback), *args, **kwargs
        )

    def create_timer(self, timer_period_sec: float, callback: Callable, *args, **kwargs):
        return super().create_timer(timer_period_sec, self.halt.guard(callback), *args, **kwargs)

"""Follow a run from the test process by what it does, never by how fast it goes.

`StreamLines` drains a child's stderr (or stdout) in a thread (a long run never blocks on a
full pipe) and lets a test wait for an event line (the domain chosen, the run id, a verdict).
`ClockWatch` follows a run's ``/clock`` over a real rclpy subscription on the run's domain
and holds the run at a tick with the clock's own services (`pause_at`, ``~/resume``), so a
test acts at a known tick whatever the host's speed: progress lines are never read.
"""

from __future__ import annotations

import os
import re
import subprocess
import threading
import time


class StreamLines:
    """Every line a child writes on `stream` (a progress line's ``\\r`` parts split), kept."""

    def __init__(self, stream) -> None:
        self.lines: list[str] = []
        self._cond = threading.Condition()
        self._closed = False
        self._thread = threading.Thread(target=self._drain, args=(stream,), daemon=True)
        self._thread.start()

    def _drain(self, stream) -> None:
        for line in iter(stream.readline, ''):
            with self._cond:
                self.lines.extend(line.rstrip('\n').split('\r'))
                self._cond.notify_all()
        with self._cond:
            self._closed = True
            self._cond.notify_all()

    def wait_for(self, pattern: str, limit: float, start: int = 0) -> tuple[re.Match, int]:
        """The first line from index `start` on matching the regex `pattern`, and the index
        after it; AssertionError when the stream ends or `limit` [s] passes first."""
        deadline = time.monotonic() + limit
        with self._cond:
            while True:
                for k in range(start, len(self.lines)):
                    found = re.search(pattern, self.lines[k])
                    if found:
                        return found, k + 1
                start = len(self.lines)
                left = deadline - time.monotonic()
                if self._closed or left <= 0:
                    why = 'the stream ended' if self._closed else f'within {limit} s'
                    raise AssertionError(
                        f'no line matching {pattern!r} ({why}); last: {self.lines[-6:]}'
                    )
                self._cond.wait(min(left, 1.0))

    def text(self, limit: float = 60.0) -> str:
        """Everything written, once the stream has ended (within `limit` [s])."""
        self._thread.join(limit)
        with self._cond:
            return '\n'.join(self.lines)


def lines_of(proc: subprocess.Popen, stream: str = 'stderr') -> StreamLines:
    """The `StreamLines` of `proc`'s `stream` (``stderr`` or ``stdout``; drained from the
    first call on, one per stream)."""
    attr = f'ucm_{stream}'
    drained = getattr(proc, attr, None)
    if drained is None:
        drained = StreamLines(getattr(proc, stream))
        setattr(proc, attr, drained)
    return drained


class ClockWatch:
    """A real ``/clock`` subscriber (and a client of the sim clock's services) on `domain`.

    Use as a context manager. `tick` is the last tick seen (``/clock`` stamp / `period`),
    -1 before the first.
    """

    def __init__(
        self,
        period: float,
        domain: int | None = None,
        namespace: str = '',
        proc: subprocess.Popen | None = None,
    ) -> None:
        self.proc = proc  # the run's process, if known: its exit ends a wait, with its last lines
        self.period_ns = round(period * 1e9)
        self.domain = int(os.environ['ROS_DOMAIN_ID']) if domain is None else domain
        ns = '/' + namespace.strip('/') if namespace.strip('/') else ''
        self.clock_node = f'{ns}/sim_clock'
        self.tick = -1
        self._cond = threading.Condition()

    def __enter__(self) -> ClockWatch:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rosgraph_msgs.msg import Clock

        from ucm_msgs_py import qos

        self._rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(
            context=self.context,
            domain_id=self.domain,
            signal_handler_options=rclpy.signals.SignalHandlerOptions.NO,
        )
        self.node = rclpy.create_node('ucm_test_clock_watch', context=self.context)
        self.node.create_subscription(Clock, '/clock', self._on_clock, qos.CLOCK.profile())
        self._caller = rclpy.create_node('ucm_test_clock_caller', context=self.context)
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(self.node)
        self._executor.add_node(self._caller)
        self._spinner = threading.Thread(target=self._spin, daemon=True)
        self._spinner.start()
        return self

    def _spin(self) -> None:
        try:
            while self.context.ok():
                self._executor.spin_once(timeout_sec=0.1)
        except Exception:  # the context shut down under the spin: the watch is over
            pass

    def _on_clock(self, msg) -> None:
        ns = msg.clock.sec * 1_000_000_000 + msg.clock.nanosec
        with self._cond:
            self.tick = max(self.tick, ns // self.period_ns)
            self._cond.notify_all()

    def __exit__(self, *exc) -> None:
        self._rclpy.try_shutdown(context=self.context)
        self._spinner.join(5.0)

    def wait_for_tick(self, tick: int, proc: subprocess.Popen | None = None, limit=300.0) -> int:
        """Wait until ``/clock`` reached `tick`; the tick seen. AssertionError if `proc`
        exits first, or after `limit` [s] (a safety net, not a speed)."""
        deadline = time.monotonic() + limit
        with self._cond:
            while self.tick < tick:
                if proc is not None and proc.poll() is not None:
                    raise AssertionError(
                        f'the run exited ({proc.returncode}) at tick {self.tick}, before {tick}'
                    )
                left = deadline - time.monotonic()
                assert left > 0, f'/clock at tick {self.tick}, not {tick}, after {limit} s'
                self._cond.wait(min(left, 0.5))
            return self.tick

    def _call(self, srv_type, name: str, request, limit: float = 300.0):
        client = self._caller.create_client(srv_type, f'{self.clock_node}/{name}')
        try:
            assert client.wait_for_service(timeout_sec=limit), f'{self.clock_node}/{name}'
            deadline = time.monotonic() + limit
            while True:
                # the calls are idempotent: one is sent again when its answer has not come
                # within 2 s (a server can answer before it has matched the client's reply
                # reader, and that answer is lost)
                answered = threading.Event()
                future = client.call_async(request)  # answered on the spin thread
                future.add_done_callback(lambda _, done=answered: done.set())
                if answered.wait(2.0):
                    return future.result()
                client.remove_pending_request(future)
                self._check_run(f'{self.clock_node}/{name}: no answer')
                assert time.monotonic() < deadline, f'{self.clock_node}/{name}: no answer'

        finally:
            self._caller.destroy_client(client)

    def _check_run(self, what: str) -> None:
        """AssertionError naming `what` and the run's last lines if its process exited."""
        if self.proc is not None and self.proc.poll() is not None:
            raise AssertionError(
                f'{what}: the run exited ({self.proc.returncode}); '
                f'last: {lines_of(self.proc).lines[-6:]}'
            )

    def pause_at(self, tick: int) -> None:
        """Set the clock's run-until (`pause_at`) to `tick`: it pauses once there (at once
        if it is past it already)."""
        from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
        from rcl_interfaces.srv import SetParameters

        value = ParameterValue(
            type=ParameterType.PARAMETER_DOUBLE, double_value=tick * self.period_ns / 1e9
        )
        request = SetParameters.Request(parameters=[Parameter(name='pause_at', value=value)])
        result = self._call(SetParameters, 'set_parameters', request)
        assert result.results[0].successful, result.results[0].reason

    def state(self) -> dict:
        """The clock's ``~/get_state`` answer (``state``: 2 paused; ``tick``: the last)."""
        import json

        from std_srvs.srv import Trigger

        return json.loads(self._call(Trigger, 'get_state', Trigger.Request()).message)

    def wait_until_paused(self, tick: int | None = None, limit: float = 300.0) -> dict:
        """Poll ``~/get_state`` until the clock is paused (at `tick`, if given) or, started
        paused, waits before tick 0; its state."""
        deadline = time.monotonic() + limit
        while True:
            state = self.state()
            held = state['state'] in (0, 2)  # paused, or (started paused) before tick 0
            if held and (tick is None or state['tick'] == tick):
                return state
            self._check_run(f'the clock is not held at {tick}: {state}')
            assert time.monotonic() < deadline, f'the clock is not held at {tick}: {state}'
            time.sleep(0.05)

    def run_until(self, tick: int, limit: float = 300.0) -> None:
        """A held run (``--start-paused``, or paused) goes on to `tick` exactly and pauses
        there (run-until, then ``~/resume``)."""
        from std_srvs.srv import Trigger

        self.pause_at(tick)
        answer = self._call(Trigger, 'resume', Trigger.Request())
        assert answer.success, answer.message
        self.wait_until_paused(tick, limit)

    def hold_at(self, tick: int, limit: float = 300.0) -> int:
        """Pause the run at `tick` (or the first tick after it, if it is past) and wait until
        it is paused; the tick it is held at."""
        self.pause_at(tick)
        deadline = time.monotonic() + limit
        while True:
            state = self.state()
            if state['state'] == 2:
                return int(state['tick'])
            assert time.monotonic() < deadline, f'the clock did not pause: {state}'
            time.sleep(0.05)

    def resume(self) -> None:
        """Clear run-until and resume the clock (``~/resume``)."""
        from std_srvs.srv import Trigger

        self.pause_at(0)
        answer = self._call(Trigger, 'resume', Trigger.Request())
        assert answer.success, answer.message


def finish(proc: subprocess.Popen, timeout: float) -> str:
    """Wait for `proc` (killed after `timeout` [s], a safety net); everything it wrote on
    stderr."""
    lines = lines_of(proc)
    try:
        proc.wait(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    return lines.text()

"""A Foxglove WebSocket viewer for tests: what the Foxglove app does on "Open connection".

`Viewer` connects to a ``--live`` server (subprotocol ``foxglove.sdk.v1``), subscribes to
the wanted topics as their channels are advertised, and keeps every message it receives as
``(log_time_ns, cdr_bytes)`` per topic. A viewer that stops reading once subscribed
(``reads=False``) is a slow one: its socket fills and the server has to drop or queue.
"""

from __future__ import annotations

import json
import socket
import struct
import subprocess
import threading
import time

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import ClientConnection, connect

SUBPROTOCOL = 'foxglove.sdk.v1'
#: server -> client binary opcode of a message: u8 op, u32 subscription id, u64 log time
MESSAGE_DATA = 1
_MESSAGE_HEADER = struct.Struct('<BIQ')


def free_port() -> int:
    """A loopback port nothing listens on now (the kernel's pick), for a ``--live`` run."""
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        return probe.getsockname()[1]


def open_connection(
    port: int, proc: subprocess.Popen | None = None, limit: float = 300.0, max_queue: int = 16
) -> ClientConnection:
    """Connect to ``ws://127.0.0.1:port``, trying again until the server listens; an
    AssertionError if `proc` (the run serving it) exits first or after `limit` [s] (a
    safety net, not a speed)."""
    deadline = time.monotonic() + limit
    while True:
        try:
            return connect(
                f'ws://127.0.0.1:{port}',
                subprotocols=[SUBPROTOCOL],
                max_size=None,
                max_queue=max_queue,
                open_timeout=10,
                ping_interval=None,  # no keepalive: a slow viewer stays connected
                legacy=True,  # a connection object, not a context manager
            )
        except OSError:  # not listening yet
            if proc is not None and proc.poll() is not None:
                raise AssertionError(
                    f'the run exited ({proc.returncode}) before serving'
                ) from None
            assert time.monotonic() < deadline, f'nothing serves port {port} after {limit} s'
            time.sleep(0.1)


class Viewer:
    """A client of a live run that subscribes to `topics` (empty: every topic advertised).

    `messages` maps topic -> [(log_time_ns, data)] in arrival order. With ``reads=False``
    the viewer stops reading once it has subscribed to every wanted topic (a slow viewer).
    """

    def __init__(
        self,
        port: int,
        topics: list[str] | tuple[str, ...] = (),
        proc: subprocess.Popen | None = None,
        reads: bool = True,
    ) -> None:
        self.wanted = set(topics)
        self.reads = reads
        self.messages: dict[str, list[tuple[int, bytes]]] = {}
        self.server_info: dict = {}
        self.ops: list[dict] = []  # every JSON message of the server, in order
        self.advertised: dict[str, dict] = {}  # topic -> the channel as advertised
        self._topic_of: dict[int, str] = {}  # subscription id -> topic
        self._cond = threading.Condition()
        self.ws = open_connection(port, proc, max_queue=1 if not reads else 16)
        self._thread = threading.Thread(target=self._read, daemon=True)
        self._thread.start()

    def _subscribe(self, channels: list[dict]) -> None:
        new = [c for c in channels if not self.wanted or c['topic'] in self.wanted]
        subs = []
        for channel in new:
            sub_id = len(self._topic_of) + 1
            self._topic_of[sub_id] = channel['topic']
            self.advertised[channel['topic']] = channel
            self.messages.setdefault(channel['topic'], [])
            subs.append({'id': sub_id, 'channelId': channel['id']})
        if subs:
            self.ws.send(json.dumps({'op': 'subscribe', 'subscriptions': subs}))

    def _read(self) -> None:
        try:
            while True:
                frame = self.ws.recv()
                with self._cond:
                    if isinstance(frame, str):
                        op = json.loads(frame)
                        self.ops.append(op)
                        if op['op'] == 'serverInfo':
                            self.server_info = op
                        elif op['op'] == 'advertise':
                            self._subscribe(op['channels'])
                    elif frame[0] == MESSAGE_DATA:
                        _, sub_id, log_time = _MESSAGE_HEADER.unpack_from(frame)
                        topic = self._topic_of[sub_id]
                        self.messages[topic].append((log_time, frame[_MESSAGE_HEADER.size :]))
                    self._cond.notify_all()
                    if not self.reads and self.wanted and self.wanted <= set(self.advertised):
                        return  # subscribed to all: from now on a viewer that never reads
        except ConnectionClosed:
            with self._cond:
                self.closed = True
                self._cond.notify_all()
        except Exception as exc:  # kept for the test's message: the reader has stopped
            self.error = repr(exc)
            raise

    error = ''

    closed = False  #: the connection ended (the server stopped, or `close`)

    def wait_for(self, topic: str, count: int = 1, limit: float = 300.0) -> None:
        """Wait until `count` messages of `topic` arrived (AssertionError after `limit` [s],
        a safety net, or if the connection closed first)."""
        deadline = time.monotonic() + limit
        with self._cond:
            while len(self.messages.get(topic, ())) < count:
                left = deadline - time.monotonic()
                assert not self.closed and left > 0, (topic, len(self.messages.get(topic, ())))
                self._cond.wait(min(left, 0.5))

    def received(self, topic: str, limit: float = 2.0) -> bool:
        """Whether a message of `topic` arrived, waiting up to `limit` [s] for one (the
        caller acts on False, e.g. steps the run on: no test fails on it)."""
        deadline = time.monotonic() + limit
        with self._cond:
            while not self.messages.get(topic) and not self.closed:
                left = deadline - time.monotonic()
                if left <= 0:
                    return False
                self._cond.wait(left)
            return bool(self.messages.get(topic))

    def wait_closed(self, limit: float = 300.0) -> None:
        """Wait until the server ended the connection (the run is over)."""
        self._thread.join(limit)
        assert not self._thread.is_alive(), 'the server did not close the connection'

    def close(self) -> None:
        """Disconnect (the viewer leaves)."""
        self.ws.close()
        self._thread.join(30)

"""Watch a run live: its topics over the Foxglove WebSocket protocol (docs/live.md).

`LiveTee` is a WebSocket server (``foxglove-sdk``) that serves every channel of a recording
while it is written: `ucm_bringup.mcap_writer.RunWriter` hands it each channel and each
message right after the file has them (``RunWriter(..., tee=LiveTee(...))``), so the viewer
sees exactly the recorded CDR bytes, with the recorded ``ros2msg`` schemas and log times
(sim time [ns]). The lockstep recorder (`ucm_bringup.record`, parameter ``live``) and the
embedded run (`ucm_bringup.embedded.run_embedded`, ``live=``) serve their recordings this
way; `ucm_bringup.replay` serves what it reads.

A message goes to the viewers subscribed to its channel and to no one else: a channel no
viewer subscribes to costs one ``has_sinks`` look per write (`RunWriter.write_ticks`) or per
message. The server queues up to ``message_backlog_size`` (1024) messages per viewer and drops
the oldest when a viewer falls behind, so `LiveTee` never waits for a viewer, and the file
does not depend on any: it is written before the tee is called.
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping, Sequence
import errno
import socket
import threading

import numpy as np

#: ``--live`` without a port: the Foxglove app's default for "Open connection"
DEFAULT_PORT = 8765
#: ``--live PORT`` binds loopback only; ``--live HOST:PORT`` binds HOST (docs/live.md)
DEFAULT_HOST = '127.0.0.1'
#: wall time a stop may take to send its viewers their Close frames [s] (`LiveTee.close`)
STOP_WAIT_S = 2.0


def parse_address(text: str) -> tuple[str, int]:
    """``'[HOST:]PORT'`` -> ``(host, port)``; ValueError (one line) for anything else.

    The host defaults to `DEFAULT_HOST`; the port must be 1 .. 65535.
    """
    host, _, port = str(text).strip().rpartition(':')
    host = host.strip('[]') or DEFAULT_HOST
    if not port.isdigit() or not 1 <= int(port) <= 65535:
        raise ValueError(f'`--live` must be PORT or HOST:PORT with PORT 1 .. 65535, got {text!r}')
    return host, int(port)


def check_free(text: str) -> str:
    """The address ``'HOST:PORT'`` of `text` (`parse_address`), once its port is free to
    listen on; ValueError (one line) if another program holds it or HOST is not this host's.

    The test binds the port as the server does (``SO_REUSEADDR``: a port left in TIME_WAIT
    by an earlier run is free) and closes it at once; the server binds it again later.
    """
    host, port = parse_address(text)
    family = socket.AF_INET6 if ':' in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            probe.bind((host, port))
        except OSError as exc:
            hint = (
                'choose another port (`--live PORT`)'
                if exc.errno == errno.EADDRINUSE
                else 'HOST must be an address of this host (`--live HOST:PORT`)'
            )
            raise ValueError(
                f'`--live` {host}:{port} cannot be served ({exc.strerror or exc}): {hint}'
            ) from None
    return f'{host}:{port}'


def url(address: str) -> str:
    """The ``ws://`` URL a viewer opens for the served `address` ``'HOST:PORT'``."""
    host, port = parse_address(address)
    return f'ws://[{host}]:{port}' if ':' in host else f'ws://{host}:{port}'


class LiveTee:
    """A Foxglove WebSocket server for the channels of one run (the module docstring).

    Parameters
    ----------
    address : str
        ``'[HOST:]PORT'`` to listen on (`parse_address`).
    name : str
        The server's name, shown by the viewer (the run id).
    topics : mapping topic -> ROS 2 type name, optional
        Channels to advertise before the server starts (schemas from
        `ucm_msgs_py.schemas.schema_text`); `add_channel` of one of them later only maps its
        key. Every viewer is told of these channels as it connects. A channel added while a
        viewer is connected is advertised to it at once, but foxglove-sdk 0.30.3 records it
        as advertised only after sending the advertisement, so a viewer that subscribes at
        once may be refused (``Unknown channel ID``): name the topics known in advance here.

    Raises
    ------
    ValueError
        The port cannot be bound (one line naming it).
    """

    def __init__(
        self, address: str, name: str = 'ucm', topics: Mapping[str, str] | None = None
    ) -> None:
        import foxglove  # here: a run without --live never loads the SDK

        from ucm_msgs_py import schemas

        host, port = parse_address(check_free(address))  # a taken port: the one-line refusal
        self._foxglove = foxglove
        self._context = foxglove.Context()  # this run's channels only, not the SDK's global
        self._channels: dict[Hashable, object] = {}
        self._by_topic: dict[str, object] = {}
        for topic, type_name in (topics or {}).items():
            full = schemas.full_type_name(type_name)
            self.add_channel(topic, topic, full, schemas.schema_text(full).encode())
        try:
            self._server = foxglove.start_server(
                name=name, host=host, port=port, context=self._context
            )
        except RuntimeError as exc:  # the SDK's one error type: 'Failed to bind port: ...'
            reason = str(exc).removeprefix('FoxgloveError: ')
            raise ValueError(f'`--live` {host}:{port} cannot be served ({reason})') from None
        self.address = f'{host}:{self._server.port}'

    def add_channel(self, key: Hashable, topic: str, type_name: str, schema: bytes) -> None:
        """Advertise `topic` of ROS 2 type `type_name` (its ``ros2msg`` definition `schema`),
        messages in CDR, under `key` (the writer's channel id); a topic advertised already
        (`topics`) keeps its channel."""
        channel = self._by_topic.get(topic)
        if channel is None:
            schema = self._foxglove.Schema(name=type_name, encoding='ros2msg', data=bytes(schema))
            channel = self._by_topic[topic] = self._foxglove.Channel(
                topic, schema=schema, message_encoding='cdr', context=self._context
            )
        self._channels[key] = channel

    def log(self, key: Hashable, data, log_time_ns: int) -> None:
        """Send one CDR message of channel `key` at log time `log_time_ns` [ns]."""
        channel = self._channels.get(key)
        if channel is not None and channel.has_sinks():
            channel.log(bytes(data), log_time=int(log_time_ns))

    def log_ticks(
        self,
        log_times_ns: np.ndarray,
        parts: Sequence[tuple[Hashable, np.ndarray]],
        after: Sequence[tuple[int, Hashable, bytes]] = (),
    ) -> None:
        """Send K ticks of messages in the order of the file (`RunWriter.write_ticks`):
        tick i is row i of each part, then the messages `after` gives for row i."""
        watched = {key for key, _ in parts} | {key for _, key, _ in after}
        watched = {key for key in watched if key in self._channels}
        watched = {key for key in watched if self._channels[key].has_sinks()}
        if not watched:
            return
        sparse = iter(after)
        pending = next(sparse, None)
        for i, t in enumerate(np.asarray(log_times_ns).tolist()):
            for key, rows in parts:
                if key in watched:
                    self._channels[key].log(rows[i].tobytes(), log_time=t)
            while pending is not None and pending[0] == i:
                if pending[1] in watched:
                    self._channels[pending[1]].log(bytes(pending[2]), log_time=t)
                pending = next(sparse, None)

    def close(self) -> None:
        """Stop the server: each viewer gets a Close frame and is disconnected. Idempotent.

        The SDK's stop waits until every viewer's Close is sent, and a viewer that stopped
        reading (its socket full) would hold it forever: the stop runs in a thread given
        `STOP_WAIT_S`, past which it is left to end with the process.
        """
        for channel in self._by_topic.values():
            channel.close()
        self._channels.clear()
        self._by_topic.clear()
        stopping = threading.Thread(target=self._server.stop, name='ucm-live-stop', daemon=True)
        stopping.start()
        stopping.join(STOP_WAIT_S)

    def __enter__(self) -> LiveTee:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

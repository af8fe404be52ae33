"""Watch a running twin live in Foxglove: the recording's channels streamed over Foxglove's
WebSocket protocol (subprotocol ``foxglove.sdk.v1``) with the Foxglove SDK (``pip install
'twin[live]'``; imported only here, and only when a stream is opened).

:class:`LiveServer` is the WebSocket server (open Foxglove, "Open connection", ``ws://HOST:PORT``);
:class:`LiveRecorder` is a :class:`~twin.record.writer.Recorder` that also publishes every
message it writes, so a live run shows exactly the channels and schemas of its MCAP recording
(the scene, ``/tf`` frames, ``/twin/activation``, ``/twin/contacts``, ...; docs/formats.md).
"""

from __future__ import annotations

from typing import Any

from twin.errors import TwinError
from twin.record.schemas import (
    MESSAGE_ENCODING,
    SCHEMA_ENCODING,
    TOPIC_SCHEMAS,
    schema_data,
    schema_for_topic,
)
from twin.record.writer import Recorder

#: The extra that installs the Foxglove SDK.
EXTRA = "twin[live]"


class LiveUnavailable(TwinError):
    """The live stream cannot be opened (SDK missing, address in use); one line names why."""



def parse_address(text: str, default_host: str = "127.0.0.1") -> tuple[str, int]:
    """``[HOST:]PORT`` -> ``(host, port)``; port 0 picks a free one."""
    host, _, port = str(text).rpartition(":")
    try:
        p = int(port)
    except ValueError:
        p = -1
    if not 0 <= p <= 65535:
        raise LiveUnavailable(f"--live: got {text!r}, expected [HOST:]PORT with 0 <= PORT <= "
                              "65535")
    return (host.strip("[]") or default_host), p


class LiveServer:
    """A Foxglove WebSocket server for one run; :meth:`publish` sends a JSON message on a topic
    (its channel is advertised on first use with the topic's schema from
    :mod:`twin.record.schemas`)."""

    def __init__(self, host: str = "127.0.0.1", port: int = 8765):
        try:
            import foxglove
        except ImportError:
            raise LiveUnavailable(f"--live needs the Foxglove SDK: pip install '{EXTRA}'") \
                from None
        self._fg = foxglove
        self._context = foxglove.Context()
        try:
            self.server = foxglove.start_server(name="twin", host=host, port=port,
                                                context=self._context)
        except Exception as e:  # the SDK raises its own error types (address in use, ...)
            raise LiveUnavailable(f"--live: cannot serve on {host}:{port}: {e}") from None
        self.host = host
        self._channels: dict[str, Any] = {}
        for topic in TOPIC_SCHEMAS:  # advertised up front: a client subscribes before the run
            self.channel(topic)

    @property
    def port(self) -> int:
        return int(self.server.port)

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def channel(self, topic: str):
        ch = self._channels.get(topic)
        if ch is None:
            name = schema_for_topic(topic)
            schema = self._fg.Schema(name=name, encoding=SCHEMA_ENCODING, data=schema_data(name))
            ch = self._fg.Channel(topic, schema=schema, message_encoding=MESSAGE_ENCODING,
                                  context=self._context)
            self._channels[topic] = ch
        return ch

    def publish(self, topic: str, data: bytes, log_time_ns: int) -> None:
        """Send encoded JSON ``data`` on ``topic`` (log time in ns)."""
        self.channel(topic).log(data, log_time=int(log_time_ns))

    def stop(self) -> None:
        self.server.stop()

    def __enter__(self) -> LiveServer:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


class LiveRecorder(Recorder):
    """A :class:`Recorder` whose every message is also published on a :class:`LiveServer`."""

    def __init__(self, target, live: LiveServer, **kw):
        super().__init__(target, **kw)
        self.live = live

    def _append(self, topic: str, data: bytes, t: int) -> None:
        super()._append(topic, data, t)
        self.live.publish(topic, data, t)


__all__ = ["EXTRA", "LiveRecorder", "LiveServer", "LiveUnavailable", "parse_address"]

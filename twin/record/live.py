"""Watch a running twin live in Foxglove: the recording's channels streamed over Foxglove's
WebSocket protocol (subprotocol ``foxglove.sdk.v1``) with the Foxglove SDK (``pip install
'twin[live]'``; imported only here, and only when a stream is opened).

:class:`LiveServer` is the WebSocket server (open Foxglove, "Open connection", ``ws://HOST:PORT``);
:class:`LiveRecorder` is a :class:`~twin.record.writer.Recorder` that also publishes every
message it writes, so a live run shows exactly the channels and schemas of its MCAP recording
(the scene, ``/tf`` frames, ``/twin/activation``, ``/twin/contacts``, ...; docs/formats.md).
"""

from __future__ import annotations

import json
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

    def __init__(self, host: str = "127.0.0.1", port: int = 8765, topics=None):
        """``topics``: the channels advertised up front (default every topic of
        :data:`~twin.record.schemas.TOPIC_SCHEMAS`); a run advertises only those it will
        publish, so a client never lists a channel that carries nothing (others are
        advertised on first use anyway)."""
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
        self._port: int | None = None
        self.port  # noqa: B018 (resolved now, while serving)
        self._channels: dict[str, Any] = {}
        self._latest: dict[str, tuple[bytes, int]] = {}
        for topic in TOPIC_SCHEMAS if topics is None else topics:  # advertised up front: a
            self.channel(topic)  # client subscribes before the run

    @property
    def port(self) -> int:
        """The port served (the one picked when 0 was asked for), also after :meth:`stop`."""
        if self._port is None:
            self._port = int(self.server.port)
        return self._port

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
        self._latest[topic] = (data, int(log_time_ns))

    def republish_latest(self) -> int:
        """Send the latest message of every topic again (for a client that connects after the
        run: the final scene, frames, state). Returns how many."""
        for topic, (data, t) in list(self._latest.items()):
            self.channel(topic).log(data, log_time=t)
        return len(self._latest)

    def stop(self) -> None:
        self.server.stop()

    def __enter__(self) -> LiveServer:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


def stream_recording(recording, server: LiveServer, *, speed: float | None = 1.0,
                     stop=None) -> int:
    """Publish every JSON message of a twin recording (a :class:`~twin.record.reader.Recording`)
    on ``server`` in log-time order, paced at ``speed`` x simulated time (``None``: as fast as
    possible). ``stop()`` returning true ends it early. Returns the number of messages sent."""
    import time

    n, t0, wall0 = 0, None, time.perf_counter()
    for msg in recording.messages():
        if not isinstance(msg.data, dict) or msg.topic not in TOPIC_SCHEMAS:
            continue
        if t0 is None:
            t0 = msg.log_time_ns
        if speed:
            ahead = (msg.log_time_ns - t0) * 1e-9 / speed - (time.perf_counter() - wall0)
            if ahead > 0:
                time.sleep(min(ahead, 1.0))
        if stop is not None and stop():
            break
        data = json.dumps(msg.data, sort_keys=True, separators=(",", ":")).encode()
        server.publish(msg.topic, data, msg.log_time_ns)
        n += 1
    return n


class LiveRecorder(Recorder):
    """A :class:`Recorder` whose every message is also published on a :class:`LiveServer`."""

    def __init__(self, target, live: LiveServer, **kw):
        super().__init__(target, **kw)
        self.live = live

    def _append(self, topic: str, data: bytes, t: int) -> None:
        super()._append(topic, data, t)
        self.live.publish(topic, data, t)


__all__ = ["EXTRA", "LiveRecorder", "LiveServer", "LiveUnavailable", "parse_address",
           "stream_recording"]

"""``--foxglove [HOST:PORT]``: the ROS 2 topics live over the Foxglove WebSocket protocol (``foxglove-sdk``).

A server (default ``127.0.0.1:8765``; port 0 picks a free one) advertises every topic of
:data:`~.ros_schemas.TOPICS` with its ``ros2msg`` schema and ``cdr`` encoding, exactly the bytes the
MCAP recording holds; open it in Foxglove with *Open connection -> Foxglove WebSocket ->
ws://HOST:PORT*. The SDK keeps at most ``backlog`` messages per client and drops the oldest for a
slow one; a client that goes away just stops receiving.
"""

from __future__ import annotations

import time
from typing import Any

from ..errors import OutputError, require
from .encoded import EncodedFrame
from .ros_schemas import TOPICS, msgdef

DEFAULT_PORT = 8765


def parse_endpoint(text: str | None) -> tuple[str, int]:
    """``None``/``""`` -> ``127.0.0.1:8765``; ``"HOST:PORT"``, ``":PORT"``, ``"HOST"`` or ``"[::1]:PORT"``."""
    if not text:
        return "127.0.0.1", DEFAULT_PORT
    host, sep, port = text.rpartition(":")
    if not sep or "]" in port:
        host, port = text, str(DEFAULT_PORT)
    host = host.strip("[]") or "127.0.0.1"
    if not port.isdigit() or not 0 <= int(port) < 65536:
        raise OutputError(f"Foxglove endpoint '{text}' must look like HOST:PORT (port 0-65535)")
    return host, int(port)


class FoxgloveBridge:
    """A Foxglove WebSocket server publishing :class:`~.encoded.EncodedFrame` messages."""

    name = "foxglove"

    def __init__(self, endpoint: str | None = None, *, prefix: str = "/clearway", backlog: int = 64):
        foxglove = require("foxglove", "foxglove", "the live Foxglove bridge (--foxglove)")
        host, port = parse_endpoint(endpoint)
        self._context = foxglove.Context()
        try:
            self._server = foxglove.start_server(name="clearway", host=host, port=port, context=self._context,
                                                 message_backlog_size=backlog)
        except Exception as exc:  # the SDK raises its own error for a port in use or a bad host
            raise OutputError(f"cannot start the Foxglove server on {host}:{port}: {exc}") from None
        self.host, self.port = host, int(self._server.port)
        self._channels = {
            t.key: foxglove.Channel(t.name(prefix), message_encoding="cdr", context=self._context,
                                    schema=foxglove.Schema(name=t.datatype, encoding="ros2msg",
                                                           data=msgdef(t.datatype).encode()))
            for t in TOPICS
        }
        self.messages = 0
        self.frames = 0
        self._wanted, self._wanted_at = False, -float("inf")

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self.port}"

    def wanted(self, max_age_s: float = 0.0) -> bool:
        """Whether any client is subscribed to any topic (frames are not encoded for nobody).

        ``max_age_s`` > 0 reuses an answer at most that old (the frame loop asks once per frame).
        """
        now = time.monotonic()
        if max_age_s <= 0 or now - self._wanted_at > max_age_s:
            self._wanted = any(ch.has_sinks() for ch in self._channels.values())
            self._wanted_at = now
        return self._wanted

    def publish(self, frame: EncodedFrame) -> None:
        if self._server is None:
            raise OutputError("the Foxglove server is stopped")
        for topic, data in frame.messages:
            self._channels[topic.key].log(data, log_time=frame.stamp_ns)
            self.messages += 1
        self.frames += 1

    def stats(self) -> dict[str, Any]:
        return {"url": self.url, "frames": self.frames, "messages": self.messages}

    def close(self) -> None:
        if self._server is not None:
            server, self._server = self._server, None
            for ch in self._channels.values():
                try:
                    ch.close()
                except Exception:
                    pass
            server.stop()

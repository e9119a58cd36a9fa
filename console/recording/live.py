"""Live streaming to Foxglove (DESIGN.md §13): the recording writer process serves the
messages it writes through foxglove-sdk's WebSocket server (``teleop console --foxglove``,
``teleop run --foxglove``), so the loop never pays for a viewer.

- ``parse_address``: ``[HOST:]PORT`` / ``HOST:PORT`` -> (host, port), default
  ``127.0.0.1:8765``; whether it is this machine only (``is_loopback``).
- ``LiveServer`` (writer process): one foxglove channel per recording channel (JSON,
  the same JSON Schemas), the latest ``/scene`` sent again to each new subscriber, the
  number of subscribed clients for the status line. A client that stops reading is the
  SDK's to handle (its per-client backlog drops the oldest messages, then disconnects
  it): ``log`` never waits.

Standard library only at import; foxglove-sdk is imported when a server starts.
"""

from __future__ import annotations

import ipaddress
import json
import threading
from typing import Any, cast

DEFAULT_HOST, DEFAULT_PORT = "127.0.0.1", 8765
LATCHED = ("/scene",)
"""Topics sent once in a while: a client that subscribes later gets the latest at once."""


def parse_address(text: str | None) -> tuple[str, int]:
    """``"HOST:PORT"``, ``"PORT"``, ``"HOST"`` or None (the default) -> (host, port).

    Raises:
        ValueError: one line naming the value and what is wrong.
    """
    if text is None or text == "":
        return DEFAULT_HOST, DEFAULT_PORT
    host, sep, port_text = text.rpartition(":")
    if not sep:
        host, port_text = (text, str(DEFAULT_PORT)) if not text.isdigit() else (
            DEFAULT_HOST, text)
    host = host.strip("[]") or DEFAULT_HOST
    try:
        port = int(port_text)
    except ValueError:
        raise ValueError(f"--foxglove {text!r}: the port {port_text!r} is not a number") from None
    if not 0 <= port <= 65535:
        raise ValueError(f"--foxglove {text!r}: the port must be 0..65535")
    return host, port


def is_loopback(host: str) -> bool:
    """``host`` is this machine only (``localhost``, 127.0.0.0/8, ::1)."""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def exposure_warning(host: str, port: int) -> str:
    """The warning printed when streaming to more than this machine ("" for loopback)."""
    if is_loopback(host):
        return ""
    return (f"warning: --foxglove {host}:{port} serves the session live to every machine that "
            f"can reach this one (no authentication); use 127.0.0.1 to keep it local")


class LiveServer:
    """foxglove-sdk's WebSocket server over the recording's channels (writer process).

    Args:
        host, port: where to listen (port 0: a free one; ``port`` then holds it).
        channels: topic -> (schema name, JSON Schema), as ``CHANNELS``.

    Raises:
        OSError, RuntimeError: the server could not start (the port is taken, ...).
    """

    def __init__(self, host: str, port: int, channels: dict[str, tuple[str, dict]]) -> None:
        import foxglove

        self._lock = threading.Lock()
        self._subs: dict[int, int] = {}  # client id -> channels it subscribes to
        self._last: dict[str, tuple[bytes, int]] = {}
        self._ctx = foxglove.Context()
        self._channels = {
            topic: foxglove.Channel(topic, message_encoding="json", context=self._ctx,
                                    schema=foxglove.Schema(name=name, encoding="jsonschema",
                                                           data=json.dumps(schema).encode()))
            for topic, (name, schema) in channels.items()}
        self._server = foxglove.start_server(name="teleop-console", host=host, port=port,
                                             context=self._ctx,
                                             server_listener=cast(Any, self))
        self.host, self.port = host, int(self._server.port)

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{host}:{self.port}"

    @property
    def clients(self) -> int:
        """Clients subscribed to at least one channel."""
        with self._lock:
            return len(self._subs)

    def log(self, topic: str, t_ns: int, data: bytes) -> None:
        """Send one message (JSON bytes) to the clients subscribed to ``topic``."""
        if topic in LATCHED:
            self._last[topic] = (data, t_ns)
        self._channels[topic].log(data, log_time=max(int(t_ns), 0))

    # -- foxglove.websocket.ServerListener (the server's thread) -------------------------

    def on_subscribe(self, client: Any, channel: Any) -> None:
        with self._lock:
            self._subs[client.id] = self._subs.get(client.id, 0) + 1
        last = self._last.get(channel.topic)
        if last is not None:
            self._channels[channel.topic].log(last[0], log_time=max(last[1], 0))

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        with self._lock:
            n = self._subs.get(client.id, 0) - 1
            if n > 0:
                self._subs[client.id] = n
            else:
                self._subs.pop(client.id, None)

    def close(self) -> None:
        self._server.stop()

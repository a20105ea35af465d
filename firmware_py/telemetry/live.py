"""Live view: the run's channels served over the Foxglove WebSocket protocol by foxglove-sdk's server.

Why this shape:
- The tick never touches the SDK. TelemetryWriter.write() hands this feed the bytes it has just encoded for
  the MCAP file (`offer`: one append to a bounded deque). The SDK's Channel.log() sends in its caller's
  thread, so the feed's own thread (`telemetry-live`) drains the deque every `period_s` and logs there.
- A slow, stuck or vanished client costs the loop nothing: the deque is bounded (the oldest message goes),
  and the SDK keeps a bounded backlog per client (`message_backlog_size`, oldest data message dropped).
- The same topics, schema names and JSON schemas as the MCAP file (telemetry/topics.py). The declared topics
  are advertised at start, the others with their first message. /path is written once per run, so it is
  sent again whenever a client subscribes to it: a client that connects mid-run still sees the path.
- Read-only: the server advertises no capability (no client publish, parameters or services), so a client
  can watch the robot and never command it. Loopback unless an address says otherwise (docs/operations.md).
- The SDK is imported when a feed starts, so a robot without it runs everything else.
"""
from __future__ import annotations

import ipaddress
import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Any

import structlog

from .topics import MESSAGE_ENCODING, SCHEMA_ENCODING, channel_schema, declared_topics, schema_bytes

DEFAULT_HOST = "127.0.0.1"
SUBPROTOCOL = "foxglove.sdk.v1"  # what foxglove-sdk 0.30 speaks (it refuses foxglove.websocket.v1)
LATCHED_TOPICS = ("/path",)  # written once per run: re-sent to every new subscriber
LIVE_ADDRESS_FORMAT = "HOST:PORT (e.g. 127.0.0.1:8765, or :8765 for loopback)"
_MAX_QUEUED = 2_000  # ~8 s of the loop's messages: only a feed thread starved that long drops any

_log = structlog.get_logger("telemetry")


class LiveUnavailable(RuntimeError):
    """The live view cannot start (foxglove-sdk missing, address in use): the message is the one line shown."""


@dataclass(frozen=True)
class LiveAddress:
    host: str
    port: int

    @property
    def is_loopback(self) -> bool:
        if self.host == "localhost":
            return True
        try:
            return ipaddress.ip_address(self.host).is_loopback
        except ValueError:  # a host name: it resolves to whatever the network says
            return False

    def __str__(self) -> str:
        return f"[{self.host}]:{self.port}" if ":" in self.host else f"{self.host}:{self.port}"


def parse_live_address(text: str) -> LiveAddress:
    """`HOST:PORT`, `:PORT` or `PORT` (loopback), `[::1]:PORT` for IPv6; port 0 = any free port (logged).
    ValueError says what was expected."""
    raw = str(text).strip()
    host, sep, port_text = raw.rpartition(":")
    if not sep:
        host, port_text = "", raw
    host = host.strip("[]") or DEFAULT_HOST
    if not port_text.isdigit() or not 0 <= int(port_text) <= 65535 or " " in host:
        raise ValueError(f"expected {LIVE_ADDRESS_FORMAT}, got {text!r}")
    return LiveAddress(host, int(port_text))


@dataclass
class LiveStats:
    offered: int = 0
    dropped: int = 0  # queue full: the feed thread fell this far behind
    sent: int = 0  # handed to the SDK (which sends them to every subscribed client)
    subscriptions: int = 0  # client subscriptions so far, over the run
    failed: int = 0  # drains the SDK raised in (the first is logged)
    cpu_s: float = 0.0  # CPU time of the feed's thread, the SDK's log calls included


class LiveFeed:
    """The server and its feeding thread. `offer` is the only method the tick (through the writer) calls."""

    def __init__(self, address: LiveAddress, period_s: float = 0.02, max_queued: int = _MAX_QUEUED):
        foxglove = _import_sdk()
        self.address, self.period_s = address, period_s
        self.stats = LiveStats()
        self._queue: deque[tuple[str, int, bytes]] = deque(maxlen=max_queued)
        self._resend: set[str] = set()  # latched topics a client subscribed to since the last drain
        self._latched: dict[str, tuple[int, bytes]] = {}
        self._stop = threading.Event()
        self._sdk = foxglove
        self._context = foxglove.Context()
        try:
            self._server = foxglove.start_server(
                name="snake-controller", host=address.host, port=address.port, context=self._context,
                capabilities=[], server_listener=_Subscriptions(self))
        except Exception as exc:  # noqa: BLE001 - the SDK raises its own error types for a bind failure
            raise LiveUnavailable(f"live view: cannot serve on {address}: {exc}") from None
        self._channels: dict[str, Any] = {}
        for topic in declared_topics():
            self._channel(topic)
        self._thread = threading.Thread(target=self._run, name="telemetry-live", daemon=True)
        self._thread.start()

    @property
    def port(self) -> int:
        return int(self._server.port)

    @property
    def url(self) -> str:
        return f"ws://{LiveAddress(self.address.host, self.port)}"

    # ---- the tick's side (through TelemetryWriter.write) ----------------------------------------------
    def offer(self, topic: str, log_time_ns: int, data: bytes) -> None:
        self.stats.offered += 1
        if len(self._queue) == self._queue.maxlen:
            self.stats.dropped += 1
        self._queue.append((topic, log_time_ns, data))

    # ---- the feed thread --------------------------------------------------------------------------------
    def _run(self) -> None:
        while not self._stop.wait(self.period_s):
            t0 = time.thread_time()  # this thread's CPU time: what the feed costs the robot's computer
            self._drain()
            self.stats.cpu_s += time.thread_time() - t0

    def _drain(self) -> None:
        try:
            while self._resend:
                topic = self._resend.pop()
                if topic in self._latched:
                    ns, data = self._latched[topic]
                    self._channels[topic].log(data, log_time=ns)
            while self._queue:
                topic, ns, data = self._queue.popleft()
                (self._channels.get(topic) or self._channel(topic)).log(data, log_time=ns)
                self.stats.sent += 1
                if topic in LATCHED_TOPICS:
                    self._latched[topic] = (ns, data)
        except Exception as exc:  # noqa: BLE001 - the live view must never end the run: say so once, keep serving
            self.stats.failed += 1
            if self.stats.failed == 1:
                _log.warning("live view: a message was not sent (further failures are only counted)",
                             error=repr(exc))

    def _channel(self, topic: str) -> Any:
        name, schema = channel_schema(topic)
        sdk_schema = self._sdk.Schema(name=name, encoding=SCHEMA_ENCODING, data=schema_bytes(schema))
        ch = self._sdk.Channel(topic, schema=sdk_schema, message_encoding=MESSAGE_ENCODING, context=self._context)
        self._channels[topic] = ch
        return ch

    def announce(self) -> None:
        """Log where it serves (and a warning when off loopback): called once the run's logging is set up."""
        _log.info("live_view_serving", url=self.url, subprotocol=SUBPROTOCOL)
        if not self.address.is_loopback:
            _log.warning("live view reachable from the network: anyone who can reach it sees the run's "
                         "telemetry (pose, path, state, faults, camera frames), unauthenticated",
                         address=str(self.address))

    def close(self) -> None:
        """Send what is queued, stop the server. Idempotent; never raises (the shutdown path)."""
        if self._stop.is_set():
            return
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._drain()
        try:
            self._server.stop()
        except Exception as exc:  # noqa: BLE001
            _log.warning("live view: server did not stop cleanly", error=repr(exc))


class _Subscriptions:
    """foxglove.websocket.ServerListener: notes subscriptions (called on the SDK's thread: only flags here)."""

    def __init__(self, feed: LiveFeed):
        self.feed = feed

    def on_subscribe(self, client: Any, channel: Any) -> None:
        self.feed.stats.subscriptions += 1
        if channel.topic in LATCHED_TOPICS:
            self.feed._resend.add(channel.topic)

    def on_unsubscribe(self, client: Any, channel: Any) -> None:
        """Nothing to undo: the SDK stops sending to that client by itself."""


def _import_sdk() -> Any:
    try:
        import foxglove  # noqa: PLC0415 - optional on the robot: only --live / logging.live needs it
    except ImportError:
        raise LiveUnavailable("live view needs the foxglove-sdk package (pip install 'foxglove-sdk==0.30.3'); "
                              "run without --live / logging.live, or install it") from None
    return foxglove

"""Crash-safe MCAP telemetry: JSON messages with a JSON Schema per topic (Foxglove Studio opens the file).

Why this shape:
- The control thread only encodes JSON and appends (topic, time, bytes) to a queue (tens of µs). It never
  touches the MCAP writer or the disk, so a slow SD card or a full disk cannot stall a tick.
- A background flusher moves the queue into one MCAP chunk every `flush_period_s`, closes it (mcap's
  Writer.flush()) and writes the bytes to the file with raw os-level writes. A chunk on disk is complete, so after a SIGKILL a
  streaming reader recovers everything up to the last flush: the loss window is ≤ flush_period_s (+ one
  flush's write time). The flusher runs on its own timer, so the window holds even if the loop stalls.
- Data reaching the OS survives a process kill; only power loss needs fsync. We fsync every
  `fsync_period_s` (default 2 s) from the flusher thread (GIL released, control thread unaffected), because a
  battery robot can lose power; without it the kernel may hold dirty pages ~30 s.
- Any OSError (ENOSPC, EIO, unwritable path) degrades the writer: one warning, writing stops, bytes already
  in the file are left untouched (a partial last chunk is skipped by the reader), nothing is raised.
- Log and publish times are wall-clock nanoseconds: the real-time clock is read once at start, beside the
  injected clock, and every message's time is that instant plus its offset on the injected clock. So Foxglove
  shows the run at its date and it lines up with the journal, while the loop itself never reads the wall
  clock. A Metadata record `run` (written first) holds the start and the origin; iter_telemetry uses them to
  give back run times on the injected clock.
"""

from __future__ import annotations

import atexit
import json
import math
import os
import struct
import threading
import time
import typing
import weakref
from collections import deque
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any, Protocol, Self

import structlog
from mcap.exceptions import McapError
from mcap.records import Channel, DataEnd, Footer, Message, Metadata
from mcap.stream_reader import CRCValidationError, StreamReader
from mcap.writer import CompressionType, Writer

from .schemas import TOPIC_SCHEMAS
from .topics import MESSAGE_ENCODING, SCHEMA_ENCODING, channel_schema, schema_bytes

RUN_METADATA = "run"  # the Metadata record with the start time, commit, config hash and policy card

_log = structlog.get_logger("telemetry")

def _plain(o: Any) -> Any:
    """numpy scalars/arrays and other odd values: make them JSON-able rather than fail the tick."""
    tolist = getattr(o, "tolist", None)
    if tolist is not None:
        return tolist()
    if isinstance(o, (set, tuple)):
        return list(o)
    return str(o)


# Compact, C-accelerated encoder; NaN/inf raise so we can replace them with null (Foxglove's JSON.parse
# rejects NaN). check_circular off: payloads are plain trees and the check costs time on every tick.
_ENC = json.JSONEncoder(separators=(",", ":"), allow_nan=False, check_circular=False, default=_plain)


def _finite(o: Any) -> Any:
    if isinstance(o, float):
        return o if math.isfinite(o) else None
    if isinstance(o, dict):
        return {k: _finite(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_finite(v) for v in o]
    tolist = getattr(o, "tolist", None)
    return _finite(tolist()) if tolist is not None else o


def encode(msg: dict) -> bytes:
    try:
        return _ENC.encode(msg).encode()
    except ValueError:  # NaN or inf somewhere: rare (faults), so the slow path is fine
        return _ENC.encode(_finite(msg)).encode()


class _MemorySink:
    """Byte stream for mcap.Writer. tell() is the logical file offset, which mcap uses for its indexes."""

    def __init__(self) -> None:
        self._parts: list[bytes] = []
        self._pos = 0
        self.pending = 0

    def write(self, b: bytes) -> int:
        if b:
            self._parts.append(bytes(b))
            self._pos += len(b)
            self.pending += len(b)
        return len(b)

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        pass

    def take(self) -> bytes:
        data = b"".join(self._parts)
        self._parts.clear()
        self.pending = 0
        return data


class MessageTap(Protocol):
    def offer(self, topic: str, log_time_ns: int, data: bytes) -> None:
        """Called in the writer's caller's thread (the tick): must only queue, never block or raise."""


def _open_raw(path: str) -> typing.BinaryIO:
    return open(path, "wb", buffering=0)


class TelemetryWriter:
    """write() is safe to call from the control loop: it never blocks on disk and never raises."""

    def __init__(
        self,
        path: str | os.PathLike,
        flush_period_s: float = 0.5,
        fsync_period_s: float | None = 2.0,
        compression: str = "none",
        max_queued: int = 60_000,
        opener: Callable[[str], Any] = _open_raw,
        clock_now: Callable[[], float] = time.monotonic,
        metadata: dict[str, str] | None = None,
    ) -> None:
        """`clock_now`: the injected clock whose readings write() is given (the robot's CLOCK_MONOTONIC by
        default, the harness's simulated clock there); `metadata`: extra string fields for the `run` record."""
        self.path = str(path)
        self.flush_period_s = float(flush_period_s)
        self.fsync_period_s = fsync_period_s
        self._max_queued = max_queued  # 20 min of 50 Hz ticks: only a disk stalled that long hits it
        # write() only appends here (deque appends are atomic); the flusher does all MCAP work, so a tick
        # pays for JSON encoding and nothing else.
        self._queue: deque[tuple[str, int, bytes]] = deque()
        self._lock = threading.Lock()  # one flusher at a time: keeps records and file writes in order
        self._stop = threading.Event()
        self._degraded = False
        self._closed = False
        self._channels: dict[str, int] = {}
        self._seq: dict[int, int] = {}
        self._file = None
        self._last_fsync = time.monotonic()
        self.bytes_written = 0
        self.messages = 0
        self._warned: set[str] = set()
        self._taps: list[MessageTap] = []
        self._start_mcap(compression, clock_now, metadata)
        try:
            self._file = opener(self.path)
        except OSError as exc:
            self._degrade(exc, "open")
            return
        self.flush()  # header on disk at once: even a run killed in its first second leaves a valid file
        self._thread = threading.Thread(target=self._run, name="telemetry-flush", daemon=True)
        self._thread.start()
        atexit.register(_close_if_alive, weakref.ref(self))

    def _start_mcap(self, compression: str, clock_now: Callable[[], float],
                    metadata: dict[str, str] | None) -> None:
        """The in-memory MCAP writer with its header, the `run` record and every topic's channel."""
        self._sink = _MemorySink()
        self._mcap = Writer(typing.cast(typing.IO[bytes], self._sink), chunk_size=1 << 30, compression=_compression(compression))
        self._mcap.start(profile="", library="snake-controller firmware_py.telemetry")
        # read once, together: the only wall-clock reading; every message time is derived from it
        self.start_wall_ns, self.clock_origin_s = time.time_ns(), float(clock_now())
        self._mcap.add_metadata(RUN_METADATA, {
            "start_wall_ns": str(self.start_wall_ns), "clock_origin_s": repr(self.clock_origin_s),
            "start_time_utc": time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(self.start_wall_ns / 1e9)) + "Z",
            **{str(k): str(v) for k, v in (metadata or {}).items()}})
        for topic in TOPIC_SCHEMAS:
            self._channel(topic)

    # ---- control-thread API -------------------------------------------------------------------------
    @property
    def degraded(self) -> bool:
        return self._degraded

    def add_tap(self, tap: MessageTap) -> None:
        """Hand every message written from now on to `tap` too (the live view), encoded once for both."""
        self._taps.append(tap)

    def write(self, topic: str, t_s: float, msg: dict) -> bool:
        """Queue one message; False if it was dropped (degraded/closed/unencodable). Never raises.
        The message is encoded here, so the caller may reuse or mutate `msg` afterwards. A tap still gets it
        after a disk failure: the live view outlives a full SD card."""
        if self._closed or (self._degraded and not self._taps):
            return False
        try:
            data = encode(msg)
            ns = self.wall_ns(t_s)
        except Exception as exc:  # noqa: BLE001 - a bad payload must not take the loop down; drop it, say so once
            self._warn_once("encode", "telemetry message dropped", topic=topic, error=repr(exc))
            return False
        for tap in self._taps:
            tap.offer(topic, ns, data)
        if self._degraded:
            return False
        self._queue.append((topic, ns, data))
        self.messages += 1
        if len(self._queue) > self._max_queued:  # disk writes stalled for many minutes: stop growing memory
            self._degrade(MemoryError(f"{len(self._queue)} messages unflushed"), "queue")
        return True

    def wall_ns(self, t_s: float) -> int:
        """Wall-clock nanoseconds of an instant on the injected clock (the start, for a non-finite one)."""
        if not math.isfinite(t_s):
            return self.start_wall_ns
        return max(0, self.start_wall_ns + round((t_s - self.clock_origin_s) * 1e9))

    # ---- flushing -----------------------------------------------------------------------------------
    def _channel(self, topic: str) -> int:
        name, schema = channel_schema(topic)
        sid = self._mcap.register_schema(name, SCHEMA_ENCODING, schema_bytes(schema))
        ch = self._mcap.register_channel(topic, MESSAGE_ENCODING, sid)
        self._channels[topic] = ch
        self._seq[ch] = 0
        return ch

    def _run(self) -> None:
        while not self._stop.wait(self.flush_period_s):
            self.flush()

    def flush(self, fsync: bool = False, _finish: bool = False) -> bool:
        """Move queued messages into one MCAP chunk, close it and hand the bytes to the OS. Called by the
        flusher thread every flush_period_s; may be called directly (e.g. on safe stop). False if degraded."""
        with self._lock:
            if self._degraded or self._file is None:
                return False
            try:
                q = self._queue
                for _ in range(len(q)):  # popleft, not a swap: an append racing with us is never lost
                    topic, ns, data = q.popleft()
                    ch = self._channels.get(topic) or self._channel(topic)
                    self._seq[ch] += 1
                    self._mcap.add_message(ch, ns, data, ns, self._seq[ch])
                if _finish:
                    self._mcap.finish()  # summary + footer: a fully indexed file
                else:
                    self._mcap.flush()  # ends the chunk in progress (mcap writes nothing if empty)
                mv = memoryview(self._sink.take())
                while mv:  # raw writes can be short
                    n = self._file.write(mv)
                    mv = mv[n:]
                    self.bytes_written += n
                now = time.monotonic()
                due = self.fsync_period_s is not None and now - self._last_fsync >= self.fsync_period_s
                if fsync or due:
                    self._last_fsync = now
                    os.fsync(self._file.fileno())
            except (OSError, ValueError, McapError) as exc:
                self._degrade(exc, "write")
                return False
            except Exception as exc:  # noqa: BLE001 - a bug in the flusher: degraded, reported, never raised
                self._degrade(exc, "flush (unexpected)")
                return False
        return True

    def close(self) -> None:
        """Write the summary/footer (indexed file), fsync, close. Idempotent; never raises."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        t = getattr(self, "_thread", None)
        if t is not None and t is not threading.current_thread():
            t.join(timeout=5.0)
        self.flush(fsync=True, _finish=True)
        self._close_file()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ---- failure handling ---------------------------------------------------------------------------
    def _degrade(self, exc: BaseException, where: str) -> None:
        if self._degraded:
            return
        self._degraded = True
        self._stop.set()
        self._queue.clear()  # free the memory; nothing more will be written
        _log.warning(
            "telemetry writing stopped; data already written is kept",
            path=self.path, stage=where, error=repr(exc), errno=getattr(exc, "errno", None),
            bytes_written=self.bytes_written,
            exc_info=None if isinstance(exc, (OSError, MemoryError)) else exc,  # a bug: its traceback too
        )
        # The file stays open until close(): closing it here could race a write blocked in the flusher.

    def _close_file(self) -> None:
        f, self._file = self._file, None
        if f is not None:
            try:
                f.close()
            except OSError:
                pass

    def _warn_once(self, key: str, text: str, **kw: Any) -> None:
        if key not in self._warned:
            self._warned.add(key)
            _log.warning(text, path=self.path, **kw)


def _compression(name: str) -> CompressionType:
    """'none' by default: lz4/zstd need an extra package (not a firmware dependency) and cost CPU."""
    name = (name or "none").lower()
    if name == "none":
        return CompressionType.NONE
    try:
        __import__({"lz4": "lz4.frame", "zstd": "zstandard"}[name])
    except (KeyError, ImportError):
        _log.warning("telemetry compression unavailable; writing uncompressed", compression=name)
        return CompressionType.NONE
    return CompressionType.LZ4 if name == "lz4" else CompressionType.ZSTD


# ---- reading ----------------------------------------------------------------------------------------
_TRUNCATION = (McapError, CRCValidationError, struct.error, EOFError, ValueError, UnicodeDecodeError)


def iter_telemetry(path: str | os.PathLike, topic: str | None = None) -> Iterator[tuple[str, float, dict]]:
    """Yield (topic, t_s, message) in file order. Complete files and files cut off at any byte (SIGKILL,
    power loss) both work: reading stops quietly at the first incomplete or corrupt record."""
    with open(Path(path), "rb") as f:
        reader = StreamReader(f, validate_crcs=True, record_size_limit=256 << 20)
        topics: dict[int, str] = {}
        start_ns, origin_s = 0, 0.0  # files without a `run` record: log times are run times
        try:
            for rec in reader.records:
                if isinstance(rec, Message):
                    name = topics.get(rec.channel_id, "")
                    if topic is None or name == topic:
                        try:
                            data = json.loads(rec.data)
                        except ValueError:
                            continue
                        yield name, origin_s + (rec.log_time - start_ns) / 1e9, data
                elif isinstance(rec, Channel):
                    topics[rec.id] = rec.topic
                elif isinstance(rec, Metadata) and rec.name == RUN_METADATA:
                    start_ns, origin_s = _run_origin(rec.metadata)
                elif isinstance(rec, (DataEnd, Footer)):
                    return  # the summary section only repeats schemas/channels
        except _TRUNCATION:
            return


def _run_origin(meta: dict[str, str]) -> tuple[int, float]:
    try:
        return int(meta["start_wall_ns"]), float(meta["clock_origin_s"])
    except (KeyError, ValueError):
        return 0, 0.0


def read_telemetry(path: str | os.PathLike, topic: str | None = None) -> list[dict]:
    """Decoded messages (the dicts given to write()) in order; all topics when topic is None."""
    return [m for _, _, m in iter_telemetry(path, topic)]


def _close_if_alive(ref: weakref.ref) -> None:
    """At interpreter exit: close a writer nobody closed (its footer makes the file indexed); gone: nothing."""
    writer = ref()
    if writer is not None:
        writer.close()

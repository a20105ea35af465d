"""structlog as JSON lines: to stdout (journald collects it under systemd) and to the run's events.jsonl.

Under systemd, journald gives every line of a stream the unit's one priority unless the line starts with a
syslog prefix such as `<3>` (SyslogLevelPrefix=, on by default). So when stdout is the journal (the
JOURNAL_STREAM variable names its device and inode), each line written there starts with its level's
priority, and `journalctl -u snake-controller -p err` shows the daemon's errors. events.jsonl stays plain.

Every line is flushed as written, so a killed daemon loses no event it had logged. A sink that fails
(disk full, closed pipe) is dropped with one warning on the others; logging never raises into the loop.
"""

from __future__ import annotations

import json
import os
import sys
import threading
import typing
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

import structlog

from firmware_py import strict_json

EVENTS_FILE = "events.jsonl"
# syslog priorities (sd-daemon.h, SD_ERR = 3 …) by structlog method name
SYSLOG_PRIORITY = {"critical": 2, "fatal": 2, "error": 3, "exception": 3, "failure": 3, "warning": 4, "warn": 4,
                   "info": 6, "msg": 6, "log": 6, "debug": 7}


def is_journal_stream(stream: typing.IO[str]) -> bool:
    """True when `stream` is the journald stream systemd connected us to (JOURNAL_STREAM=device:inode)."""
    expected = os.environ.get("JOURNAL_STREAM", "")
    try:
        dev, ino = (int(v) for v in expected.split(":"))
        st = os.fstat(stream.fileno())
    except (ValueError, OSError, AttributeError):  # unset or malformed, or a stream with no file descriptor
        return False
    return (st.st_dev, st.st_ino) == (dev, ino)


class _Sinks:
    """The set of open streams; module-global so loggers cached by structlog follow reconfiguration."""

    def __init__(self) -> None:
        self.lock = threading.Lock()  # the flusher thread logs too; keep lines whole
        self.streams: list[tuple[str, IO[str]]] = []
        self.owned: list[IO[str]] = []
        self.journal: set[int] = set()  # id() of the streams that are the journal: they get <priority> prefixes

    def emit(self, line: str, priority: int = SYSLOG_PRIORITY["info"]) -> None:
        with self.lock:
            broken = []
            for name, s in self.streams:
                try:
                    s.write((f"<{priority}>{line}" if id(s) in self.journal else line) + "\n")
                    s.flush()
                except (OSError, ValueError) as exc:  # ValueError: write to a closed file
                    broken.append((name, s, exc))
            for name, s, error in broken:
                self.streams.remove((name, s))
                note = json.dumps({"event": "log sink failed; dropped", "sink": name, "error": repr(error),
                                   "level": "warning", "logger": "telemetry"})
                for _, other in self.streams:
                    try:
                        other.write(note + "\n")
                        other.flush()
                    except (OSError, ValueError):
                        pass

    def reset(self) -> None:
        with self.lock:
            for f in self.owned:
                try:
                    f.close()
                except OSError:
                    pass
            self.owned.clear()
            self.streams.clear()
            self.journal.clear()


_SINKS = _Sinks()


class _TeeLogger:
    """structlog "logger": receives the rendered JSON string; the method called is the level."""

    def __getattr__(self, level: str) -> Callable[..., None]:
        if level not in SYSLOG_PRIORITY:
            raise AttributeError(level)
        priority = SYSLOG_PRIORITY[level]
        return lambda message: _SINKS.emit(message, priority)


def _factory(*_args: Any) -> _TeeLogger:
    return _TeeLogger()


def configure_logging(run_dir: str | os.PathLike | None = None, stream: IO[str] | None = sys.stdout,
                      level: str = "info") -> Path | None:
    """(Re)configure structlog. Returns the events.jsonl path, or None without a run dir (or if it cannot be
    opened: then one warning goes to `stream` and logging continues there)."""
    _SINKS.reset()
    if stream is not None:
        _SINKS.streams.append(("stream", stream))
        if is_journal_stream(stream):
            _SINKS.journal.add(id(stream))
    events_path = None
    if run_dir is not None:
        p = Path(getattr(run_dir, "path", run_dir)) / EVENTS_FILE
        try:
            f = open(p, "a", encoding="utf-8", buffering=1)  # noqa: SIM115 - lives until reconfigured
            _SINKS.streams.append((str(p), f))
            _SINKS.owned.append(f)
            events_path = p
        except OSError as exc:
            _SINKS.emit(json.dumps({"event": "events.jsonl not writable; logging to stdout only",
                                    "path": str(p), "error": repr(exc), "level": "warning"}))
    structlog.configure(
        processors=[
            structlog.contextvars.merge_contextvars,
            structlog.processors.add_log_level,
            structlog.processors.TimeStamper(fmt="iso", utc=True, key="ts"),  # logs only; never the loop clock
            structlog.processors.format_exc_info,
            structlog.processors.JSONRenderer(serializer=_strict_dumps, default=_json_default),
        ],
        wrapper_class=structlog.make_filtering_bound_logger(level),
        logger_factory=_factory,
        cache_logger_on_first_use=False,  # lets tests and a new run reconfigure the level
    )
    return events_path


def _strict_dumps(event: dict, **kw: Any) -> str:
    """JSON lines that are JSON: a NaN field (a fault's reading) becomes null."""
    return strict_json.dumps(event, **kw)


def _json_default(o: Any) -> Any:
    tolist = getattr(o, "tolist", None)
    return tolist() if tolist is not None else str(o)


def log_event(writer: Any, t_s: float, event: str, tick: int | None = None, **fields: Any) -> None:
    """One discrete event (e.g. a state transition): a structlog line and an /event telemetry message.
    Known keys (from_state, to_state, reason) are top-level; anything else goes under `detail`."""
    msg: dict[str, Any] = {"t_s": t_s, "event": event}
    if tick is not None:
        msg["tick"] = tick
    for k in ("from_state", "to_state", "reason"):
        if k in fields:
            msg[k] = fields.pop(k)
    if fields:
        msg["detail"] = fields
    structlog.get_logger("daemon").info(event, **{k: v for k, v in msg.items() if k != "event"})
    if writer is not None:
        writer.write("/event", t_s, msg)

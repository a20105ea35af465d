"""The daemon's end of the device supervisors' sink (firmware_py.devices.supervision.SupervisionSink): counts
of every fault condition seen (the summary's faults_seen), /fault records and log lines, each stamped with
the tick and state they happened in."""
from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from firmware_py.daemon.stages import traceback_text


@dataclass
class FaultLog:
    """Counts of every fault condition seen (kind → occurrences), and rate-limited reporting: the first
    occurrence of a kind and then at most one report per `report_every_s`, each with the count since."""

    report_every_s: float = 1.0
    seen: Counter = field(default_factory=Counter)
    _last_report_s: dict = field(default_factory=dict)
    _unreported: Counter = field(default_factory=Counter)

    def note(self, kind: str, t_s: float) -> int | None:
        """Count one; returns the number to report now (≥ 1), or None to stay quiet."""
        self.seen[kind] += 1
        self._unreported[kind] += 1
        last = self._last_report_s.get(kind, -math.inf)
        if t_s - last < self.report_every_s:
            return None
        self._last_report_s[kind] = t_s
        n, self._unreported[kind] = self._unreported[kind], 0
        return n


class FaultReport:
    def __init__(self, recorder: Any, log: Any, where: Callable[[], tuple[int, str]]) -> None:
        """`where()`: the current (tick index, state value)."""
        self.rec, self.log, self.where = recorder, log, where
        self.fault_log = FaultLog()

    @property
    def seen(self) -> Counter:
        return self.fault_log.seen

    def count(self, kind: str) -> None:
        self.fault_log.seen[kind] += 1
        counted = getattr(self.rec, "counted", None)  # the recorder acts on some (a lost fix: camera frames)
        if counted is not None:
            counted(kind)

    def note(self, t_s: float, kind: str, reason: str, **detail: Any) -> None:
        """Count a fault condition; report it (event + log line) at most once a second per kind."""
        n = self.fault_log.note(kind, t_s)
        if n is not None:
            self.event(t_s, "fault_seen", reason, kind=kind, count_since_last_report=n, **detail)

    def internal(self, t_s: float, stage: str, exc: BaseException) -> str:
        """A bug caught by the last line of defence: one event-log line with the stage and the traceback,
        then the /fault record. The log line goes first and the record may fail: the recorder may be the
        part that is broken. Returns the reason for the state transition."""
        tick, state = self.where()
        reason = f"{stage}: {type(exc).__name__}: {exc}"
        self.log.error("internal_fault", reason=reason, stage=stage, tick=tick, state=state, t_s=round(t_s, 4),
                       traceback=traceback_text(exc))
        report = getattr(self.rec, "fault", None)
        try:
            if report is not None:
                report({"t_s": t_s, "tick": tick, "event": "internal_fault", "state": state, "reason": reason,
                        "stage": stage, "traceback": traceback_text(exc)})
        except Exception as rec_exc:  # noqa: BLE001 - the log line above has it; the stop must go on
            self.log.error("internal_fault_not_recorded", error=f"{type(rec_exc).__name__}: {rec_exc}")
        return reason

    def event(self, t_s: float, event: str, reason: str, level: str = "warning", **detail: Any) -> None:
        tick, state = self.where()
        msg = {"t_s": t_s, "tick": tick, "event": event, "state": state, "reason": reason, **detail}
        report = getattr(self.rec, "fault", None)  # /fault topic; a bare recorder without it just logs
        if report is not None:
            report(msg)
        getattr(self.log, level)(event, reason=reason, t_s=round(t_s, 4), **detail)

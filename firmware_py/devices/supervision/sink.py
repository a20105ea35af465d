"""Where the device supervisors report: a small interface the daemon implements, so this package imports
nothing above it. Times are on the daemon's injected clock."""
from __future__ import annotations

from typing import Any, Protocol


class SupervisionSink(Protocol):
    def count(self, kind: str) -> None:
        """Count one occurrence of a fault condition (the run summary's faults_seen), without a report."""

    def note(self, t_s: float, kind: str, reason: str, **detail: Any) -> None:
        """Count one and report it (a /fault record and a log line), rate-limited per kind."""

    def event(self, t_s: float, event: str, reason: str, level: str = "warning", **detail: Any) -> None:
        """Report one event now: device_fault, device_recovered, fault_cleared, ..."""

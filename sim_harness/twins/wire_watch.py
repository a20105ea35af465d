"""What a protocol watcher counts as it reads a device's traffic without taking part in it (the HIL proxy's
watchers, twins/ax12a_wire.Ax12aWatcher and twins/maestro_wire.MaestroWatcher, read the bytes with the twins'
own framers)."""
from __future__ import annotations

import threading

import numpy as np

UNANSWERED_AFTER_S = 0.5  # an instruction with no status packet this long after it is counted unanswered


def percentile_ms(xs_s: list[float], q: float) -> float | None:
    """The q-th percentile of durations in seconds, in milliseconds; None for none."""
    return float(np.percentile(np.asarray(xs_s) * 1e3, q)) if xs_s else None


class Watcher:
    """Decodes one device's traffic. Subclasses: from_daemon / from_device, summary()."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.transactions = 0
        self.rtt_s: list[float] = []
        self.unanswered = 0
        self.malformed = 0
        self.error_flags: dict[str, int] = {}
        self.disagreements = 0

    def from_daemon(self, data: bytes, t_s: float) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def from_device(self, data: bytes, t_s: float) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def summary(self) -> dict:
        with self.lock:
            return self.base_summary()

    def _flag(self, names) -> None:
        for name in names:
            self.error_flags[name] = self.error_flags.get(name, 0) + 1

    def base_summary(self) -> dict:
        return {"transactions": self.transactions, "rtt_p50_ms": percentile_ms(self.rtt_s, 50),
                "rtt_p99_ms": percentile_ms(self.rtt_s, 99), "unanswered": self.unanswered,
                "malformed": self.malformed, "error_flags": dict(self.error_flags),
                "command_report_disagreements": self.disagreements}

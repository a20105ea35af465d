"""Tick compute-time statistics in constant memory: a run of ten hours must not grow a list of floats.

A histogram of 10 µs bins up to 200 ms gives percentiles exact to 10 µs; the max is kept exactly.
"""
from __future__ import annotations

from collections.abc import Callable

import numpy as np

BIN_MS = 0.01
N_BINS = 20_000  # 200 ms; anything slower lands in the last bin (the max still records it)


class TickTimes:
    def __init__(self) -> None:
        self.counts = np.zeros(N_BINS, dtype=np.int64)
        self.n = 0
        self.max_ms = 0.0

    def add(self, ms: float) -> None:
        self.counts[min(N_BINS - 1, max(0, int(ms / BIN_MS)))] += 1
        self.n += 1
        self.max_ms = max(self.max_ms, ms)

    def percentile(self, q: float) -> float:
        """The q-th percentile (ms), to the upper edge of its 10 µs bin; 0 before the first tick."""
        if self.n == 0:
            return 0.0
        rank = max(1, int(np.ceil(q / 100.0 * self.n)))
        idx = int(np.searchsorted(np.cumsum(self.counts), rank))
        return min((idx + 1) * BIN_MS, self.max_ms)


class TickPacer:
    """Fixed-rate ticks on absolute deadlines (start + k·period), so the rate never drifts with the time each
    tick takes; a tick that overran its slot moves the schedule on (skip, never burst to catch up).

    `wait()` sleeps until the next deadline and returns how late (ms) the caller then is against it: the
    tick-start jitter. `spin_s`: the last stretch before a deadline is waited out polling the clock, not
    sleeping, because a sleeping thread wakes a scheduler tick late now and then (0 = sleep all the way).
    """

    def __init__(self, period_s: float, now: Callable[[], float], sleep_until: Callable[[float], None],
                 spin_s: float = 0.0) -> None:
        self.period_s, self.now, self.sleep_until, self.spin_s = float(period_s), now, sleep_until, float(spin_s)
        self.next_s: float | None = None
        self.lateness = TickTimes()
        self.skipped = 0  # deadlines given up because a tick overran

    def start(self) -> None:
        self.next_s = self.now()

    def wait(self) -> float:
        """Call after each tick: sleeps to the next deadline; returns the lateness (ms) at wake-up."""
        if self.next_s is None:
            self.start()
        self.next_s += self.period_s
        now = self.now()
        if now > self.next_s:  # overran: this deadline is gone; start the next tick now
            self.skipped += 1
            self.next_s = now
            return 0.0
        if self.spin_s > 0.0:
            self.sleep_until(self.next_s - self.spin_s)
            while self.now() < self.next_s:
                pass
        else:
            self.sleep_until(self.next_s)
        late_ms = max(0.0, (self.now() - self.next_s) * 1e3)
        self.lateness.add(late_ms)
        return late_ms


class OverrunWatch:
    """Single late ticks are ridden out; a loop late on every tick for `fault_after_s` cannot keep the servo
    stream and must stop safely (before systemd's watchdog does)."""

    def __init__(self, fault_after_s: float):
        self.fault_after_s = fault_after_s
        self._late_since_s: float | None = None

    def fault_reason(self, t_s: float, deadline_missed: bool, compute_s: float, period_s: float) -> str | None:
        """Why the loop must stop, once every tick has been late for fault_after_s; else None."""
        late_s = self.late_for_s(t_s, deadline_missed)
        if late_s is None:
            return None
        return f"every tick over its {period_s * 1e3:.0f} ms period for {late_s:.2f} s (last {compute_s * 1e3:.1f} ms)"

    def late_for_s(self, t_s: float, deadline_missed: bool) -> float | None:
        """How long every tick has been late, when that has lasted fault_after_s; else None."""
        if not deadline_missed:
            self._late_since_s = None
            return None
        if self._late_since_s is None:
            self._late_since_s = t_s
        late_s = t_s - self._late_since_s
        return late_s if late_s + 1e-9 >= self.fault_after_s else None

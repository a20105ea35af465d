"""The compute scale: every stage's own compute stretched to K× its time, to stand for a slower computer.

`sim_harness run --compute-scale K` (also `make soak SOAK_SCALE=K` and the bench) asks for it; the daemon's tick
and the localisation worker stretch their stages with a ComputeStretch. The extra (K − 1)× is busy-waited, so the
CPU is really held, and the way the stage itself would hold it on a slower board:

- Python (the tick, the pose solve, the detector's crop arithmetic) holds the GIL while it runs, so its extra is
  spun in Python, holding the GIL (`spin_holding_gil`): another thread waits for it as it would on the board;
- C that releases the GIL (pupil-apriltags' detector through ctypes, OpenCV) is spun in hashlib, which releases
  the GIL for data over 2047 bytes (`spin_releasing_gil`): the CPU is held, the other threads run beside it.

A stage's own compute is the CPU time of its thread (time.thread_time), not its wall time: waiting for a
device (the pan's reply on the serial link, which a slower computer does not slow) is not stretched, nor is the
time the machine gave to other processes; the spin burns (K − 1)× that much CPU time. The deadline itself stays
a wall-clock matter (the daemon's perf counter).

K = 1 stretches nothing and costs one comparison per stage.
"""
from __future__ import annotations

import hashlib
import time
from collections.abc import Callable

_BLOCK = bytes(16_384)  # ~10 µs of sha256 here: short enough to end the spin on time, long enough to release the GIL


def spin_holding_gil(seconds: float, perf: Callable[[], float] = time.thread_time) -> None:
    """Busy-wait `seconds` of this thread's CPU time in Python: the CPU and the GIL held, as a stage of Python
    code would hold them."""
    until = perf() + seconds
    while perf() < until:
        pass


def spin_releasing_gil(seconds: float, perf: Callable[[], float] = time.thread_time) -> None:
    """Busy-wait `seconds` of this thread's CPU time in C with the GIL released (hashlib over 16 kB blocks): the
    CPU held, as a C call that releases the GIL would hold it; other Python threads run meanwhile."""
    until = perf() + seconds
    while perf() < until:
        hashlib.sha256(_BLOCK).digest()


class ComputeStretch:
    """Stretches each stage to K× its own compute: `start()` where the first stage begins, `mark()` at every
    stage boundary (the CPU time since the last mark is the stage's own; (K − 1)× it is spun, and the spin is not
    counted as the next stage's), `stop()` after the last stage. Marks outside start…stop do nothing. Used by
    one thread: thread_time is the calling thread's."""

    def __init__(self, scale: float, perf: Callable[[], float] = time.thread_time,
                 spin: Callable[[float], None] = spin_holding_gil):
        if not scale >= 1.0:  # NaN too
            raise ValueError(f"compute scale must be ≥ 1, got {scale!r}")
        self.scale, self.perf, self.spin = float(scale), perf, spin
        self._since: float | None = None
        self.spun_s = 0.0  # all the extra so far

    @property
    def active(self) -> bool:
        return self.scale > 1.0

    def start(self) -> None:
        if self.active:
            self._since = self.perf()

    def mark(self) -> None:
        if self._since is None:
            return
        extra = (self.scale - 1.0) * (self.perf() - self._since)
        self.stretch(extra / (self.scale - 1.0))
        self._since = self.perf()

    def stop(self) -> None:
        self.mark()
        self._since = None

    def stretch(self, own_s: float, spin: Callable[[float], None] | None = None) -> None:
        """Spin (K − 1)× `own_s`, a stage's own time measured by the caller (with `spin`, e.g. releasing the GIL)."""
        if not self.active or own_s <= 0.0:
            return
        extra = (self.scale - 1.0) * own_s
        (spin or self.spin)(extra)
        self.spun_s += extra

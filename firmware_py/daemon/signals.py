"""SIGTERM/SIGINT → a safe stop at the next tick (gait stopped, joints straight, pan centred, log closed).

The handler only sets a flag: the control loop itself moves to the safe state, so a signal never lands in
the middle of a serial write. A second signal changes nothing (already stopping, and ignored from then on).
faulthandler dumps every thread's stack on SIGABRT, which is how systemd's watchdog kills a hung loop: the
journal shows where.
"""
from __future__ import annotations

import faulthandler
import signal
import sys
from typing import Any


def install_stop_handlers(daemon: Any) -> None:
    def on_signal(signum: int, _frame: object) -> None:
        if daemon.stop_requested is None:
            daemon.request_stop(f"signal {signal.Signals(signum).name}")
        # Ignore further ones at the OS level: Python resets its own handlers to the default (terminate) when
        # the interpreter shuts down, and a second SIGTERM then would kill the process mid-exit. SIG_IGN stays.
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        signal.signal(signal.SIGINT, signal.SIG_IGN)

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    if not faulthandler.is_enabled():
        faulthandler.enable(file=sys.stderr, all_threads=True)

"""Keep the loop's memory resident: mlockall(MCL_CURRENT | MCL_FUTURE).

A page of the process that the kernel has reclaimed (file-backed code, or anonymous memory paged out by
proactive reclaim) is read back on the next touch — a major fault, tens to hundreds of ms, inside a tick.
Real-time daemons lock their memory for this; it needs CAP_IPC_LOCK or a large enough RLIMIT_MEMLOCK
(the systemd unit sets LimitMEMLOCK=infinity).
"""
from __future__ import annotations

import ctypes
import ctypes.util
import os

MCL_CURRENT, MCL_FUTURE = 1, 2


def lock_memory() -> str | None:
    """Lock every current and future page; None on success, else why not (the caller logs it)."""
    libc_name = ctypes.util.find_library("c")
    if libc_name is None:
        return "no C library found"
    libc = ctypes.CDLL(libc_name, use_errno=True)
    if libc.mlockall(MCL_CURRENT | MCL_FUTURE) != 0:
        err = ctypes.get_errno()
        return f"mlockall failed: {os.strerror(err)} (raise LimitMEMLOCK or run with CAP_IPC_LOCK)"
    return None

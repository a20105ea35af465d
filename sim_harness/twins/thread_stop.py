"""Stopping a worker thread that sleeps in select(): a flag it checks and a pipe it selects on, so it wakes at once.

Shared by the pty twins (twins/pty_twin.py) and the HIL proxy (hil/proxy.py): each selects on its own fds and on
`ThreadStop.fd`; `stop(thread)` sets the flag, writes the pipe and joins the thread (not from the thread itself).
"""
from __future__ import annotations

import os
import threading

JOIN_TIMEOUT_S = 2.0  # a worker that does not end within this is left behind (it is a daemon thread)


class ThreadStop:
    def __init__(self) -> None:
        self._event = threading.Event()
        self._read_fd, self._write_fd = os.pipe()

    @property
    def fd(self) -> int:
        """Select on it: readable once a stop is asked for."""
        return self._read_fd

    def requested(self) -> bool:
        return self._event.is_set()

    def wait(self, timeout_s: float) -> bool:
        """Sleep up to `timeout_s`, less if a stop is asked for; whether it was."""
        return self._event.wait(timeout_s)

    def request(self) -> None:
        self._event.set()
        try:
            os.write(self._write_fd, b"x")
        except OSError:
            pass  # closed already: nobody is waiting on it

    def stop(self, thread: threading.Thread | None, timeout_s: float = JOIN_TIMEOUT_S) -> None:
        """Ask `thread` to stop and wait for it (not when called from that thread: it is on its way out)."""
        self.request()
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=timeout_s)

    def close(self) -> None:
        """Close the pipe (idempotent); a thread still selecting on `fd` gets an error and ends."""
        for fd in (self._read_fd, self._write_fd):
            if fd >= 0:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._read_fd = self._write_fd = -1

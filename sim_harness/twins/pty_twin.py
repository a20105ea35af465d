"""A device twin on a pseudo-terminal: the real driver opens `port_path` as if it were the USB adapter.

Bytes from the driver are processed either by the twin's own thread (needed when the driver blocks waiting
for a reply, as the Dynamixel SDK does) or by `sync()` in the caller's thread. sync() exists for lock-step
simulation: after daemon.tick() the harness calls sync() and, when it returns, every byte the driver wrote
before the call has been decoded and applied, so targets read next are deterministic.

Why sync() can promise that: a write() to the pty slave has put its bytes in the master's buffer when it
returns, and a read() on the master that finds nothing pending first flushes the kernel's pending tty work
(n_tty_read → tty_buffer_flush_work), so "read until EAGAIN" under the processing lock drains everything
written so far. (Checked by tests/test_twins_pty.py.)
"""
from __future__ import annotations

import collections
import os
import random
import select
import termios
import threading
import time
import tty

from firmware_py.atomic_file import replace_symlink

from .thread_stop import ThreadStop


class PtyTwin:
    def __init__(self, name: str, link_path: str | None = None):
        self.name = name
        # A stable name for the port, like udev's /dev/serial/by-id/… link: with it the twin can be unplugged
        # and replugged (a new pty behind the same path), and the driver reconnects by reopening the path.
        self._link_path = link_path
        self._lock = threading.RLock()  # serialises byte processing between the thread and sync()
        self._thread: threading.Thread | None = None
        self._threaded = False
        self.bytes_received = 0
        self.unplugged = False
        # Fault: stop reading the port altogether (a stalled link); the driver's writes block once the
        # kernel's pty buffer (a few KiB) is full. Bytes stay queued and are processed when it is cleared.
        self.stall = False
        # Fault: each received byte has one random bit flipped with this probability (a noisy radio link).
        # Seeded, so a run is reproducible; the harness reseeds it from the config's seed.
        self.corrupt_rx_rate = 0.0
        self.rng = random.Random(0)
        self.bytes_corrupted = 0
        # Fault: every reply leaves this much later (a USB adapter's 16 ms latency timer, jitter), from a
        # delivery thread, so the twin goes on decoding meanwhile as the device would.
        self.reply_delay_s = 0.0
        self._delayed: collections.deque[tuple[float, bytes]] = collections.deque()
        self._delayed_cv = threading.Condition()
        self._delivery: threading.Thread | None = None
        self._open_pty()

    def _open_pty(self) -> None:
        self._master_fd, self._slave_fd = os.openpty()
        # Raw on the slave side from the start: no echo, no line editing, no CR/LF mangling, even in the window
        # before the driver opens the port and sets raw mode itself. The twin keeps its own slave fd open so
        # the pty survives the driver closing and reopening the port.
        tty.setraw(self._slave_fd)
        os.set_blocking(self._master_fd, False)
        self.tty_path = os.ttyname(self._slave_fd)
        if self._link_path is not None:
            replace_symlink(self._link_path, self.tty_path)
        self._stop = ThreadStop()  # a new one per pty: replug() starts a new thread

    @property
    def port_path(self) -> str:
        """What the driver opens: the stable link if there is one, else the pty slave (e.g. /dev/pts/5)."""
        return self._link_path if self._link_path is not None else self.tty_path

    # ------------------------------------------------------------------------------------------ lifecycle
    def start(self) -> PtyTwin:
        self._threaded = True
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name=f"twin-{self.name}", daemon=True)
            self._thread.start()
        return self

    def close(self) -> None:
        self._stop.stop(self._thread)
        with self._lock:
            for fd in (self._master_fd, self._slave_fd):
                if fd >= 0:
                    try:
                        os.close(fd)
                    except OSError:
                        pass
            self._master_fd = self._slave_fd = -1
            self._stop.close()

    def unplug(self) -> None:
        """Fault: the cable is pulled. The pty is hung up; the driver's reads and writes fail from now on, and
        the stable link (if any) disappears, so reopening the port fails until replug()."""
        self.unplugged = True
        if self._link_path is not None and os.path.lexists(self._link_path):
            os.unlink(self._link_path)
        self.close()

    def replug(self) -> None:
        """The cable is back: a new pty behind the same stable link (a driver must close and reopen the port,
        as after a real USB replug). A no-op unless unplugged."""
        if not self.unplugged:
            return
        with self._lock:
            self._thread = None
            self.on_replug()
            self._open_pty()
            self.unplugged = False
        if self._threaded:
            self.start()

    def on_replug(self) -> None:
        """Subclasses reset their wire-side parser state here (the bytes in flight were lost)."""

    def close_link(self) -> None:
        if self._link_path is not None and os.path.lexists(self._link_path):
            try:
                os.unlink(self._link_path)
            except OSError:
                pass

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    # ---------------------------------------------------------------------------------------------- bytes
    def sync(self, timeout_s: float = 1.0) -> None:
        """Return once every byte written by the driver before this call has been processed."""
        if not self._lock.acquire(timeout=timeout_s):
            raise TimeoutError(f"{self.name} twin: sync() could not take the processing lock in {timeout_s} s")
        try:
            self._pump()
        finally:
            self._lock.release()

    def _run(self) -> None:
        while not self._stop.requested():
            try:
                ready, _, _ = select.select([self._master_fd, self._stop.fd], [], [], 0.5)
            except (OSError, ValueError):
                return  # fds closed under us by close()
            if self._stop.requested():
                return
            if self.stall:
                self._stop.wait(0.05)
            elif ready:
                with self._lock:
                    self._pump()

    def _pump(self) -> None:
        """Read and process until nothing is pending. Caller holds the lock."""
        while self._master_fd >= 0 and not self.stall:
            try:
                data = os.read(self._master_fd, 4096)
            except BlockingIOError:
                return
            except OSError:
                return  # EIO: no slave open; nothing to read
            if not data:
                return
            self.bytes_received += len(data)
            if self.corrupt_rx_rate > 0.0:
                data = self._corrupt(data)
            self.on_bytes(data)

    def _corrupt(self, data: bytes) -> bytes:
        out = bytearray(data)
        for i in range(len(out)):
            if self.rng.random() < self.corrupt_rx_rate:
                out[i] ^= 1 << self.rng.randrange(8)
                self.bytes_corrupted += 1
        return bytes(out)

    def send(self, data: bytes) -> None:
        """Write a reply towards the driver. Dropped if the driver's input buffer is full (nobody reading)."""
        if self.reply_delay_s > 0.0:
            self._send_later(data, time.monotonic() + self.reply_delay_s)
            return
        self._write_master(data)

    def _send_later(self, data: bytes, due_s: float) -> None:
        with self._delayed_cv:
            self._delayed.append((due_s, data))
            if self._delivery is None:
                self._delivery = threading.Thread(target=self._deliver, name=f"twin-{self.name}-late", daemon=True)
                self._delivery.start()
            self._delayed_cv.notify()

    def _deliver(self) -> None:
        """Write delayed replies in order, each at its due time."""
        while True:
            with self._delayed_cv:
                while not self._delayed:
                    self._delayed_cv.wait()
                due_s, data = self._delayed[0]
                wait_s = due_s - time.monotonic()
                if wait_s > 0:
                    self._delayed_cv.wait(wait_s)
                    continue
                self._delayed.popleft()
            self._write_master(data)

    def _write_master(self, data: bytes) -> None:
        if self._master_fd < 0:
            return
        try:
            os.write(self._master_fd, data)
        except (BlockingIOError, OSError):
            pass

    def wire_baud(self) -> int | None:
        """The baud rate the driver set on the port (termios output speed), None if unknown."""
        try:
            speed = termios.tcgetattr(self._slave_fd)[5]
        except (termios.error, OSError):
            return None
        return _BAUD_BY_SPEED.get(speed)

    def on_bytes(self, data: bytes) -> None:  # pragma: no cover - abstract
        raise NotImplementedError


def _speed_table() -> dict[int, int]:
    table = {}
    for baud in (9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600, 1000000,
                 1152000, 1500000, 2000000, 2500000, 3000000, 3500000, 4000000):
        speed = getattr(termios, f"B{baud}", None)
        if speed is not None:
            table[speed] = baud
    return table


_BAUD_BY_SPEED = _speed_table()

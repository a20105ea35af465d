"""Hardware in the loop: a pass-through proxy between the daemon's serial port (a pty, as with the twins)
and a real device's serial port.

Every byte passes unchanged, both ways, as soon as it arrives (forwarded first, decoded after), so the
daemon meets the device's real timing. A watcher decodes both directions with the twins' protocol code and
keeps what the harness needs: what the daemon commanded, what the device reported, round-trip times, error
bits, and where command and report disagree (twins/ax12a_wire.Ax12aWatcher, twins/maestro_wire.MaestroWatcher,
beside the framers they read the wire with). This module is the byte pump.

If the device's port fails (USB unplugged), the proxy says so (`device_connected`, `disconnects`), drops
the daemon's bytes meanwhile (the daemon sees timeouts, as on a dead link) and reopens the port every
`reopen_period_s`.
"""
from __future__ import annotations

import os
import select
import threading
import time
import tty

import serial

from sim_harness.twins.thread_stop import ThreadStop
from sim_harness.twins.wire_watch import Watcher, percentile_ms


class SerialProxy:
    """The daemon opens `port_path` (a pty); the proxy opens `device_port` and passes bytes both ways."""

    def __init__(self, name: str, device_port: str, baud: int, watcher: Watcher, *, link_path: str | None = None,
                 reopen_period_s: float = 0.2):
        self.name = name
        self.device_port = device_port
        self.baud = baud
        self.watcher = watcher
        self.reopen_period_s = reopen_period_s
        self.device_connected = False
        self.disconnects = 0
        self.bytes_to_device = 0
        self.bytes_to_daemon = 0
        self.bytes_dropped = 0  # from the daemon while the device was gone
        self.forward_s: list[float] = []  # read → written, per chunk, both ways (the proxy's own share)
        self._master_fd, self._slave_fd = os.openpty()
        tty.setraw(self._slave_fd)  # raw from the start, before the daemon sets it up itself
        os.set_blocking(self._master_fd, False)
        self.tty_path = os.ttyname(self._slave_fd)
        self._link_path = link_path
        if link_path is not None:
            if os.path.lexists(link_path):
                os.unlink(link_path)
            os.symlink(self.tty_path, link_path)
        self._dev: serial.Serial | None = None
        self._next_reopen_s = 0.0
        self._open_device()  # the first open fails loudly: a wrong PORT should not start a run
        if self._dev is None:
            raise FileNotFoundError(f"hil {name}: cannot open {device_port}: {self.last_error}")
        self._stop = ThreadStop()
        self._thread = threading.Thread(target=self._run, name=f"hil-{name}", daemon=True)
        self._thread.start()

    @property
    def port_path(self) -> str:
        return self._link_path or self.tty_path

    def _open_device(self) -> None:
        try:
            self._dev = serial.Serial(self.device_port, baudrate=self.baud, timeout=0, write_timeout=0.5)
            self.device_connected = True
            self.last_error = ""
        except (serial.SerialException, OSError) as exc:
            self._dev, self.last_error = None, str(exc)
            self._next_reopen_s = time.monotonic() + self.reopen_period_s

    def _lose_device(self, exc: BaseException) -> None:
        self.last_error = str(exc)
        if self._dev is not None:
            try:
                self._dev.close()
            except (serial.SerialException, OSError):
                pass
        self._dev = None
        self.device_connected = False
        self.disconnects += 1
        self._next_reopen_s = time.monotonic() + self.reopen_period_s

    def _run(self) -> None:
        while not self._stop.requested():
            dev_fd = self._dev.fileno() if self._dev is not None else None
            fds = [self._master_fd, self._stop.fd] + ([dev_fd] if dev_fd is not None else [])
            try:
                ready, _, _ = select.select(fds, [], [], self.reopen_period_s)
            except (OSError, ValueError):
                return
            if self._stop.requested():
                return
            if dev_fd is not None and dev_fd in ready:
                self._device_to_daemon(dev_fd)
            if self._master_fd in ready:
                self._daemon_to_device()
            if self._dev is None and time.monotonic() >= self._next_reopen_s:
                self._open_device()

    def _daemon_to_device(self) -> None:
        try:
            data = os.read(self._master_fd, 4096)
        except (BlockingIOError, OSError):
            return
        t_s = time.perf_counter()
        if self._dev is None:
            self.bytes_dropped += len(data)
            return
        try:
            self._dev.write(data)
        except (serial.SerialException, OSError) as exc:
            self._lose_device(exc)
            return
        self.forward_s.append(time.perf_counter() - t_s)
        self.bytes_to_device += len(data)
        self.watcher.from_daemon(data, t_s)

    def _device_to_daemon(self, dev_fd: int) -> None:
        try:
            data = os.read(dev_fd, 4096)
        except BlockingIOError:
            return
        except OSError as exc:  # EIO: the device's port hung up
            self._lose_device(exc)
            return
        if not data:
            self._lose_device(EOFError("end of file"))
            return
        t_s = time.perf_counter()
        try:
            os.write(self._master_fd, data)
        except OSError:
            pass  # nobody reading on the daemon's side
        self.forward_s.append(time.perf_counter() - t_s)
        self.bytes_to_daemon += len(data)
        self.watcher.from_device(data, t_s)

    def tick_record(self) -> dict:
        """The per-tick /hil telemetry: counters and the latest round trip (no percentiles: cheap every tick)."""
        w = self.watcher
        with w.lock:
            last_ms = w.rtt_s[-1] * 1e3 if w.rtt_s else None
            return {"transactions": w.transactions, "last_rtt_ms": last_ms, "unanswered": w.unanswered,
                    "error_flags": dict(w.error_flags), "command_report_disagreements": w.disagreements,
                    "device_connected": self.device_connected, "disconnects": self.disconnects}

    def summary(self) -> dict:
        return {"device_port": self.device_port, **self.watcher.summary(), "disconnects": self.disconnects,
                "device_connected": self.device_connected, "bytes_to_device": self.bytes_to_device,
                "bytes_to_daemon": self.bytes_to_daemon, "bytes_dropped": self.bytes_dropped,
                "forward_p99_ms": percentile_ms(self.forward_s, 99)}

    def close(self) -> None:
        self._stop.stop(self._thread)
        if self._dev is not None:
            try:
                self._dev.close()
            except (serial.SerialException, OSError):
                pass
        for fd in (self._master_fd, self._slave_fd):
            try:
                os.close(fd)
            except OSError:
                pass
        self._stop.close()
        if self._link_path is not None and os.path.lexists(self._link_path):
            os.unlink(self._link_path)

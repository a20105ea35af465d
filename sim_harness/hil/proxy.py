"""Hardware in the loop: a pass-through proxy between the daemon's serial port (a pty, as with the twins)
and a real device's serial port.

Every byte passes unchanged, both ways, as soon as it arrives (forwarded first, decoded after), so the
daemon meets the device's real timing. A watcher decodes both directions with the twins' protocol code
(Protocol1Framer, MaestroCommandParser) and keeps what the harness needs: what the daemon commanded, what
the device reported, round-trip times, error bits, and where command and report disagree.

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
from collections import deque

import numpy as np
import serial

from firmware_py.devices.dynamixel import ax12a_table as ax
from firmware_py.devices.dynamixel.pan_mount import PanCalibration
from firmware_py.devices.maestro import protocol as mp
from firmware_py.devices.maestro.channels import JointCalibration
from sim_harness.twins.ax12a_twin import BROADCAST_ID, INST_READ, INST_WRITE, Protocol1Framer, checksum
from sim_harness.twins.maestro_wire import MaestroCommandParser

T = ax.CONTROL_TABLE
UNANSWERED_AFTER_S = 0.5  # an instruction with no status packet this long after it is counted unanswered


def _percentile_ms(xs_s: list[float], q: float) -> float | None:
    return float(np.percentile(np.asarray(xs_s) * 1e3, q)) if xs_s else None


class Watcher:
    """Decodes one device's traffic. Subclasses: from_daemon / from_device, summary()."""

    def __init__(self):
        self.lock = threading.Lock()
        self.transactions = 0
        self.rtt_s: list[float] = []
        self.unanswered = 0
        self.malformed = 0
        self.error_flags: dict[str, int] = {}
        self.disagreements = 0

    def _flag(self, names) -> None:
        for name in names:
            self.error_flags[name] = self.error_flags.get(name, 0) + 1

    def base_summary(self) -> dict:
        return {"transactions": self.transactions, "rtt_p50_ms": _percentile_ms(self.rtt_s, 50),
                "rtt_p99_ms": _percentile_ms(self.rtt_s, 99), "unanswered": self.unanswered,
                "malformed": self.malformed, "error_flags": dict(self.error_flags),
                "command_report_disagreements": self.disagreements}


class Ax12aWatcher(Watcher):
    """Protocol 1.0 both ways: instructions from the daemon, status packets from the servo, paired in order."""

    def __init__(self, servo_id: int, calibration: PanCalibration):
        super().__init__()
        self.servo_id = servo_id
        self.calibration = calibration
        self._tx, self._rx = Protocol1Framer(), Protocol1Framer()
        self._pending: deque[tuple[float, int, bytes]] = deque()  # (sent at, instruction, params)
        self.goal_ticks: int | None = None
        self.present_ticks: int | None = None
        self.torque_enable: int | None = None
        self.torque_limit: int | None = None
        self.goal_vs_present_rad: list[float] = []

    @property
    def present_angle_rad(self) -> float | None:
        return None if self.present_ticks is None else self.calibration.ticks_to_angle(self.present_ticks)

    @property
    def goal_angle_rad(self) -> float | None:
        return None if self.goal_ticks is None else self.calibration.ticks_to_angle(self.goal_ticks)

    def from_daemon(self, data: bytes, t_s: float) -> None:
        with self.lock:
            self._expire(t_s)
            for packet in self._tx.feed(data, t_s):
                if checksum(packet[2:-1]) != packet[-1]:
                    self.malformed += 1
                    continue
                servo_id, instruction, params = packet[2], packet[4], packet[5:-1]
                if instruction == INST_WRITE and len(params) >= 2 and servo_id in (self.servo_id, BROADCAST_ID):
                    self._apply_write(params[0], params[1:])
                if servo_id == self.servo_id:  # unicast: answered at status return level 2
                    self._pending.append((t_s, instruction, bytes(params)))

    def from_device(self, data: bytes, t_s: float) -> None:
        with self.lock:
            for packet in self._rx.feed(data, t_s):
                if checksum(packet[2:-1]) != packet[-1] or not self._pending:
                    self.malformed += 1
                    continue
                sent_s, instruction, params = self._pending.popleft()
                self.transactions += 1
                self.rtt_s.append(t_s - sent_s)
                error, reply = packet[4], packet[5:-1]
                if error:
                    self._flag(ax.decode_error_bits(error))
                if instruction == INST_READ and len(params) == 2 and len(reply) == params[1]:
                    self._apply_read(params[0], reply)

    def _expire(self, t_s: float) -> None:
        while self._pending and t_s - self._pending[0][0] > UNANSWERED_AFTER_S:
            self._pending.popleft()
            self.unanswered += 1

    def _field(self, name: str, address: int, data: bytes) -> int | None:
        f = T[name]
        at = f.address - address
        if at < 0 or at + f.size_bytes > len(data):
            return None
        return int.from_bytes(data[at:at + f.size_bytes], "little")

    def _apply_write(self, address: int, data: bytes) -> None:
        for name in ("goal_position", "torque_enable", "torque_limit"):
            value = self._field(name, address, data)
            if value is not None:
                setattr(self, {"goal_position": "goal_ticks"}.get(name, name), value)

    def _apply_read(self, address: int, data: bytes) -> None:
        present = self._field("present_position", address, data)
        if present is not None:
            self.present_ticks = present
            if self.goal_ticks is not None:
                self.goal_vs_present_rad.append(abs(self.calibration.ticks_to_angle(self.goal_ticks)
                                                    - self.calibration.ticks_to_angle(present)))

    def summary(self) -> dict:
        with self.lock:
            out = self.base_summary()
            g = self.goal_vs_present_rad
            out["goal_vs_present_p50_rad"] = float(np.percentile(g, 50)) if g else None
            out["goal_vs_present_p95_rad"] = float(np.percentile(g, 95)) if g else None
            return out


class MaestroWatcher(Watcher):
    """Maestro commands from the daemon (the twin's parser), query replies from the board."""

    def __init__(self, n_channels: int = 24, crc_enabled: bool = False):
        super().__init__()
        self._parser = MaestroCommandParser(crc_enabled=crc_enabled)
        self.targets_quarter_us = [0] * n_channels
        self.reported_quarter_us: list[int | None] = [None] * n_channels  # the last Get Position reply
        self._pending: deque[tuple[float, int, int]] = deque()  # (sent at, command, channel)
        self._reply = bytearray()

    def from_daemon(self, data: bytes, t_s: float) -> None:
        with self.lock:
            self._expire(t_s)
            for event in self._parser.feed(data):
                if event.kind != "command":
                    self.malformed += 1
                elif event.command == mp.SET_TARGET:
                    self._target(event.data[0], mp.decode_7bit_pair(event.data[1], event.data[2]))
                elif event.command == mp.SET_MULTIPLE_TARGETS:
                    count, first = event.data[0], event.data[1]
                    for i in range(count):
                        self._target(first + i, mp.decode_7bit_pair(event.data[2 + 2 * i], event.data[3 + 2 * i]))
                elif event.command in mp.REPLY_BYTES:
                    channel = event.data[0] if event.command == mp.GET_POSITION else -1
                    self._pending.append((t_s, event.command, channel))

    def _target(self, channel: int, quarter_us: int) -> None:
        if channel < len(self.targets_quarter_us):
            self.targets_quarter_us[channel] = quarter_us
            self.reported_quarter_us[channel] = None  # a new command: the last report no longer applies

    def from_device(self, data: bytes, t_s: float) -> None:
        with self.lock:
            self._reply += data
            while self._pending and len(self._reply) >= mp.REPLY_BYTES[self._pending[0][1]]:
                sent_s, command, channel = self._pending.popleft()
                n = mp.REPLY_BYTES[command]
                reply, self._reply = bytes(self._reply[:n]), self._reply[n:]
                self.transactions += 1
                self.rtt_s.append(t_s - sent_s)
                if command == mp.GET_ERRORS:
                    self._flag(mp.decode_errors(mp.decode_u16_reply(reply)))
                elif command == mp.GET_POSITION and channel < len(self.targets_quarter_us):
                    self._report(channel, mp.decode_u16_reply(reply))
            if not self._pending and self._reply:
                self.malformed += len(self._reply)  # bytes nobody asked for
                self._reply.clear()

    def _report(self, channel: int, quarter_us: int) -> None:
        self.reported_quarter_us[channel] = quarter_us
        if abs(quarter_us - self.targets_quarter_us[channel]) > mp.QUARTER_US_PER_US:  # > 1 µs: clamped?
            self.disagreements += 1

    def _expire(self, t_s: float) -> None:
        while self._pending and t_s - self._pending[0][0] > UNANSWERED_AFTER_S:
            self._pending.popleft()
            self.unanswered += 1
            self._reply.clear()

    def angles_rad(self, calibrations: list[JointCalibration]) -> np.ndarray:
        """Per joint: the board's reported position where the daemon polled it since the last command, else
        the command; NaN for a channel not pulsing."""
        with self.lock:
            out = np.full(len(calibrations), np.nan)
            for i, cal in enumerate(calibrations):
                reported = self.reported_quarter_us[cal.channel]
                q = self.targets_quarter_us[cal.channel] if reported is None else reported
                if q > 0:
                    out[i] = cal.angle_rad(q / mp.QUARTER_US_PER_US)
            return out

    def summary(self) -> dict:
        with self.lock:
            return self.base_summary()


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
        self._wake_r, self._wake_w = os.pipe()
        self._stop = threading.Event()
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
        while not self._stop.is_set():
            dev_fd = self._dev.fileno() if self._dev is not None else None
            fds = [self._master_fd, self._wake_r] + ([dev_fd] if dev_fd is not None else [])
            try:
                ready, _, _ = select.select(fds, [], [], self.reopen_period_s)
            except (OSError, ValueError):
                return
            if self._stop.is_set():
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
                "forward_p99_ms": _percentile_ms(self.forward_s, 99)}

    def close(self) -> None:
        self._stop.set()
        try:
            os.write(self._wake_w, b"x")
        except OSError:
            pass
        self._thread.join(timeout=2.0)
        if self._dev is not None:
            try:
                self._dev.close()
            except (serial.SerialException, OSError):
                pass
        for fd in (self._master_fd, self._slave_fd, self._wake_r, self._wake_w):
            try:
                os.close(fd)
            except OSError:
                pass
        if self._link_path is not None and os.path.lexists(self._link_path):
            os.unlink(self._link_path)

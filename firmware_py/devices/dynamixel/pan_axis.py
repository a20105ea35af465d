"""AX-12A pan axis through dynamixel-sdk, Protocol 1.0.

Every transaction is one instruction and (status return level 2) one status packet, so the servo's error
bits are checked on every call; the SDK's result codes and error byte become typed errors here and nowhere
else. One exception, for the loop's latency: the goal write (every tick) does not wait for its status
packet, which is drained before the next transaction; the angle read that follows each tick carries the
servo's error bits anyway.
"""
from __future__ import annotations

import math
import select
import threading
import time

import dynamixel_sdk as dxl

from ..base import (
    DeviceConfigError,
    DeviceDisconnected,
    DeviceError,
    DeviceNotFound,
    DeviceNotOpen,
    DeviceTimeout,
    LimitError,
    ModelMismatch,
    PanAxis,
    PanStatus,
    ProtocolError,
    ServoStatusError,
)
from ..serial_port import PORT_ERRORS, set_low_latency
from . import ax12a_table as ax
from .calibration import PanCalibration

T = ax.CONTROL_TABLE
_STATUS_PACKET_BYTES = 6  # FF FF id length error checksum: the status packet of a write


class WaitingPortHandler(dxl.PortHandler):
    """The SDK's PortHandler with two changes, both for a small shared CPU:

    - reads sleep in select() until bytes arrive or the reply deadline passes, instead of spinning on a
      zero-timeout read (the stock loop burns a core and, in the sim, starves the twin's thread);
    - the reply deadline is our `reply_timeout_s` (plus wire time) on the monotonic clock, instead of the
      stock 34 ms tuned for a 16 ms FTDI latency timer, on the wall clock.
    """

    def __init__(self, port_name: str, reply_timeout_s: float):
        super().__init__(port_name)
        self.reply_timeout_ms = reply_timeout_s * 1000.0

    def getCurrentTime(self) -> float:
        return time.monotonic() * 1000.0

    def setPacketTimeout(self, packet_length: int) -> None:
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = self.tx_time_per_byte * packet_length + self.reply_timeout_ms

    def readPort(self, length: int) -> bytes:
        if self.ser.in_waiting == 0:
            remaining_ms = self.packet_timeout - self.getTimeSinceStart()
            if remaining_ms > 0:
                select.select([self.ser.fileno()], [], [], remaining_ms / 1000.0)
        return self.ser.read(length)


class Ax12aPanAxis(PanAxis):
    """The camera pan axis. Angles in radians in the head frame (0 = straight ahead, + = counter-clockwise)."""

    def __init__(self, port: str, *, baud: int = 1_000_000, servo_id: int = 1,
                 calibration: PanCalibration | None = None,
                 min_angle_rad: float = -math.radians(140.0), max_angle_rad: float = math.radians(140.0),
                 reply_timeout_s: float = 0.02):
        if not min_angle_rad < max_angle_rad:
            raise ValueError(f"pan axis: min_angle_rad {min_angle_rad} must be below max_angle_rad {max_angle_rad}")
        calibration = calibration or PanCalibration()
        ends_ticks = sorted(calibration.angle_to_ticks(a) for a in (min_angle_rad, max_angle_rad))
        if ends_ticks[0] < 0 or ends_ticks[1] > ax.POSITION_MAX_TICKS:
            raise ValueError(f"pan axis: limits [{min_angle_rad:.3f}, {max_angle_rad:.3f}] rad map to ticks "
                             f"{ends_ticks[0]:.1f}..{ends_ticks[1]:.1f}, outside 0..{ax.POSITION_MAX_TICKS}")
        self.port = port
        self.baud = baud
        self.servo_id = servo_id
        self.calibration = calibration
        self.min_angle_rad = min_angle_rad
        self.max_angle_rad = max_angle_rad
        self.reply_timeout_s = reply_timeout_s
        # Angle limits in the servo, rounded outward so a goal at the pan limit is never an angle-limit error.
        self.cw_limit_ticks = max(0, math.floor(ends_ticks[0]))
        self.ccw_limit_ticks = min(ax.POSITION_MAX_TICKS, math.ceil(ends_ticks[1]))
        self.low_latency = False  # whether the ASYNC_LOW_LATENCY ioctl took (False on a pty)
        self._port: WaitingPortHandler | None = None
        self._packet = dxl.PacketHandler(1.0)
        self._lock = threading.Lock()  # one transaction at a time (telemetry may read from another thread)
        self._status_unread = False  # a write's status packet is still on its way (see _drain_status)

    @property
    def name(self) -> str:
        return f"AX-12A id {self.servo_id} on {self.port}"

    # ------------------------------------------------------------------------------------------ lifecycle
    def open(self) -> None:
        port = WaitingPortHandler(self.port, self.reply_timeout_s)
        port.baudrate = self.baud
        try:
            ok = port.openPort()
        except PORT_ERRORS as exc:
            raise DeviceNotFound(f"{self.name}: cannot open port: {exc}") from exc
        if not ok:
            raise DeviceConfigError(f"{self.name}: baud {self.baud} not supported by the SDK")
        self._port = port
        try:
            self.low_latency = set_low_latency(port.ser.fileno())
            model, result, error = self._locked(self._packet.ping, self.servo_id)
            if result == dxl.COMM_RX_TIMEOUT:
                raise DeviceNotFound(f"{self.name}: no answer to PING at {self.baud} bps")
            self._check(result, error, "ping")
            if model != ax.AX12A_MODEL_NUMBER:
                raise ModelMismatch(f"{self.name}: model number {model}, expected {ax.AX12A_MODEL_NUMBER} (AX-12A)")
            self._configure()
        except BaseException:
            self.close()
            raise

    def _configure(self) -> None:
        # EEPROM values are written only when they differ: EEPROM has limited write cycles and open() runs
        # at every daemon start.
        wanted = {"return_delay_time": 0,  # answer at once: the default 250 (= 500 µs) is pure latency
                  "status_return_level": ax.STATUS_RETURN_ALL,  # acknowledge writes, so errors surface
                  "cw_angle_limit": self.cw_limit_ticks,
                  "ccw_angle_limit": self.ccw_limit_ticks}
        for field, value in wanted.items():
            if self._read_field(field) != value:
                self._write_field(field, value)

    def close(self) -> None:
        port, self._port = self._port, None
        if port is not None and port.ser is not None:
            try:
                port.closePort()
            except PORT_ERRORS:
                pass  # already gone (unplugged); nothing to release

    # -------------------------------------------------------------------------------------------- commands
    def set_goal(self, angle_rad: float, speed_rad_s: float | None = None) -> None:
        if not (self.min_angle_rad <= angle_rad <= self.max_angle_rad):  # also refuses NaN
            raise LimitError(f"{self.name}: goal {angle_rad!r} rad outside pan limits "
                             f"[{self.min_angle_rad:.4f}, {self.max_angle_rad:.4f}] rad")
        goal_ticks = min(max(round(self.calibration.angle_to_ticks(angle_rad)), self.cw_limit_ticks),
                         self.ccw_limit_ticks)
        if speed_rad_s is None:
            speed_units = 0  # 0 = no speed control, the servo's maximum
        else:
            if not speed_rad_s > 0:
                raise LimitError(f"{self.name}: speed {speed_rad_s!r} rad/s must be > 0 (None = maximum)")
            # At least 1: a small speed must never round to 0, which would mean full speed.
            speed_units = min(max(1, round(speed_rad_s / ax.SPEED_RAD_S_PER_UNIT)), ax.SPEED_MAX_UNITS)
        # Goal position (30) and moving speed (32) are adjacent: one 4-byte write, sent without waiting for its
        # status packet (a bus round trip less per tick, ~0.2–1 ms): see the module docstring
        self._write(T["goal_position"].address, _u16(goal_ticks) + _u16(speed_units), wait_for_status=False)

    def torque(self, on: bool) -> None:
        self._write_field("torque_enable", 1 if on else 0)

    def read_angle(self) -> float:
        return self.calibration.ticks_to_angle(self._read_field("present_position"))

    def read_status(self) -> PanStatus:
        start = T["present_position"].address
        end = T["present_temperature"].address + 1
        data = self._read(start, end - start)  # position, speed, load, voltage, temperature in one READ

        def u16(name: str) -> int:
            at = T[name].address - start
            return data[at] | data[at + 1] << 8

        load_units = ax.signed_from_direction_bit(u16("present_load"))
        return PanStatus(
            angle_rad=self.calibration.ticks_to_angle(u16("present_position")),
            load=self.calibration.direction * load_units / ax.LOAD_MAX_UNITS,
            voltage_v=data[T["present_voltage"].address - start] * ax.VOLTAGE_V_PER_UNIT,
            temperature_c=float(data[T["present_temperature"].address - start]),
        )

    # ---------------------------------------------------------------------------------------- transactions
    def _read_field(self, field: str) -> int:
        data = self._read(T[field].address, T[field].size_bytes)
        return int.from_bytes(bytes(data), "little")

    def _write_field(self, field: str, value: int) -> None:
        self._write(T[field].address, list(int(value).to_bytes(T[field].size_bytes, "little")))

    def _read(self, address: int, length: int) -> list[int]:
        data, result, error = self._locked(self._packet.readTxRx, self.servo_id, address, length)
        self._check(result, error, f"read {length} B at {address}")
        if len(data) != length:
            raise ProtocolError(f"{self.name}: read at {address} returned {len(data)} B, expected {length}")
        return data

    def _write(self, address: int, data: list[int], wait_for_status: bool = True) -> None:
        if wait_for_status:
            result, error = self._locked(self._packet.writeTxRx, self.servo_id, address, len(data), data)
            self._check(result, error, f"write {len(data)} B at {address}")
            return
        result = self._locked(self._packet.writeTxOnly, self.servo_id, address, len(data), data)
        self._check(result, 0, f"write {len(data)} B at {address}")
        self._status_unread = True

    def _drain_status(self, port) -> None:
        """Read away the status packet of a write that did not wait for it (6 bytes), so the next reply parsed
        is the next transaction's: wait for it at most one reply timeout, then drop whatever came."""
        self._status_unread = False
        deadline = time.monotonic() + self.reply_timeout_s
        while port.ser.in_waiting < _STATUS_PACKET_BYTES:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                break
            select.select([port.ser.fileno()], [], [], remaining)
        port.ser.reset_input_buffer()

    def _locked(self, fn, *args):
        port = self._port
        if port is None:
            raise DeviceNotOpen(f"{self.name}: not open")
        with self._lock:
            try:
                if self._status_unread:
                    self._drain_status(port)
                return fn(port, *args)
            except PORT_ERRORS as exc:
                port.is_using = False  # the SDK leaves its busy flag set when pyserial raises mid-packet
                raise DeviceDisconnected(f"{self.name}: port failed: {exc}") from exc

    def _check(self, result: int, error: int, what: str) -> None:
        if result == dxl.COMM_SUCCESS:
            if error:
                raise ServoStatusError(self.name, error, ax.decode_error_bits(error))
            return
        text = self._packet.getTxRxResult(result)
        if result == dxl.COMM_RX_TIMEOUT:
            raise DeviceTimeout(f"{self.name}: {what}: no status packet within {self.reply_timeout_s * 1e3:.0f} ms")
        if result == dxl.COMM_RX_CORRUPT:
            raise ProtocolError(f"{self.name}: {what}: {text}")
        raise DeviceError(f"{self.name}: {what}: {text}")


def _u16(value: int) -> list[int]:
    return [value & 0xFF, (value >> 8) & 0xFF]

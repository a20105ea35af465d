"""AX-12A pan axis through dynamixel-sdk, Protocol 1.0.

Every transaction is one instruction and (status return level 2) one status packet, so the servo's error
bits are checked on every call; the SDK's result codes and error byte become typed errors here and nowhere
else. One exception, for the loop's latency: the goal write (every tick) does not wait for its status
packet; the angle read that follows each tick carries the servo's error bits anyway.

A status packet carries no instruction code, so a late one (a 16 ms FTDI latency timer, jitter) could be
taken for the answer to the next instruction; the SDK would then hand back the wrong bytes (a 1-byte read
returns the stale packet's checksum). So each instruction clears the input first, and each reply is checked
against the instruction it answers (the servo's id, and the length: 2 for a write, 2 + n for an n-byte
read); a packet that does not fit is dropped and the wait goes on until the deadline. Where the low-latency
mode could not be set, the reply timeout is lengthened by `latency_allowance_s`.
"""
from __future__ import annotations

import math
import select
import threading
import time
from typing import Any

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
from .pan_mount import PanCalibration

T = ax.CONTROL_TABLE
_STATUS_PACKET_BYTES = 6  # FF FF id length error checksum: the status packet of a write
_INST_PING, _INST_READ, _INST_WRITE = 1, 2, 3
# An FTDI adapter whose latency timer is not lowered holds a reply for up to 16 ms; twice that covers the
# instruction's and the reply's trip. Added to the reply timeout when ASYNC_LOW_LATENCY could not be set.
DEFAULT_LATENCY_ALLOWANCE_S = 0.032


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

    fatal_flags = ax.FATAL_ERROR_FLAGS
    torque_off_flags = ax.TORQUE_OFF_ERROR_FLAGS

    def __init__(self, port: str, *, baud: int = 1_000_000, servo_id: int = 1,
                 calibration: PanCalibration | None = None,
                 min_angle_rad: float = -math.radians(140.0), max_angle_rad: float = math.radians(140.0),
                 reply_timeout_s: float = 0.02, latency_allowance_s: float = DEFAULT_LATENCY_ALLOWANCE_S):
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
        self.latency_allowance_s = latency_allowance_s
        # Angle limits in the servo, rounded outward so a goal at the pan limit is never an angle-limit error.
        self.cw_limit_ticks = max(0, math.floor(ends_ticks[0]))
        self.ccw_limit_ticks = min(ax.POSITION_MAX_TICKS, math.ceil(ends_ticks[1]))
        self.low_latency = False  # whether the ASYNC_LOW_LATENCY ioctl took (False on a pty)
        self._port: WaitingPortHandler | None = None
        self._packet = dxl.PacketHandler(1.0)
        self._lock = threading.Lock()  # one transaction at a time (telemetry may read from another thread)
        self._status_unread = False  # a write's status packet is still on its way (see _drain_status)
        self.max_torque_units = ax.CONTROL_TABLE["max_torque"].default  # read at open(); Torque Limit's restore value
        self.stale_replies_dropped = 0  # status packets that did not answer the instruction they followed
        self.status_return_level_at_open: int | None = None  # None = READ unanswered (level 0)

    @property
    def name(self) -> str:
        return f"AX-12A id {self.servo_id} on {self.port}"

    # ------------------------------------------------------------------------------------------ lifecycle
    @property
    def effective_reply_timeout_s(self) -> float:
        """The reply timeout in use: lengthened where the adapter's latency timer could not be lowered."""
        return self.reply_timeout_s + (0.0 if self.low_latency else self.latency_allowance_s)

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
            port.reply_timeout_ms = self.effective_reply_timeout_s * 1000.0
            try:
                self._transact(_INST_PING, [], reply_params=0, what="ping")  # answered at every status level
            except DeviceTimeout as exc:
                raise DeviceNotFound(f"{self.name}: no answer to PING at {self.baud} bps") from exc
            self._bring_up_status_return_level()
            model = self._read_field("model_number")
            if model != ax.AX12A_MODEL_NUMBER:
                raise ModelMismatch(f"{self.name}: model number {model}, expected {ax.AX12A_MODEL_NUMBER} (AX-12A)")
            self._configure()
        except BaseException:
            self.close()
            raise

    def _bring_up_status_return_level(self) -> None:
        """Make the servo answer every instruction (status return level 2). A servo left at level 0 answers
        only PING, at level 1 no write: the level is written without waiting for a reply, then confirmed by
        a READ. It is read first so the EEPROM is written only when needed."""
        try:
            level = self._read_field("status_return_level")
        except DeviceTimeout:
            level = None  # level 0: READs go unanswered
        self.status_return_level_at_open = level
        if level == ax.STATUS_RETURN_ALL:
            return
        self._write(T["status_return_level"].address, [ax.STATUS_RETURN_ALL], wait_for_status=False)
        try:
            level = self._read_field("status_return_level")
        except DeviceTimeout as exc:
            raise DeviceNotFound(f"{self.name}: answers PING but no READ, even after writing status return "
                                 f"level 2 (was {'0' if level is None else level}; EEPROM Lock set?)") from exc
        if level != ax.STATUS_RETURN_ALL:
            raise DeviceConfigError(f"{self.name}: status return level stays {level} after writing 2 (EEPROM Lock set?)")

    def _configure(self) -> None:
        # EEPROM values are written only when they differ: EEPROM has limited write cycles and open() runs
        # at every daemon start.
        wanted = {"return_delay_time": 0,  # answer at once: the default 250 (= 500 µs) is pure latency
                  "cw_angle_limit": self.cw_limit_ticks,
                  "ccw_angle_limit": self.ccw_limit_ticks}
        for field, value in wanted.items():
            if self._read_field(field) != value:
                self._write_field(field, value)
        self.max_torque_units = self._read_field("max_torque")
        if self.max_torque_units == 0:
            raise DeviceConfigError(f"{self.name}: Max Torque (address 14) is 0: the servo would never hold the camera")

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
        """Torque on also restores Torque Limit (address 34) from Max Torque: an overload or overheating alarm
        shutdown sets it to 0, and a servo with torque enabled but a zero limit stays limp."""
        if on:
            self._write_field("torque_limit", self.max_torque_units)
        self._write_field("torque_enable", 1 if on else 0)

    def read_register(self, name: str) -> int:
        """One control-table field by its name in ax12a_table (for self-tests and diagnostics)."""
        return self._read_field(name)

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
        params, _ = self._transact(_INST_READ, [address, length], reply_params=length,
                                   what=f"read {length} B at {address}")
        return params

    def _write(self, address: int, data: list[int], wait_for_status: bool = True) -> None:
        what = f"write {len(data)} B at {address}"
        self._transact(_INST_WRITE, [address, *data], reply_params=0 if wait_for_status else None, what=what)
        if not wait_for_status:
            self._status_unread = True

    def _transact(self, instruction: int, params: list[int], reply_params: int | None,
                  what: str) -> tuple[list[int], int]:
        """Send one instruction; return the parameters of the status packet that answers it (`reply_params`
        bytes; None = do not wait). Typed errors for a timeout, a corrupt reply or the servo's error bits."""
        port = self._port
        if port is None:
            raise DeviceNotOpen(f"{self.name}: not open")
        txpacket = [0, 0, self.servo_id, len(params) + 2, instruction, *params, 0]  # the SDK fills header, checksum
        with self._lock:
            try:
                self._clear_input(port, expecting_write_status=reply_params == 0)
                result = self._packet.txPacket(port, txpacket)
                if result != dxl.COMM_SUCCESS or reply_params is None:
                    port.is_using = False
                    self._check(result, 0, what)
                    return [], 0
                port.setPacketTimeout(reply_params + _STATUS_PACKET_BYTES)
                rx, error = self._receive_answer(port, reply_params, what)
            except PORT_ERRORS as exc:
                port.is_using = False  # the SDK leaves its busy flag set when pyserial raises mid-packet
                raise DeviceDisconnected(f"{self.name}: port failed: {exc}") from exc
        self._check(dxl.COMM_SUCCESS, error, what)
        return rx, error

    def _receive_answer(self, port: Any, reply_params: int, what: str) -> tuple[list[int], int]:
        """Status packets until the one that fits the instruction (id, length) or the deadline. A status
        with error bits and no parameters answers a READ too: the servo refused it (e.g. range error)."""
        while True:
            rxpacket, result = self._packet.rxPacket(port)
            if result != dxl.COMM_SUCCESS:
                self._check(result, 0, what)
            servo_id, length, error = rxpacket[2], rxpacket[3], rxpacket[4]
            if servo_id == self.servo_id and (length == reply_params + 2 or (error and length == 2)):
                return list(rxpacket[5:5 + reply_params]) if length == reply_params + 2 else [], error
            self.stale_replies_dropped += 1  # a late answer to an earlier instruction: not ours

    def _clear_input(self, port: Any, expecting_write_status: bool) -> None:
        """The SDK's txPacket drops whatever arrived since the last transaction. A goal write's own status
        packet may still be on its way: it cannot pass for a READ's answer (the length differs), but it could
        for another write's, so before a write that waits for its status it is waited for first (one reply
        timeout at most) and dropped with the rest."""
        if self._status_unread and expecting_write_status:
            self._drain_status(port)
        self._status_unread = False

    def _drain_status(self, port: Any) -> None:
        """Wait for the status packet of a write that did not wait for it (6 bytes), at most one reply
        timeout; the caller then drops whatever came."""
        deadline = time.monotonic() + self.effective_reply_timeout_s
        while port.ser.in_waiting < _STATUS_PACKET_BYTES:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                break
            select.select([port.ser.fileno()], [], [], remaining)

    def _check(self, result: int, error: int, what: str) -> None:
        if result == dxl.COMM_SUCCESS:
            if error:
                raise ServoStatusError(self.name, error, ax.decode_error_bits(error))
            return
        text = self._packet.getTxRxResult(result)
        if result == dxl.COMM_RX_TIMEOUT:
            raise DeviceTimeout(f"{self.name}: {what}: no status packet within {self.effective_reply_timeout_s * 1e3:.0f} ms")
        if result == dxl.COMM_RX_CORRUPT:
            raise ProtocolError(f"{self.name}: {what}: {text}")
        raise DeviceError(f"{self.name}: {what}: {text}")


def _u16(value: int) -> list[int]:
    return [value & 0xFF, (value >> 8) & 0xFF]

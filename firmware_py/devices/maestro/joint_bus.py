"""The joint bus: eight hobby servos on a Pololu Mini Maestro 12, compact protocol over a serial link.

send_angles() is one Set Multiple Targets command in one write(): the eight joints change in the same
servo frame, and over a slow wireless link one 19-byte frame costs far less than eight 4-byte commands
with their per-packet radio overhead. The Maestro must be in a fixed-baud UART mode (auto-baud would need a
0xAA first) with each channel's min/max covering the calibration's min_us..max_us, or it clamps silently.

CRC mode (`crc=True`, the board's "Enable CRC" serial setting must match): every command carries a CRC-7
byte, so a frame corrupted on the radio link is rejected by the board (Serial CRC error bit, read back by
get_errors()) instead of moving a servo to a wrong angle; the servos then hold their previous target for
one servo frame.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import serial

from ..base import (
    DeviceConfigError,
    DeviceDisconnected,
    DeviceNotFound,
    DeviceNotOpen,
    DeviceTimeout,
    JointBus,
    LimitError,
    ProtocolError,
)
from ..serial_port import PORT_ERRORS, set_low_latency
from . import protocol as mp
from .channels import JointCalibration


class MaestroJointBus(JointBus):
    def __init__(self, port: str, calibrations: Sequence[JointCalibration], *, baud: int = 115_200,
                 reply_timeout_s: float = 0.05, write_timeout_s: float = 0.05, crc: bool = False,
                 serial_factory: Callable[..., serial.Serial] = serial.Serial):
        channels = [c.channel for c in calibrations]
        if not channels:
            raise ValueError("maestro joint bus: no joint calibrations")
        # Set Multiple Targets addresses a contiguous block, so the joints must own exactly such a block
        # (in any order): writing a channel no joint owns would move something we do not control.
        if sorted(channels) != list(range(min(channels), min(channels) + len(channels))):
            raise ValueError(f"maestro joint bus: channels {channels} must be distinct and contiguous")
        self.port = port
        self.name = f"Maestro on {port}"  # for messages (JointBus.name)
        self.baud = baud
        self.calibrations = tuple(calibrations)
        self.first_channel = min(channels)
        self.reply_timeout_s = reply_timeout_s
        self.write_timeout_s = write_timeout_s
        self.crc = crc
        self.low_latency = False
        self.errors_at_open = 0  # the error register read (and so cleared) by open()
        self._serial_factory = serial_factory
        self._ser: serial.Serial | None = None

    @property
    def n_joints(self) -> int:
        return len(self.calibrations)

    # ------------------------------------------------------------------------------------------ lifecycle
    def open(self) -> None:
        try:
            self._ser = self._serial_factory(self.port, baudrate=self.baud, timeout=self.reply_timeout_s,
                                             write_timeout=self.write_timeout_s)
        except PORT_ERRORS as exc:
            raise DeviceNotFound(f"{self.name}: cannot open port: {exc}") from exc
        try:
            self.low_latency = set_low_latency(self._ser.fileno())
            hint = ("; if the board has 'Enable CRC' set, set devices.joints.crc: true" if not self.crc else
                    "; devices.joints.crc is true: is 'Enable CRC' set on the board?")
            try:
                self.errors_at_open = self.get_errors()  # presence check; also clears stale errors
            except DeviceTimeout as exc:
                raise DeviceNotFound(f"{self.name}: no reply to Get Errors at {self.baud} bps{hint}") from exc
            if self.crc and self.get_errors() & mp.ERR_SERIAL_PROTOCOL:
                # a board without CRC mode answered, then took our CRC byte for a stray data byte
                raise DeviceConfigError(f"{self.name}: the board reports a serial protocol error for every "
                                        f"command with a CRC byte{hint}")
        except BaseException:
            self.close()
            raise

    def close(self) -> None:
        ser, self._ser = self._ser, None
        if ser is not None:
            try:
                ser.close()
            except PORT_ERRORS:
                pass

    # -------------------------------------------------------------------------------------------- commands
    def pulses_us(self, angles_rad: np.ndarray) -> np.ndarray:
        """Calibrated pulse widths per joint; LimitError naming every joint outside its limits."""
        angles = np.asarray(angles_rad, dtype=float)
        if angles.shape != (self.n_joints,):
            raise ValueError(f"{self.name}: expected {self.n_joints} joint angles, got shape {angles.shape}")
        pulses = np.array([c.pulse_us(a) for c, a in zip(self.calibrations, angles)])
        bad = [f"joint {i + 1} (channel {c.channel}): {angles[i]!r} rad → {pulses[i]:.1f} µs "
               f"outside [{c.min_us:.0f}, {c.max_us:.0f}] µs"
               for i, c in enumerate(self.calibrations) if not c.within_limits(pulses[i])]
        if bad:
            raise LimitError(f"{self.name}: refused, nothing sent: " + "; ".join(bad))
        return pulses

    def send_angles(self, angles_rad: np.ndarray) -> None:
        self._write(self.targets_frame(angles_rad))

    def targets_frame(self, angles_rad: np.ndarray) -> bytes:
        """The one Set Multiple Targets command for these angles (before the CRC byte, if on); LimitError as
        pulses_us."""
        pulses = self.pulses_us(angles_rad)
        targets_quarter_us = [0] * self.n_joints
        for cal, pulse_us in zip(self.calibrations, pulses):
            targets_quarter_us[cal.channel - self.first_channel] = round(float(pulse_us) * mp.QUARTER_US_PER_US)
        return mp.set_multiple_targets(self.first_channel, targets_quarter_us)

    def get_errors(self) -> int:
        return mp.decode_u16_reply(self._query(mp.get_errors(), mp.REPLY_BYTES[mp.GET_ERRORS]))

    def decode_errors(self, error_bits: int) -> tuple[str, ...]:
        return mp.decode_errors(error_bits)

    def request_errors(self) -> None:
        """Send Get Errors without waiting: the reply is collected by poll_errors() on a later tick, so a slow
        radio round trip never stalls the loop (the daemon's link heartbeat)."""
        ser = self._port()
        try:
            ser.reset_input_buffer()  # a late reply to an earlier request must not be taken for this one
        except PORT_ERRORS as exc:
            raise DeviceDisconnected(f"{self.name}: port failed: {exc}") from exc
        self._write(mp.get_errors())

    def poll_errors(self) -> int | None:
        """The reply to the last request_errors() if it has arrived (the register, 0 = none), else None."""
        ser = self._port()
        try:
            if ser.in_waiting < mp.REPLY_BYTES[mp.GET_ERRORS]:
                return None
            reply = ser.read(mp.REPLY_BYTES[mp.GET_ERRORS])
        except PORT_ERRORS as exc:
            raise DeviceDisconnected(f"{self.name}: read failed: {exc}") from exc
        return mp.decode_u16_reply(reply)

    def read_pulse_us(self, joint_index: int) -> float:
        """The pulse the Maestro is sending on a joint's channel (Get Position); for self-tests."""
        channel = self.calibrations[joint_index].channel
        reply = self._query(mp.get_position(channel), mp.REPLY_BYTES[mp.GET_POSITION])
        return mp.decode_u16_reply(reply) / mp.QUARTER_US_PER_US

    # ---------------------------------------------------------------------------------------------- wire
    def _port(self) -> serial.Serial:
        if self._ser is None:
            raise DeviceNotOpen(f"{self.name}: not open")
        return self._ser

    def _write(self, frame: bytes) -> None:
        ser = self._port()
        if self.crc:
            frame = mp.with_crc(frame)
        try:
            written = ser.write(frame)
        except serial.SerialTimeoutException as exc:
            raise DeviceTimeout(f"{self.name}: write of {len(frame)} B blocked > {self.write_timeout_s} s") from exc
        except PORT_ERRORS as exc:
            raise DeviceDisconnected(f"{self.name}: write failed: {exc}") from exc
        if written != len(frame):
            raise DeviceTimeout(f"{self.name}: wrote {written} of {len(frame)} B")

    def _query(self, command: bytes, reply_bytes: int) -> bytes:
        ser = self._port()
        try:
            ser.reset_input_buffer()  # a late reply to an earlier, timed-out query must not be taken for this one
        except PORT_ERRORS as exc:
            raise DeviceDisconnected(f"{self.name}: port failed: {exc}") from exc
        self._write(command)
        try:
            reply = ser.read(reply_bytes)
        except PORT_ERRORS as exc:
            raise DeviceDisconnected(f"{self.name}: read failed: {exc}") from exc
        if len(reply) == 0:
            raise DeviceTimeout(f"{self.name}: no reply to 0x{command[0]:02X} within {self.reply_timeout_s * 1e3:.0f} ms")
        if len(reply) != reply_bytes:
            raise ProtocolError(f"{self.name}: {len(reply)} of {reply_bytes} reply bytes to 0x{command[0]:02X}")
        return reply

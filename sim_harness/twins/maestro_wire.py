"""The Maestro's command stream, byte by byte: compact protocol, the 0xAA Pololu form, optional CRC-7; and a
watcher of a board's traffic.

One parser for the twin (which executes what it decodes) and the HIL proxy's watcher (`MaestroWatcher`, which
only watches the bytes go by), so both read the wire the same way; beside twins/ax12a_wire.py, the AX-12A's.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from firmware_py.devices.maestro import protocol as mp
from firmware_py.devices.maestro.channels import JointCalibration

from .wire_watch import UNANSWERED_AFTER_S, Watcher

SERVO_COMMANDS = set(mp.DATA_BYTES) | {mp.SET_MULTIPLE_TARGETS}


@dataclass(frozen=True)
class Decoded:
    """One event of the stream. kind: "command" (command, data, for_me), "protocol_error" (an unknown
    command or a packet cut short) or "crc_error" (for_me: whether it was addressed to this board)."""

    kind: str
    command: int = 0
    data: bytes = b""
    for_me: bool = True


class MaestroCommandParser:
    def __init__(self, *, crc_enabled: bool = False, device_number: int = mp.DEFAULT_DEVICE_NUMBER):
        self.crc_enabled = crc_enabled
        self.device_number = device_number
        self._raw = bytearray()  # the packet being assembled, as received (for the CRC check)
        self._command: int | None = None  # compact command being assembled
        self._data = bytearray()
        self._pololu_header: list[int] | None = None  # bytes after 0xAA until the command byte arrives
        self._for_me = True

    def reset(self) -> None:
        """Forget a packet in progress (bytes lost in flight, e.g. after a replug, or an error)."""
        self._command, self._pololu_header = None, None
        self._data.clear()
        self._raw.clear()

    def feed(self, data: bytes) -> list[Decoded]:
        out: list[Decoded] = []
        for byte in data:
            if byte & 0x80 and (self._command is not None or self._pololu_header is not None):
                out.append(Decoded("protocol_error"))  # an unfinished packet interrupted by a new command byte
            event = self._on_byte(byte)
            if event is not None:
                out.append(event)
        return out

    def _on_byte(self, byte: int) -> Decoded | None:
        if byte & 0x80:
            self.reset()
            self._raw[:] = bytes((byte,))
            if byte == mp.POLOLU_PROTOCOL:
                self._pololu_header = []
                return None
            return self._begin(byte, for_me=True)
        self._raw.append(byte)
        if self._pololu_header is not None:  # 0xAA, device number, command & 0x7F
            self._pololu_header.append(byte)
            if len(self._pololu_header) == 2:
                device, command = self._pololu_header
                self._pololu_header = None
                return self._begin(command | 0x80, for_me=device == self.device_number)
            return None
        if self._command is None:
            return Decoded("protocol_error")  # a data byte with no command
        self._data.append(byte)
        return self._maybe_complete()

    def _begin(self, command: int, for_me: bool) -> Decoded | None:
        if command not in SERVO_COMMANDS:
            self.reset()
            return Decoded("protocol_error") if for_me else None
        self._command, self._for_me = command, for_me
        self._data.clear()
        return self._maybe_complete()

    def _expected_data_bytes(self) -> int:
        if self._command == mp.SET_MULTIPLE_TARGETS:
            return 2 + 2 * self._data[0] if self._data else 2
        return mp.DATA_BYTES[self._command]

    def _maybe_complete(self) -> Decoded | None:
        if len(self._data) < self._expected_data_bytes() + (1 if self.crc_enabled else 0):
            return None
        command, data, for_me = self._command, bytes(self._data), self._for_me
        self._command = None
        self._data.clear()
        if self.crc_enabled:
            data, crc = data[:-1], data[-1]
            if mp.crc7(bytes(self._raw[:-1])) != crc:
                return Decoded("crc_error", command, data, for_me)
        return Decoded("command", command, data, for_me)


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

"""Pololu Maestro twin: compact protocol (and the 0xAA Pololu form) on a pty.

Decodes Set Target 0x84, Set Multiple Targets 0x9F, Set Speed 0x87, Set Acceleration 0x89, Get Position
0x90, Get Moving State 0x93, Get Errors 0xA1, Go Home 0xA2. Malformed input sets the serial-protocol error
bit, as on the real board. Targets are quarter-microseconds; 0 means the channel sends no pulses (limp),
which is also the power-up state. Speed and acceleration are stored but not simulated: position = target.

Writes get no reply, so the harness calls sync() after each daemon tick before reading targets.

Board settings (the Maestro Control Center's, which no serial command can read or change): the channel
range, by default the factory 992..2000 µs, into which every target is clamped silently; and each channel's
"On startup or error" behaviour, by default the factory "off": on every error (a CRC error, a serial
protocol error, a raised one) the channel stops pulsing ("ignore": it keeps its target; "go_to": home_us).
The harness config's `harness.maestro_board` sets both as the robot's board is set up.

CRC mode (`crc_enabled`, the board's "Enable CRC" setting): every command packet must end with its CRC-7
byte (firmware_py.devices.maestro.protocol.crc7, over the whole packet); a wrong one sets the Serial CRC
error bit (bit 3) and the command is ignored, as on the board. Replies carry no CRC.

Fault hooks, plain attributes:
    ignore_commands   discard every incoming byte (a dead radio link: writes "succeed", nothing moves)
    drop_replies      decode commands but never answer queries (the driver times out)
    corrupt_replies   answer queries with bit-flipped bytes
    corrupt_rx_rate   (PtyTwin) flip a random bit of each received byte with this probability, seeded
and unplug() / replug() (pty hung up, and back behind the same link_path).
"""
from __future__ import annotations

from collections import Counter
from collections.abc import Sequence

import numpy as np

from firmware_py.devices.maestro import protocol as mp
from firmware_py.devices.maestro.channels import JointCalibration

from .maestro_wire import MaestroCommandParser
from .pty_twin import PtyTwin

# The board as it leaves the factory (Maestro guide, "Default settings"): every channel 992..2000 µs, and
# "Off" (no pulses) on start-up or error.
FACTORY_CHANNEL_RANGE_US = (992.0, 2000.0)
ON_ERROR_CHOICES = ("off", "ignore", "go_to")
# The board set up as docs/devices.md asks for the robot: channel range over the joints' calibrated
# 600..2400 µs, "Ignore" on error. For tests that model the robot's board rather than a factory one.
ROBOT_BOARD = {"channel_range_us": (600.0, 2400.0), "on_error": "ignore"}


class MaestroTwin(PtyTwin):
    def __init__(self, *, n_channels: int = 12, device_number: int = mp.DEFAULT_DEVICE_NUMBER,
                 threaded: bool = True, crc_enabled: bool = False, link_path: str | None = None,
                 channel_range_us: tuple[float, float] = FACTORY_CHANNEL_RANGE_US, on_error: str = "off",
                 home_us: float = 1500.0):
        super().__init__("maestro", link_path=link_path)
        if on_error not in ON_ERROR_CHOICES:
            raise ValueError(f"maestro twin: on_error {on_error!r}: expected one of {', '.join(ON_ERROR_CHOICES)}")
        self.crc_enabled = crc_enabled
        self.crc_errors = 0  # packets rejected for a wrong CRC byte
        self.parser = MaestroCommandParser(crc_enabled=crc_enabled, device_number=device_number)
        self.n_channels = n_channels
        self.device_number = device_number
        self.targets_quarter_us = [0] * n_channels
        self.speeds = [0] * n_channels
        self.accelerations = [0] * n_channels
        # Channel range as set in the Maestro Control Center: targets are clamped into it (0 = off is not).
        lo_us, hi_us = channel_range_us
        self.channel_min_quarter_us = [round(lo_us * mp.QUARTER_US_PER_US)] * n_channels
        self.channel_max_quarter_us = [round(hi_us * mp.QUARTER_US_PER_US)] * n_channels
        # "On startup or error" per channel: off (stop pulsing), ignore (keep the target), go_to (home_us).
        self.on_error = [on_error] * n_channels
        self.home_quarter_us = [round(home_us * mp.QUARTER_US_PER_US)] * n_channels
        self.errors_acted_on = 0  # errors that applied the channels' error behaviour
        self.error_bits = 0
        self.command_counts: Counter[int] = Counter()  # compact command byte → number decoded
        self.ignore_commands = False
        self.drop_replies = False
        self.corrupt_replies = False
        if threaded:  # answers queries while the driver waits; sync() alone suffices for write-only use
            self.start()

    # ------------------------------------------------------------------------------------- simulator side
    def targets_pulse_us(self) -> np.ndarray:
        with self._lock:
            return np.array(self.targets_quarter_us, dtype=float) / mp.QUARTER_US_PER_US

    def angles_rad(self, calibrations: Sequence[JointCalibration]) -> np.ndarray:
        """Joint angles the servos are driven to, through the *simulated robot's* calibration; NaN for a
        channel that sends no pulses (servo limp)."""
        pulses = self.targets_pulse_us()
        out = np.full(len(calibrations), np.nan)
        for i, cal in enumerate(calibrations):
            if pulses[cal.channel] > 0:
                out[i] = cal.angle_rad(pulses[cal.channel])
        return out

    def raise_error(self, bits: int) -> None:
        """Fault: set bits in the error register (reported, then cleared, by the next Get Errors); the
        channels' error behaviour applies as for an error the board found itself."""
        with self._lock:
            self._raise(bits)

    def _raise(self, bits: int) -> None:
        """An error: its bits in the register, and each channel's "on error" setting applied (the board
        does this on every error, a single CRC error included)."""
        self.error_bits |= bits
        self.errors_acted_on += bits != 0
        for ch in range(self.n_channels):
            if self.on_error[ch] == "off":
                self.targets_quarter_us[ch] = 0
            elif self.on_error[ch] == "go_to":
                self.targets_quarter_us[ch] = self.home_quarter_us[ch]

    # ------------------------------------------------------------------------------------------ wire side
    def on_bytes(self, data: bytes) -> None:
        if self.ignore_commands:
            return
        self.parser.crc_enabled = self.crc_enabled  # a plain attribute tests and the harness may flip
        for event in self.parser.feed(data):
            if event.kind == "protocol_error":
                self._protocol_error()
            elif event.kind == "crc_error":
                if event.for_me:
                    self.crc_errors += 1
                    self._raise(mp.ERR_SERIAL_CRC)
            elif event.for_me:
                self.command_counts[event.command] += 1
                self._execute(event.command, event.data)

    def on_replug(self) -> None:
        self.parser.reset()

    def _execute(self, command: int, data: bytes) -> None:
        if command == mp.SET_TARGET:
            self._set_target(data[0], mp.decode_7bit_pair(data[1], data[2]))
        elif command == mp.SET_MULTIPLE_TARGETS:
            self._set_multiple_targets(data)
        elif command in (mp.SET_SPEED, mp.SET_ACCELERATION):
            self._set_limit(command, data)
        elif command == mp.GET_POSITION:
            if data[0] >= self.n_channels:
                self._protocol_error()
                return
            self._reply(self.targets_quarter_us[data[0]].to_bytes(2, "little"))
        elif command == mp.GET_MOVING_STATE:
            self._reply(b"\x00")  # no speed/acceleration model: never moving
        elif command == mp.GET_ERRORS:
            bits, self.error_bits = self.error_bits, 0
            self._reply(bits.to_bytes(2, "little"))
        elif command == mp.GO_HOME:  # "as if an error had occurred", without the error bits
            self._raise(0)

    def _set_multiple_targets(self, data: bytes) -> None:
        count, first = data[0], data[1]
        if first + count > self.n_channels:
            self._protocol_error()
            return
        for i in range(count):
            self._set_target(first + i, mp.decode_7bit_pair(data[2 + 2 * i], data[3 + 2 * i]))

    def _set_limit(self, command: int, data: bytes) -> None:
        """Set Speed or Set Acceleration: recorded per channel (the twin moves no slower for them)."""
        if data[0] >= self.n_channels:
            self._protocol_error()
            return
        table = self.speeds if command == mp.SET_SPEED else self.accelerations
        table[data[0]] = mp.decode_7bit_pair(data[1], data[2])

    def _set_target(self, channel: int, target_quarter_us: int) -> None:
        if channel >= self.n_channels:
            self._protocol_error()
            return
        if target_quarter_us != 0:
            target_quarter_us = min(max(target_quarter_us, self.channel_min_quarter_us[channel]),
                                    self.channel_max_quarter_us[channel])
        self.targets_quarter_us[channel] = target_quarter_us

    def _protocol_error(self) -> None:
        self.parser.reset()
        self._raise(mp.ERR_SERIAL_PROTOCOL)

    def _reply(self, data: bytes) -> None:
        if self.drop_replies:
            return
        if self.corrupt_replies:
            data = bytes(b ^ 0x5A for b in data)
        self.send(data)

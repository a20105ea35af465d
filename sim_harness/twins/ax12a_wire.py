"""Dynamixel Protocol 1.0 on the wire: packets framed from bytes, checksums, and a watcher of a servo's traffic.

Packets: FF FF id length instruction params… checksum, checksum = ~(id + length + instruction + params). One
framer for the twin (twins/ax12a_twin.py, which executes what it decodes) and the HIL proxy's watcher
(`Ax12aWatcher`, which only watches the bytes go by), so both read the wire the same way; beside
twins/maestro_wire.py, the Maestro's.
"""
from __future__ import annotations

import time
from collections import deque

import numpy as np

from firmware_py.devices.dynamixel import ax12a_table as ax
from firmware_py.devices.dynamixel.pan_mount import PanCalibration

from .wire_watch import UNANSWERED_AFTER_S, Watcher

INST_PING, INST_READ, INST_WRITE, INST_REG_WRITE, INST_ACTION, INST_RESET = 1, 2, 3, 4, 5, 6
INST_SYNC_WRITE = 0x83
BROADCAST_ID = 0xFE
# A partial packet older than this is discarded when new bytes arrive, so a corrupted length byte cannot
# make the servo swallow the packets that follow (at 1 Mbps a whole packet takes well under 1 ms; the margin
# covers a twin thread that waits for the GIL between two reads of one packet).
RX_PACKET_TIMEOUT_S = 0.05
T = ax.CONTROL_TABLE


def checksum(body: bytes) -> int:
    return ~sum(body) & 0xFF


class Protocol1Framer:
    """Bytes → whole Protocol 1.0 packets (FF FF id length …; instruction and status packets alike), checksum
    not checked. Shared by the twin and the HIL proxy, so both read the wire the same way."""

    def __init__(self, packet_timeout_s: float = RX_PACKET_TIMEOUT_S):
        self.packet_timeout_s = packet_timeout_s
        self._rx = bytearray()
        self._rx_last_s = 0.0

    def reset(self) -> None:
        self._rx.clear()

    def feed(self, data: bytes, now_s: float | None = None) -> list[bytes]:
        now = time.monotonic() if now_s is None else now_s
        if self._rx and now - self._rx_last_s > self.packet_timeout_s:
            self._rx.clear()  # a packet left incomplete (e.g. a corrupted length byte) is given up
        self._rx_last_s = now
        self._rx += data
        packets = []
        while True:
            start = self._rx.find(b"\xff\xff")
            if start < 0:
                del self._rx[:-1 if self._rx.endswith(b"\xff") else len(self._rx)]
                return packets
            del self._rx[:start]
            if len(self._rx) < 4:
                return packets
            if self._rx[2] == 0xFF:  # FF FF FF: the header is the last two
                del self._rx[0]
                continue
            length = self._rx[3]
            if length < 2:
                del self._rx[:2]
                continue
            total = length + 4
            if len(self._rx) < total:
                return packets  # wait for the rest
            packets.append(bytes(self._rx[:total]))
            del self._rx[:total]


def instruction_packet(servo_id: int, instruction: int, params: bytes = b"") -> bytes:
    """Build an instruction packet (for tests and tools; the driver uses the SDK)."""
    body = bytes((servo_id, len(params) + 2, instruction)) + params
    return b"\xff\xff" + body + bytes((checksum(body),))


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

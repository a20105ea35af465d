"""The joint bus's link supervisor: this tick's targets, the link heartbeat, and reconnecting.

The Maestro never answers a write, so a dead radio link shows only as an error query left unanswered: one is
sent every `heartbeat_s` (request_errors) and its reply collected on a later tick (poll_errors), so a normal
tick has no blocking round trip. One lost query (a corrupted byte is enough) is not a lost link: it is asked
again at once, and the link counts as lost only when HEARTBEAT_MISSES queries in a row go unanswered.
While lost, the servos hold their last pulse and `reconnect` retries with backoff (DeviceHealth).
"""
from __future__ import annotations

import numpy as np

from ..base import DeviceTimeout, JointBus
from .health import NEEDS_REOPEN, TRANSIENT, DeviceHealth, error_kind, error_text
from .sink import SupervisionSink

HEARTBEAT_MISSES = 2  # error queries unanswered in a row before the joint bus counts as lost
LIMIT_KEY = "recovery.joint_bus_fault_after_s"


class JointBusSupervisor:
    def __init__(self, joints: JointBus, health: DeviceHealth, sink: SupervisionSink, heartbeat_s: float,
                 reply_timeout_s: float):
        self.joints, self.health, self.sink = joints, health, sink
        self.heartbeat_s, self.reply_timeout_s = heartbeat_s, reply_timeout_s
        self._query_sent_s: float | None = None  # error query sent, reply not yet collected
        self._misses = 0  # unanswered in a row
        self._next_query_s = 0.0

    def send(self, t_s: float, angles_rad: np.ndarray) -> bool:
        """This tick's joint targets, and the heartbeat; False if the link was lost on this call."""
        try:
            self.joints.send_angles(angles_rad)
            self._heartbeat(t_s)
        except TRANSIENT as exc:
            self._lost(t_s, exc)
            return False
        return True

    def reconnect(self, t_s: float, angles_rad: np.ndarray) -> float | None:
        """One retry if due: reopen the port after a disconnect, send the targets, read the error register.
        The length of the outage once the bus answers, else None."""
        h = self.health
        if not h.due(t_s):
            return None
        h.retries += 1
        try:
            if h.needs_reopen:
                self.joints.close()
                self.joints.open()  # reads the error register: a presence check
            self.joints.send_angles(angles_rad)
            self._report_error_bits(t_s, self.joints.get_errors())
        except TRANSIENT as exc:
            self._lost(t_s, exc)
            return None
        outage = h.recovered(t_s)
        self._next_query_s = t_s + self.heartbeat_s
        self.sink.event(t_s, "device_recovered", f"joint bus answers again after {outage:.2f} s", level="info",
                        device="joints", outage_s=outage, retries=h.retries, reopened=True)
        return outage

    def give_up_reason(self, t_s: float) -> str | None:
        """The fault text once the bus has been lost past its limit, else None."""
        return self.health.give_up_reason(t_s, "joint bus lost", LIMIT_KEY)

    def _heartbeat(self, t_s: float) -> None:
        if self._query_sent_s is not None:
            bits = self.joints.poll_errors()
            if bits is not None:
                self._query_sent_s, self._misses = None, 0
                self._report_error_bits(t_s, bits)
            elif t_s - self._query_sent_s > self.reply_timeout_s + 1e-9:
                self._query_missed(t_s)
        if self._query_sent_s is None and t_s + 1e-9 >= self._next_query_s:
            self._next_query_s = t_s + self.heartbeat_s
            self.joints.request_errors()
            self._query_sent_s = t_s

    def _query_missed(self, t_s: float) -> None:
        self._query_sent_s = None
        self._misses += 1
        self.sink.count("joint_bus_heartbeat_missed")
        if self._misses >= HEARTBEAT_MISSES:
            raise DeviceTimeout(f"{self.joints.name}: {self._misses} Get Errors in a row unanswered within "
                                f"{self.reply_timeout_s * 1e3:.0f} ms")
        self._next_query_s = t_s  # ask again at once

    def _report_error_bits(self, t_s: float, bits: int) -> None:
        """Errors the bus latched since the last read: a rejected (CRC) or garbled frame means the servos
        held their previous target for one servo frame; counted per flag, reported, and ridden out."""
        if not bits:
            return
        flags = self.joints.decode_errors(bits) or (f"0x{bits:04x}",)
        for flag in flags[1:]:
            self.sink.count(f"joint_bus_{flag}")
        self.sink.note(t_s, f"joint_bus_{flags[0]}", f"joint bus error register 0x{bits:04x} "
                                                     f"({', '.join(flags)}): frames rejected, the servos held "
                                                     "their previous targets", error_bits=bits)

    def _lost(self, t_s: float, exc: Exception) -> None:
        h, err = self.health, error_text(exc)
        self.sink.count(error_kind("joint_bus", exc))
        self._query_sent_s, self._misses = None, 0
        if h.failed(t_s, err, reopen=isinstance(exc, NEEDS_REOPEN)):
            self.sink.event(t_s, "device_fault", f"joint bus: {err}; the servos hold their last pulse, "
                                                 "reconnecting", device="joints", error=err,
                            retry_in_s=h.backoff_s, fault_after_s=h.fault_after_s)

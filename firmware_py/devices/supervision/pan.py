"""The pan axis's link supervisor: every transaction of the loop goes through `call`.

A transient failure (timeout, garbled reply, unplugged port) is ridden out: the loop carries on with the last
measured angle, and the axis is tried again with backoff (DeviceHealth), reopened first after a disconnect,
with torque switched on again after an alarm shutdown or a reopen. The axis's `fatal_flags` (AX-12A:
overheating, input voltage) stop the robot at once: the ServoStatusError propagates to the daemon's tick.
"""
from __future__ import annotations

from collections.abc import Callable
from typing import Any, TypeVar

from ..base import PanAxis, ServoStatusError
from .health import NEEDS_REOPEN, TRANSIENT, DeviceHealth, error_kind, error_text
from .sink import SupervisionSink

T = TypeVar("T")

LIMIT_KEY = "recovery.pan_fault_after_s"


class PanSupervisor:
    def __init__(self, pan: PanAxis, health: DeviceHealth, sink: SupervisionSink):
        self.pan, self.health, self.sink = pan, health, sink
        self._torque_lost = False  # an alarm shutdown (or a reopen) left the servo limp: torque on first

    def read_angle(self, t_s: float) -> float | None:
        return self.call(t_s, self.pan.read_angle)

    def set_goal(self, t_s: float, angle_rad: float, speed_rad_s: float) -> None:
        self.call(t_s, self.pan.set_goal, angle_rad, speed_rad_s)

    def give_up_reason(self, t_s: float) -> str | None:
        """The fault text once the axis has been failing past its limit, else None."""
        return self.health.give_up_reason(t_s, "pan axis failing", LIMIT_KEY)

    def call(self, t_s: float, fn: Callable[..., T], *args: Any) -> T | None:
        """One pan transaction; its result, or None when it failed or no retry is due yet."""
        h = self.health
        if not h.due(t_s):
            return None
        try:
            if not h.ok:
                self._prepare_retry()
            out = fn(*args)
        except ServoStatusError as exc:
            if self._status_error_is_fatal(exc):
                raise
            self._failed(t_s, exc)
            return None
        except TRANSIENT as exc:
            self.sink.count(error_kind("pan", exc))
            self._failed(t_s, exc, reopen=isinstance(exc, NEEDS_REOPEN))
            return None
        outage = h.recovered(t_s)
        if outage is not None:
            self.sink.event(t_s, "device_recovered", f"pan axis answers again after {outage:.2f} s",
                            level="info", device="pan", outage_s=outage, retries=h.retries)
        return out

    def _prepare_retry(self) -> None:
        self.health.retries += 1
        if self.health.needs_reopen:
            self.pan.reconnect()
            self._torque_lost = True  # a servo power-cycled meanwhile would come back limp
        if self._torque_lost:
            self.pan.restore_torque()
            self._torque_lost = False

    def _status_error_is_fatal(self, exc: ServoStatusError) -> bool:
        for flag in exc.flags or ("unknown",):
            self.sink.count(f"pan_{flag}")
        if any(f in self.pan.torque_off_flags for f in exc.flags):
            self._torque_lost = True  # the servo's alarm shutdown has switched its torque off
        return any(f in self.pan.fatal_flags for f in exc.flags)

    def _failed(self, t_s: float, exc: Exception, reopen: bool = False) -> None:
        h, err = self.health, error_text(exc)
        if h.failed(t_s, err, reopen=reopen):
            self.sink.event(t_s, "device_fault", f"pan axis: {err}; holding its last goal, retrying",
                            device="pan", error=err, retry_in_s=h.backoff_s, fault_after_s=h.fault_after_s)

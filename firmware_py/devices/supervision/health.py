"""Retry with backoff for a device that failed in the loop, and what a driver error means for its health.

A device is either healthy or down since some time. While down, the loop tries it again when a retry is
due: first `backoff_min_s` after the failure, then at doubling intervals up to `backoff_max_s`, so a dead
link costs a few blocking timeouts per second at most, never one per tick. Once it has been down for
`fault_after_s` the daemon gives up and stops safely. All times are on the daemon's injected clock.
"""
from __future__ import annotations

from dataclasses import dataclass

from ..base import DeviceDisconnected, DeviceNotFound, DeviceNotOpen, DeviceTimeout, ProtocolError

# Failures the loop rides out with retries (each device has its own time limit); anything else is a fault.
TRANSIENT = (DeviceTimeout, ProtocolError, DeviceDisconnected, DeviceNotOpen, DeviceNotFound)
# ... and those after which the port is closed and opened again before the next try.
NEEDS_REOPEN = (DeviceDisconnected, DeviceNotOpen, DeviceNotFound)
_ERROR_KIND: dict[type[Exception], str] = {DeviceTimeout: "timeout", ProtocolError: "bad_reply", DeviceDisconnected: "disconnected",
               DeviceNotOpen: "disconnected", DeviceNotFound: "not_found"}


def error_kind(device: str, exc: Exception) -> str:
    """The fault kind a driver error counts as, e.g. joint_bus_timeout, pan_disconnected."""
    return f"{device}_{_ERROR_KIND.get(type(exc), type(exc).__name__)}"


def error_text(exc: Exception) -> str:
    return f"{type(exc).__name__}: {exc}"


@dataclass
class DeviceHealth:
    name: str
    backoff_min_s: float
    backoff_max_s: float
    fault_after_s: float
    ok: bool = True
    down_since_s: float | None = None
    next_try_s: float = 0.0
    backoff_s: float = 0.0
    last_error: str = ""
    needs_reopen: bool = False  # the port failed: close and open it again before the next try
    failures: int = 0  # failed calls (the first one and every failed retry)
    retries: int = 0  # tries made while down
    recoveries: int = 0

    def due(self, t_s: float) -> bool:
        """Healthy, or down with a retry due now."""
        return self.ok or t_s + 1e-9 >= self.next_try_s

    def failed(self, t_s: float, error: str, reopen: bool = False) -> bool:
        """Record a failure; True if the device was healthy until now (a new outage)."""
        new = self.ok
        if new:
            self.ok, self.down_since_s, self.backoff_s = False, t_s, self.backoff_min_s
        else:
            self.backoff_s = min(2.0 * self.backoff_s, self.backoff_max_s)
        self.next_try_s = t_s + self.backoff_s
        self.failures += 1
        self.last_error = error
        self.needs_reopen = self.needs_reopen or reopen
        return new

    def recovered(self, t_s: float) -> float | None:
        """Record a success; the length of the outage it ends, None if there was none."""
        if self.ok or self.down_since_s is None:  # down_since_s is set whenever ok is False
            return None
        outage = t_s - self.down_since_s
        self.ok, self.down_since_s, self.needs_reopen = True, None, False
        self.recoveries += 1
        return outage

    def down_for_s(self, t_s: float) -> float:
        return 0.0 if self.ok or self.down_since_s is None else t_s - self.down_since_s

    def expired(self, t_s: float) -> bool:
        return not self.ok and self.down_for_s(t_s) >= self.fault_after_s - 1e-9

    def give_up_reason(self, t_s: float, what: str, limit_key: str) -> str | None:
        """The fault text once the device has been down past its limit (None before), e.g.
        "joint bus lost for 2.01 s (limit recovery.joint_bus_fault_after_s = 2.0 s): DeviceTimeout: ..."."""
        if not self.expired(t_s):
            return None
        return (f"{what} for {self.down_for_s(t_s):.2f} s (limit {limit_key} = {self.fault_after_s} s): "
                f"{self.last_error}")

"""Device interfaces and the typed errors every driver raises.

Three small interfaces (camera, pan axis, joint bus), each with a real driver in this package and a twin in
`sim_harness.twins`. Everything above this layer speaks SI units and radians; ticks, microseconds and degrees
exist only inside the drivers.

Errors: every driver failure is a `DeviceError` subclass, so the daemon can catch one type, put the robot in
its safe state and log a one-line message that names the device.
"""
from __future__ import annotations

import abc
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

Clock = Callable[[], float]  # monotonic seconds; injected so the harness can run in lock-step with physics


# ---------------------------------------------------------------------------------------------------- errors
class DeviceError(Exception):
    """Base of every device failure."""


class DeviceTimeout(DeviceError):
    """The device did not answer within the read timeout (link dropped, device unpowered, wrong baud)."""


class DeviceNotFound(DeviceError):
    """The port cannot be opened, or nothing answers on it at open()."""


class ModelMismatch(DeviceNotFound):
    """Something answered, but it is not the model this driver is for."""


class DeviceConfigError(DeviceError):
    """The device refused (or silently changed) a requested configuration, e.g. a camera resolution."""


class DeviceDisconnected(DeviceError):
    """The port went away while in use (USB unplugged, pty closed)."""


class ProtocolError(DeviceError):
    """A reply arrived but was malformed (bad checksum, wrong length, wrong id)."""


class DeviceNotOpen(DeviceError):
    """A method that needs the device was called before open() or after close()."""


class LimitError(DeviceError, ValueError):
    """A command outside the calibrated limits was refused; nothing was sent. Callers clip beforehand."""


class ServoStatusError(DeviceError):
    """The servo reported error bits in its status packet. `flags` holds their decoded names."""

    def __init__(self, device: str, error_bits: int, flags: tuple[str, ...]):
        self.device = device
        self.error_bits = error_bits
        self.flags = flags
        super().__init__(f"{device}: status error 0x{error_bits:02x} ({', '.join(flags) or 'unknown bits'})")


# ---------------------------------------------------------------------------------------------------- camera
@dataclass(frozen=True)
class Frame:
    image: np.ndarray  # (H, W, 3) BGR uint8
    stamp_s: float  # injected clock, taken when the frame was received from the driver
    frame_id: int  # strictly increasing per camera object, 1 for the first frame


@dataclass(frozen=True)
class GyroSample:
    """One angular-rate sample of the camera's IMU (the D435i's BMI055), on the daemon's clock.

    The camera sits on the pan axis, so the rate is the camera's: the head's yaw rate plus the pan's rate.
    Mount frame: x forward along the optical axis, y left, z up (world z for a level head)."""

    stamp_s: float  # injected clock, when the rate was measured (the device's timestamp, mapped)
    yaw_rate_rad_s: float  # about the mount's z (up): + = counter-clockwise seen from above
    rate_xyz_rad_s: tuple[float, float, float] | None = None  # about the mount's x, y, z; None: z only


class Camera(abc.ABC):
    @abc.abstractmethod
    def open(self) -> None: ...

    @abc.abstractmethod
    def read_latest(self, timeout_s: float) -> Frame | None:
        """The newest frame not returned before, waiting up to timeout_s; None if none arrived in time.

        Never a stale queued frame: frames the caller was too slow to take are skipped, not queued.
        """

    @abc.abstractmethod
    def close(self) -> None: ...

    def read_gyro(self) -> list[GyroSample]:
        """The gyro samples that arrived since the last call, oldest first; never blocks.

        Empty for a camera without an IMU (this default). A caller that polls too rarely loses the oldest
        samples beyond the driver's buffer (counted by the driver), never the newest."""
        return []


# -------------------------------------------------------------------------------------------------- pan axis
class PanStatus(NamedTuple):
    angle_rad: float  # 0 = camera straight along the head, + = counter-clockwise seen from above
    load: float  # fraction of max torque in [-1, 1], sign in the same frame as angle_rad
    voltage_v: float
    temperature_c: float


class PanAxis(abc.ABC):
    @abc.abstractmethod
    def open(self) -> None:
        """Connect, check the model, write the configuration. Raises DeviceNotFound / ModelMismatch."""

    @abc.abstractmethod
    def set_goal(self, angle_rad: float, speed_rad_s: float | None = None) -> None:
        """Command a goal angle (LimitError outside the pan limits); speed None = servo maximum."""

    @abc.abstractmethod
    def read_angle(self) -> float: ...

    @abc.abstractmethod
    def read_status(self) -> PanStatus: ...

    @abc.abstractmethod
    def torque(self, on: bool) -> None: ...

    @abc.abstractmethod
    def close(self) -> None: ...

    # How the axis recovers (firmware_py.devices.supervision drives these; a driver overrides the data).
    fatal_flags: tuple[str, ...] = ()  # ServoStatusError flags that stop the robot at once
    torque_off_flags: tuple[str, ...] = ()  # flags after which the servo has switched its own torque off

    def reconnect(self) -> None:
        """Reopen after a disconnect (open() checks and configures again). A servo that was power-cycled
        meanwhile comes back limp, so the caller switches torque on afterwards."""
        self.close()
        self.open()

    def restore_torque(self) -> None:
        """Switch torque on again after an alarm shutdown (torque_off_flags) or a reconnect."""
        self.torque(True)


# ------------------------------------------------------------------------------------------------- joint bus
class JointBus(abc.ABC):
    name: str = "joint bus"  # for messages; a driver names its port

    @abc.abstractmethod
    def open(self) -> None: ...

    @abc.abstractmethod
    def send_angles(self, angles_rad: np.ndarray) -> None:
        """All joint targets in one serial write. LimitError (nothing sent) if any is outside its limits."""

    @abc.abstractmethod
    def get_errors(self) -> int:
        """The controller's error register, in one blocking round trip (reading it clears it on the Maestro)."""

    @abc.abstractmethod
    def decode_errors(self, error_bits: int) -> tuple[str, ...]:
        """The names of the flags set in an error register value (empty for 0)."""

    @abc.abstractmethod
    def close(self) -> None: ...

    # The error query split in two, so a slow link's round trip never stalls the loop: request_errors()
    # sends the query, poll_errors() on a later tick collects the reply (None = not arrived yet). A bus
    # that cannot split it inherits these: the query is one blocking get_errors(), handed over at the poll.
    _polled_error_bits: int | None = None

    def request_errors(self) -> None:
        self._polled_error_bits = self.get_errors()

    def poll_errors(self) -> int | None:
        bits, self._polled_error_bits = self._polled_error_bits, None
        return bits

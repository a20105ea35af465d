"""Device timestamps onto the daemon's clock.

librealsense stamps each frame in one of three domains (`rs2_timestamp_domain`):
- global_time (the D435i's default, option global_time_enabled = 1): the camera's hardware clock, converted by
  librealsense to the host's system clock by measuring the offset between the two continuously;
- system_time: the host's system clock at arrival (no hardware metadata, e.g. a kernel without the patches);
- hardware_clock: the camera's own clock (global time switched off).
The first two are on the host's system clock (CLOCK_REALTIME, `time.time`), which may step (NTP); the daemon's
clock is monotonic. Both are read back to back at each frame's arrival, so a system-clock step moves the map
with it: stamp_daemon = stamp_system + (clock() − system_clock()). A hardware-clock stamp is mapped by the
smallest (arrival − stamp) over a sliding window, which is the stamp plus the fastest transport seen; it
follows the clocks' drift and is exact to within that transport time (~1 ms over USB 3).

Where a frame carries the sensor_timestamp (middle of exposure) and frame_timestamp (readout start) metadata,
both on the hardware clock in µs, the stamp is moved back by their difference: the stamp is the middle of
the exposure, the instant the pose of the frame belongs to (the pan angle at exposure is looked up there).
"""
from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable

HARDWARE_OFFSET_WINDOW = 200  # frames (gyro samples too): ~1 s of the gyro, 7 s of 30 fps colour


class DeviceClockMap:
    def __init__(self, clock: Callable[[], float], system_clock: Callable[[], float] = time.time,
                 window: int = HARDWARE_OFFSET_WINDOW):
        self._clock = clock
        self._system_clock = system_clock
        self._offsets: deque[float] = deque(maxlen=window)
        self._last_hardware_s: float | None = None

    def to_daemon_s(self, stamp_ms: float, domain: str, readout_to_mid_exposure_us: float = 0.0) -> float:
        """The daemon-clock time of a device stamp (ms, in `domain`: global_time, system_time or hardware_clock)."""
        stamp_s = stamp_ms * 1e-3 - readout_to_mid_exposure_us * 1e-6
        if domain == "hardware_clock":
            return stamp_s + self._hardware_offset_s(stamp_ms * 1e-3)
        return stamp_s + (self._clock() - self._system_clock())

    def _hardware_offset_s(self, stamp_s: float) -> float:
        if self._last_hardware_s is not None and stamp_s < self._last_hardware_s:
            self._offsets.clear()  # the camera's clock restarted (a reconnect, a reset): start again
        self._last_hardware_s = stamp_s
        self._offsets.append(self._clock() - stamp_s)
        return min(self._offsets)

    def reset(self) -> None:
        self._offsets.clear()
        self._last_hardware_s = None

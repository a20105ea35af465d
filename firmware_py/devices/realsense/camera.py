"""The D435i through librealsense: colour at the configured mode with manual exposure and gain, hardware
timestamps on the daemon's clock, and the gyro at its native rate.

The colour and the motion sensor are opened and started by the driver itself (not through rs2::pipeline, whose
syncer would hold colour frames back to pair them with IMU samples): each delivers into a callback on
librealsense's own thread, which copies the image out (librealsense's frame pool is small: a held frame
starves it), maps its stamp (clock_map.py) and keeps only the newest, as the V4L2 driver's capture thread
does. read_latest() and read_gyro() only take what is there: they never block on the device.

Unplug: the context reports the device removed, or no colour frame arrives for `silence_timeout_s` on the
injected clock (checked in read_latest, once per tick). Either sets the camera disconnected; a reconnect
thread then stops the sensors and reopens the device (found again by serial) with exponential backoff between
the recovery settings' bounds, while read_latest() returns None and `connected` is False.

pyrealsense2 is an optional extra: it is imported when a camera is opened, so firmware_py installs and
imports without it (kind v4l2); `open()` without it raises DeviceNotFound saying how to install it.
"""
from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable
from typing import Any

import numpy as np

from ..base import (
    Camera,
    Clock,
    DeviceConfigError,
    DeviceError,
    DeviceNotFound,
    DeviceNotOpen,
    Frame,
    GyroSample,
)
from . import d435i
from .clock_map import DeviceClockMap
from .discovery import ContextDevices, DeviceSource, import_pyrealsense2, stream_sensor


class RealsenseCamera(Camera):
    def __init__(self, serial: str = "", *, width: int, height: int, fps: float, exposure_ms: float,
                 gain: float, gyro_hz: int = 200, clock: Clock = time.monotonic,
                 system_clock: Callable[[], float] = time.time, silence_timeout_s: float = 0.5,
                 reconnect_backoff_s: tuple[float, float] = (0.1, 1.0), devices: DeviceSource | None = None):
        """`devices`: where devices are found (default: a librealsense context; the harness passes its
        software device); `system_clock`: the clock librealsense's global timestamps are on (time.time)."""
        if gyro_hz not in (0, *d435i.GYRO_RATES_HZ):
            raise ValueError(f"camera: gyro_hz must be 0 or one of {d435i.GYRO_RATES_HZ}, got {gyro_hz}")
        self.serial, self.width, self.height, self.fps = serial, width, height, fps
        self.color_settings = d435i.ColorSettings(exposure_ms, gain)
        self.gyro_hz = gyro_hz
        self.silence_timeout_s = silence_timeout_s
        self.backoff_min_s, self.backoff_max_s = reconnect_backoff_s
        self._clock = clock
        self._devices = devices
        self._system_clock = system_clock
        self._color_map = DeviceClockMap(clock, system_clock)
        self._gyro_map = DeviceClockMap(clock, system_clock)
        self._lock = threading.Lock()
        self._latest: Frame | None = None
        self._last_returned_id = 0
        self._next_id = 1
        self._gyro: deque[GyroSample] = deque(maxlen=max(1, int(gyro_hz * d435i.GYRO_BUFFER_S)))
        self._sensors: list[Any] = []
        self._rs: Any = None  # the pyrealsense2 module, imported at open()
        self._device: Any = None
        self._lost = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._last_frame_clock_s = 0.0
        # counters for telemetry and `check`
        self.frames_received = 0
        self.frames_skipped = 0  # overwritten by a newer frame before anyone read it
        self.gyro_received = 0
        self.gyro_dropped = 0  # older than the buffer when read_gyro() came
        self.reconnects = 0
        self.connected = False
        self.has_gyro = False
        self.exposure_ms_applied: float | None = None
        self.last_error: DeviceError | None = None
        self.device_serial = ""

    @property
    def name(self) -> str:
        return f"camera realsense {self.serial or '(first found)'}"

    # ------------------------------------------------------------------------------------------ lifecycle
    def open(self) -> None:
        if self._thread is not None:
            return
        self._rs = import_pyrealsense2(self.name)
        if self._devices is None:
            self._devices = ContextDevices(self._rs, on_change=self._on_devices_changed)
        self._start_streams()  # synchronous: a missing camera or a wrong mode fails here, with a clear error
        self._stop.clear()
        self._thread = threading.Thread(target=self._reconnect_loop, name="realsense-reconnect", daemon=True)
        self._thread.start()

    def close(self) -> None:
        thread, self._thread = self._thread, None
        if thread is not None:
            self._stop.set()
            self._lost.set()  # wake the reconnect thread
            thread.join(timeout=2.0)
        self._stop_streams()

    def read_latest(self, timeout_s: float) -> Frame | None:
        """The newest frame not returned before, or None. Never waits on the device: `timeout_s` is accepted
        for the interface; a frame that is not there now comes on a later tick."""
        if self._thread is None:
            raise DeviceNotOpen(f"{self.name}: not open")
        self._check_silence()
        with self._lock:
            frame = self._latest
            if frame is None or frame.frame_id <= self._last_returned_id:
                return None
            self._last_returned_id = frame.frame_id
            return frame

    def read_gyro(self) -> list[GyroSample]:
        with self._lock:
            samples = list(self._gyro)
            self._gyro.clear()
        return samples

    def factory_intrinsics(self) -> d435i.FactoryIntrinsics:
        """The colour stream's intrinsics for the configured mode, as the device reports them (open first)."""
        if not self._sensors:
            raise DeviceNotOpen(f"{self.name}: not open")
        return self._factory_intrinsics

    # ------------------------------------------------------------------------------------------- streams
    def _start_streams(self) -> None:
        rs = self._rs
        device = self._find_device()
        color, color_profile = self._color_profile(rs, device)
        _set_color_options(rs, color, self.color_settings, self.name)
        self.exposure_ms_applied = color.get_option(rs.option.exposure) * d435i.COLOR_EXPOSURE_UNIT_MS
        self._factory_intrinsics = _intrinsics_of(color_profile, self.device_serial)
        gyro, gyro_profile = self._gyro_profile(rs, device)
        self._color_map.reset()
        self._gyro_map.reset()
        self._last_frame_clock_s = self._clock()
        color.open(color_profile)
        color.start(self._on_color)
        self._sensors = [color]
        if gyro is not None:
            gyro.open(gyro_profile)
            gyro.start(self._on_gyro)
            self._sensors.append(gyro)
        self.has_gyro = gyro is not None
        self.connected = True
        self._lost.clear()

    def _find_device(self) -> Any:
        rs = self._rs
        if self._devices is None:  # open() makes it first
            raise DeviceNotOpen(f"{self.name}: not open")
        for device in self._devices.devices():
            serial = device.get_info(rs.camera_info.serial_number) if device.supports(
                rs.camera_info.serial_number) else ""
            if not self.serial or serial == self.serial:
                self.device_serial = serial
                self._device = device
                return device
        which = f"serial {self.serial}" if self.serial else "any RealSense camera"
        raise DeviceNotFound(f"{self.name}: no device found ({which}; is it plugged in, and USB 3?)")

    def _color_profile(self, rs: Any, device: Any) -> tuple[Any, Any]:
        sensor = stream_sensor(rs, device, rs.stream.color)
        if sensor is None:
            raise DeviceConfigError(f"{self.name}: the device has no colour stream")
        fmt = getattr(rs.format, d435i.COLOR_FORMAT)
        modes = [p.as_video_stream_profile() for p in sensor.get_stream_profiles()
                 if p.stream_type() == rs.stream.color and p.format() == fmt]
        for p in modes:
            if (p.width(), p.height()) == (self.width, self.height) and abs(p.fps() - self.fps) < 1e-6:
                return sensor, p
        have = ", ".join(sorted({f"{p.width()}x{p.height()}@{p.fps()}" for p in modes})) or "none"
        raise DeviceConfigError(f"{self.name}: asked for {self.width}x{self.height} {d435i.COLOR_FORMAT} at "
                                f"{self.fps:g} fps; the camera offers {have}")

    def _gyro_profile(self, rs: Any, device: Any) -> tuple[Any, Any]:
        if self.gyro_hz == 0:
            return None, None
        sensor = stream_sensor(rs, device, rs.stream.gyro)
        if sensor is None:
            return None, None  # a D435 without the "i": no gyro, read_gyro() stays empty
        fmt = getattr(rs.format, d435i.GYRO_FORMAT)
        for p in sensor.get_stream_profiles():
            if p.stream_type() == rs.stream.gyro and p.format() == fmt and p.fps() == self.gyro_hz:
                return sensor, p
        raise DeviceConfigError(f"{self.name}: the gyro does not stream at {self.gyro_hz} Hz")

    def _stop_streams(self) -> None:
        sensors, self._sensors = self._sensors, []
        self.connected = False
        for sensor in sensors:
            for step in (sensor.stop, sensor.close):
                try:
                    step()
                except Exception:  # noqa: BLE001, S110 (an unplugged sensor refuses to stop: it has stopped)
                    pass

    # ---------------------------------------------------------------------------- librealsense's threads
    def _on_color(self, frame: Any) -> None:
        image = np.asanyarray(frame.get_data())
        if image.shape != (self.height, self.width, 3) or image.dtype != np.uint8:
            return
        stamp_s = self._color_map.to_daemon_s(frame.get_timestamp(), frame.get_frame_timestamp_domain().name,
                                              _readout_to_mid_exposure_us(self._rs, frame))
        with self._lock:
            if self._latest is not None and self._latest.frame_id > self._last_returned_id:
                self.frames_skipped += 1
            self._latest = Frame(image=image.copy(), stamp_s=stamp_s, frame_id=self._next_id)
            self._next_id += 1
            self.frames_received += 1
            self._last_frame_clock_s = self._clock()

    def _on_gyro(self, frame: Any) -> None:
        d = frame.as_motion_frame().get_motion_data()
        mount = d435i.IMU_TO_MOUNT @ np.array([d.x, d.y, d.z])
        stamp_s = self._gyro_map.to_daemon_s(frame.get_timestamp(), frame.get_frame_timestamp_domain().name)
        sample = GyroSample(stamp_s, float(mount[2]), (float(mount[0]), float(mount[1]), float(mount[2])))
        with self._lock:
            if len(self._gyro) == self._gyro.maxlen:
                self.gyro_dropped += 1
            self._gyro.append(sample)
            self.gyro_received += 1

    def _on_devices_changed(self, event: Any) -> None:
        device = self._device
        if self.connected and device is not None and event.was_removed(device):
            self._mark_lost(DeviceError(f"{self.name}: unplugged"))

    # ----------------------------------------------------------------------------------------- reconnect
    def _check_silence(self) -> None:
        if self.connected and self._clock() - self._last_frame_clock_s > self.silence_timeout_s:
            self._mark_lost(DeviceError(f"{self.name}: no frame for {self.silence_timeout_s:g} s, reconnecting"))

    def _mark_lost(self, error: DeviceError) -> None:
        self.last_error = error
        self.connected = False
        self._lost.set()

    def _reconnect_loop(self) -> None:
        while not self._stop.is_set():
            self._lost.wait()
            if self._stop.is_set():
                return
            self._stop_streams()
            self._reopen_with_backoff()

    def _reopen_with_backoff(self) -> None:
        backoff_s = self.backoff_min_s
        while not self._stop.is_set():
            try:
                self._start_streams()
                self.reconnects += 1
                return
            except DeviceError as exc:
                self.last_error = exc
            except RuntimeError as exc:  # librealsense's own errors (a device that vanished mid-open)
                self.last_error = DeviceError(f"{self.name}: {exc}")
            self._stop_streams()
            self._stop.wait(backoff_s)
            backoff_s = min(2.0 * backoff_s, self.backoff_max_s)


def _set_color_options(rs: Any, sensor: Any, settings: d435i.ColorSettings, name: str) -> None:
    """Auto exposure off, then exposure and gain, each checked against the range the sensor reports."""
    wanted = ((rs.option.enable_auto_exposure, 0.0, "auto exposure"),
              (rs.option.exposure, float(settings.exposure_option()), "exposure (100 µs units)"),
              (rs.option.gain, float(settings.gain), "gain"))
    for option, value, what in wanted:
        if not sensor.supports(option):
            raise DeviceConfigError(f"{name}: the colour sensor has no {what} option")
        r = sensor.get_option_range(option)
        if not r.min <= value <= r.max:
            raise DeviceConfigError(f"{name}: {what} {value:g} outside the sensor's {r.min:g}..{r.max:g}")
        sensor.set_option(option, value)


def _readout_to_mid_exposure_us(rs: Any, frame: Any) -> float:
    """frame_timestamp − sensor_timestamp (µs): from the middle of the exposure to the readout the stamp marks;
    0 where the metadata is missing (then the stamp is the readout's)."""
    readout, mid = rs.frame_metadata_value.frame_timestamp, rs.frame_metadata_value.sensor_timestamp
    if frame.supports_frame_metadata(readout) and frame.supports_frame_metadata(mid):
        return float(frame.get_frame_metadata(readout) - frame.get_frame_metadata(mid))
    return 0.0


def _intrinsics_of(profile: Any, serial: str) -> d435i.FactoryIntrinsics:
    i = profile.get_intrinsics()
    return d435i.FactoryIntrinsics(width=int(i.width), height=int(i.height), fx=float(i.fx), fy=float(i.fy),
                                   cx=float(i.ppx), cy=float(i.ppy), coeffs=tuple(float(c) for c in i.coeffs),
                                   model=i.model.name, serial=serial)


def read_factory_intrinsics(serial: str = "", *, width: int, height: int,
                            devices: DeviceSource | None = None) -> d435i.FactoryIntrinsics:
    """The colour stream's factory intrinsics at width×height, read from the device without streaming
    (`python -m calibration intrinsics --from-device`). DeviceNotFound / DeviceConfigError as open() raises."""
    cam = RealsenseCamera(serial, width=width, height=height, fps=0.0, exposure_ms=1.0, gain=0.0, gyro_hz=0,
                          devices=devices)
    cam._rs = import_pyrealsense2(cam.name)
    cam._devices = devices or ContextDevices(cam._rs, on_change=lambda event: None)
    device = cam._find_device()
    sensor = stream_sensor(cam._rs, device, cam._rs.stream.color)
    fmt = getattr(cam._rs.format, d435i.COLOR_FORMAT)
    for p in [] if sensor is None else sensor.get_stream_profiles():
        vp = p.as_video_stream_profile() if p.is_video_stream_profile() else None
        if vp is not None and p.format() == fmt and (vp.width(), vp.height()) == (width, height):
            return _intrinsics_of(vp, cam.device_serial)
    raise DeviceConfigError(f"{cam.name}: no {width}x{height} {d435i.COLOR_FORMAT} colour mode")

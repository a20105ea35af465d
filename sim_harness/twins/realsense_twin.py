"""The camera twin behind real librealsense: a `pyrealsense2.software_device` that looks to the daemon's
RealsenseCamera driver like a D435i (an "RGB Camera" sensor with the colour mode, its exposure, gain and auto
exposure options and the rendered camera's intrinsics; a "Motion Module" with a gyro at 200 and 400 Hz), fed
with the harness's rendered frames and the simulated gyro.

Frames are rendered as by RenderedCamera (faults, latency, pose noise and motion blur included) and, when
they reach the driver's side, pushed into the colour sensor stamped as a D435i stamps them: global time (the
host's system clock, simulated here as the simulated clock plus SYSTEM_EPOCH_S, which the driver is given as
its `system_clock`) of the readout, which starts when the exposure ends, with the sensor_timestamp (middle of
exposure) and frame_timestamp (readout) metadata on the camera's hardware clock. The driver must map that
back to the exposure's middle on the daemon's clock: what the plain twin stamps.

librealsense hands a software sensor's frame to the driver's callback before `on_video_frame` returns
(tests/test_realsense.py checks it), so lock-step runs stay deterministic.

Fault hooks as RenderedCamera's, plus `unplug()` / `replug()`: the device disappears from `devices()` and
stops streaming; replugged, it is a new device object (as a replugged USB camera is), which the driver finds
again by its serial number.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from firmware_py.config import ConfigError
from firmware_py.devices.base import Frame
from firmware_py.devices.realsense.discovery import INSTALL_HINT
from sim_harness import model as sim
from sim_harness.twins.camera import AsyncRenderedCamera, RenderedCamera
from sim_harness.twins.gyro import CameraRate, GyroTwin

SYSTEM_EPOCH_S = 1.8e9  # the simulated system clock = simulated time + this (a date in 2027, as time.time())
SERIAL = "SIM0D435I001"
GYRO_RATES_HZ = (200, 400)
COLOR_EXPOSURE_UNIT_US = 100.0  # the D435i RGB sensor's exposure option counts 100 µs


def _import_pyrealsense2() -> Any:
    """pyrealsense2, or a one-line ConfigError (exit 2 in the CLI) saying how to get it."""
    try:
        import pyrealsense2  # noqa: PLC0415 (the optional extra: only a --camera realsense run needs it)
    except ImportError as exc:
        raise ConfigError(f"--camera realsense: pyrealsense2 is not installed ({exc}); {INSTALL_HINT}") from None
    return pyrealsense2


def _option(rs: Any, sensor: Any, option: Any, lo: float, hi: float, default: float) -> None:
    r = rs.option_range()
    r.min, r.max, r.step, r.default = lo, hi, 1.0, default
    sensor.add_option(option, r, True)


class SoftwareD435i:
    """One software device as librealsense sees a D435i (a new one per plug-in)."""

    def __init__(self, width: int, height: int, fps: float, intrinsics: tuple[float, float, float, float],
                 serial: str = SERIAL):
        rs = self.rs = _import_pyrealsense2()
        self.device = rs.software_device()
        # pyrealsense2 < 2.55 registers a name itself; registering again would append to it
        info = self.device.update_info if self.device.supports(rs.camera_info.name) else self.device.register_info
        info(rs.camera_info.name, "Intel RealSense D435I (software twin)")
        self.device.register_info(rs.camera_info.serial_number, serial)
        self.color = self.device.add_sensor("RGB Camera")
        self.color_profile = self.color.add_video_stream(self._video_stream(width, height, fps, intrinsics))
        _option(rs, self.color, rs.option.exposure, 1, 10000, 166)  # the D435i's RGB ranges and defaults
        _option(rs, self.color, rs.option.gain, 0, 128, 64)
        _option(rs, self.color, rs.option.enable_auto_exposure, 0, 1, 1)
        self.motion = self.device.add_sensor("Motion Module")
        self.gyro_profiles = {hz: self.motion.add_motion_stream(self._gyro_stream(hz, uid=1 + i))
                              for i, hz in enumerate(GYRO_RATES_HZ)}

    def _video_stream(self, width: int, height: int, fps: float, k: tuple[float, float, float, float]) -> Any:
        rs = self.rs
        intr = rs.intrinsics()
        intr.width, intr.height = width, height
        intr.fx, intr.fy, intr.ppx, intr.ppy = k
        intr.model, intr.coeffs = rs.distortion.inverse_brown_conrady, [0.0] * 5
        vs = rs.video_stream()
        vs.type, vs.index, vs.uid, vs.fmt, vs.bpp = rs.stream.color, 0, 0, rs.format.bgr8, 3
        vs.width, vs.height, vs.fps, vs.intrinsics = width, height, round(fps), intr
        return vs

    def _gyro_stream(self, hz: int, uid: int) -> Any:
        ms = self.rs.motion_stream()
        ms.type, ms.index, ms.uid, ms.fps, ms.fmt = self.rs.stream.gyro, 0, uid, hz, self.rs.format.motion_xyz32f
        return ms

    def streaming(self, sensor: Any) -> list:
        return list(sensor.get_active_streams())

    def push_color(self, image: np.ndarray, number: int, readout_s: float, mid_exposure_hw_us: int,
                   readout_hw_us: int) -> None:
        rs = self.rs
        self.color.set_metadata(rs.frame_metadata_value.sensor_timestamp, mid_exposure_hw_us)
        self.color.set_metadata(rs.frame_metadata_value.frame_timestamp, readout_hw_us)
        f = rs.software_video_frame()
        f.pixels, f.bpp, f.stride = image, 3, 3 * image.shape[1]
        f.timestamp, f.domain, f.frame_number = readout_s * 1e3, rs.timestamp_domain.global_time, number
        f.profile = self.color_profile.as_video_stream_profile()
        self.color.on_video_frame(f)

    def push_gyro(self, profile: Any, rate_xyz: np.ndarray, number: int, stamp_s: float) -> None:
        rs = self.rs
        v = rs.vector()
        v.x, v.y, v.z = (float(c) for c in rate_xyz)
        f = rs.software_motion_frame()
        f.data, f.timestamp, f.domain, f.frame_number = v, stamp_s * 1e3, rs.timestamp_domain.global_time, number
        f.profile = profile.as_motion_stream_profile()
        self.motion.on_motion_frame(f)


class RealsenseFeed:
    """Mixed into a rendering camera twin: frames and gyro samples go into a SoftwareD435i, not read_latest()."""

    def _init_feed(self, seed: int, gyro_noise: bool) -> None:
        idx = sim.SnakeIndex.of(self.model)
        self._idx = idx
        self._intrinsics = sim.camera_intrinsics(self.model, idx, self.width, self.height)
        self.twin_device = SoftwareD435i(self.width, self.height, 1.0 / self.period_s, self._intrinsics)
        self.unplugged = False
        self._gyro_seed, self._gyro_noise = seed, gyro_noise
        self._gyro: GyroTwin | None = None
        self.gyro_pushed = 0
        self.frames_pushed = 0

    # the driver's seams: where it finds devices, and the clock librealsense's global time is on
    def devices(self) -> list:
        return [] if self.unplugged else [self.twin_device.device]

    def system_clock(self) -> float:
        return self.clock() + SYSTEM_EPOCH_S

    def unplug(self) -> None:
        self.unplugged = True

    def replug(self) -> None:
        self.twin_device = SoftwareD435i(self.width, self.height, 1.0 / self.period_s, self._intrinsics)
        self.unplugged = False

    def capture(self) -> None:
        super().capture()
        self._push_gyro()

    def _hand_over(self, frame: Frame) -> None:
        dev = self.twin_device
        if self.unplugged or not dev.streaming(dev.color):
            return  # nobody is listening: the frame is lost, as on an unplugged cable
        exposure_us = dev.color.get_option(dev.rs.option.exposure) * COLOR_EXPOSURE_UNIT_US
        mid_us = round(frame.stamp_s * 1e6)  # the camera's hardware clock: µs since the run began
        readout_us = mid_us + round(exposure_us / 2)  # the readout starts when the exposure ends
        dev.push_color(frame.image, frame.frame_id, readout_us * 1e-6 + SYSTEM_EPOCH_S, mid_us, readout_us)
        self.frames_pushed += 1

    def _push_gyro(self) -> None:
        dev = self.twin_device
        active = [] if self.unplugged else dev.streaming(dev.motion)
        if not active:
            self._gyro = None
            return
        if self._gyro is None or self._gyro.rate_hz != active[0].fps():
            self._gyro = GyroTwin(active[0].fps(), self._gyro_seed, noisy=self._gyro_noise)
            self._camera_rate = CameraRate(self._idx)
        now = self.clock()
        for t, rate in self._gyro.advance(now, self._camera_rate(now, self.data), hold=True):
            self.gyro_pushed += 1
            dev.push_gyro(active[0], rate, self.gyro_pushed, t + SYSTEM_EPOCH_S)


class RealsenseTwinCamera(RealsenseFeed, RenderedCamera):
    """Lock-step: rendered in the loop's process, pushed into librealsense at once."""

    def __init__(self, *args, gyro_noise: bool = True, **kwargs):
        super().__init__(*args, **kwargs)
        self._init_feed(kwargs.get("seed", 0), gyro_noise)


class AsyncRealsenseTwinCamera(RealsenseFeed, AsyncRenderedCamera):
    """Real time: rendered in a worker process (AsyncRenderedCamera), pushed into librealsense on arrival."""

    def __init__(self, *args, gyro_noise: bool = True, **kwargs):
        super().__init__(*args, **kwargs)
        self._init_feed(kwargs.get("seed", 0), gyro_noise)

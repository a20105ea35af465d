"""The D435i's settings as data: how its options are scaled, which streams the driver asks for, how its IMU's
axes lie. librealsense names every value here; the driver only looks them up (the LeRobot control-table style).

Sources: librealsense's option ranges as the D435i's RGB sensor reports them (`rs-enumerate-devices -o`:
exposure 1..10000 in units of 100 µs, default 166; gain 0..128, default 64), its colour modes (640×480 BGR8
at 6/15/30/60 fps), its gyro rates (200 or 400 Hz), and the axes librealsense gives motion data in: the
depth camera's frame, x right, y down, z forward along the optical axis (docs/devices.md).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# option value = exposure_ms / this: the RGB sensor's exposure option counts 100 µs steps (UVC's exposure_absolute)
COLOR_EXPOSURE_UNIT_MS = 0.1
COLOR_STREAM = "color"
COLOR_FORMAT = "bgr8"  # what OpenCV delivers and Frame.image holds; librealsense converts from the camera's YUYV
GYRO_STREAM = "gyro"
GYRO_FORMAT = "motion_xyz32f"
GYRO_RATES_HZ = (200, 400)
GYRO_BUFFER_S = 2.0  # samples kept for a slow reader; older ones are dropped (and counted)

# librealsense's IMU axes (x right, y down, z forward) → the mount frame of GyroSample (x forward, y left,
# z up): forward = z, left = −x, up = −y. Rows are the mount axes.
IMU_TO_MOUNT = np.array([[0.0, 0.0, 1.0],
                         [-1.0, 0.0, 0.0],
                         [0.0, -1.0, 0.0]])

# `check`: how far the configured intrinsics may lie from the device's factory ones before the file is taken
# for another camera or another resolution (a chessboard calibration of the same camera lands within these)
INTRINSICS_FOCAL_TOLERANCE = 0.02  # relative, fx and fy
INTRINSICS_CENTRE_TOLERANCE_PX = 8.0  # cx and cy


@dataclass(frozen=True)
class ColorSettings:
    """What the driver writes to the colour sensor at every open (auto exposure off, then these)."""

    exposure_ms: float
    gain: float

    def exposure_option(self) -> float:
        return round(self.exposure_ms / COLOR_EXPOSURE_UNIT_MS)


@dataclass(frozen=True)
class FactoryIntrinsics:
    """The colour stream's intrinsics as the device reports them for the configured mode.

    `coeffs` in OpenCV's order (k1, k2, p1, p2, k3): librealsense's (inverse_)brown_conrady models use the
    same polynomial as OpenCV's plumb bob (realsense-ros publishes them as such); `model` is librealsense's name."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    coeffs: tuple[float, ...]
    model: str
    serial: str

OPENCV_COMPATIBLE_MODELS = ("none", "brown_conrady", "inverse_brown_conrady")

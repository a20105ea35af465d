"""`python -m calibration intrinsics --from-device [SERIAL]`: the RealSense's factory intrinsics of the colour
stream, written in our format (the OpenCV FileStorage YAML and the ROS camera_info beside it), with no board.

librealsense reports them per mode (the camera's calibration, scaled to the mode's size); its
(inverse_)brown_conrady coefficients are OpenCV's plumb bob (k1, k2, p1, p2, k3). A chessboard calibration
(`--images` / `--camera`) can still refine them; `python -m firmware_py check` compares the file in use with
these factory values.
"""
from __future__ import annotations

import argparse
import datetime as dt

from calibration.cli_common import InputError
from firmware_py.devices.base import DeviceError
from firmware_py.devices.realsense import d435i
from firmware_py.devices.realsense.camera import read_factory_intrinsics
from firmware_py.localization.intrinsics import (
    CameraIntrinsics,
    camera_info_path,
    write_camera_info,
    write_intrinsics,
)

DEFAULT_SIZE = (640, 480)


def run_from_device(args: argparse.Namespace, stream_size: tuple[int, int] | None, inject: dict) -> int:
    width, height = stream_size or args.camera_size or DEFAULT_SIZE
    try:
        factory = read_factory_intrinsics(args.from_device, width=width, height=height,
                                          devices=inject.get("realsense_devices"))
    except DeviceError as exc:
        raise InputError(f"--from-device: {exc}") from None
    if factory.model not in d435i.OPENCV_COMPATIBLE_MODELS:
        raise InputError(f"--from-device: the device's distortion model {factory.model} is not OpenCV's plumb bob")
    date = dt.datetime.now().astimezone().isoformat(timespec="seconds")
    intr = CameraIntrinsics(factory.fx, factory.fy, factory.cx, factory.cy, factory.coeffs, factory.width,
                            factory.height, 0.0, date)
    try:
        write_intrinsics(args.out, intr, {"source": f"factory intrinsics of RealSense {factory.serial}",
                                          "distortion_model": factory.model})
        write_camera_info(camera_info_path(args.out), intr)
    except OSError as e:
        raise InputError(f"--out: cannot write '{e.filename or args.out}' ({e.strerror})") from None
    print(f"RealSense {factory.serial} {factory.width}x{factory.height}: fx {factory.fx:.2f}  fy {factory.fy:.2f}  "
          f"cx {factory.cx:.2f}  cy {factory.cy:.2f} (px), {factory.model} "
          + " ".join(f"{c:.5g}" for c in factory.coeffs))
    print(f"wrote {args.out} (OpenCV) and {camera_info_path(args.out)} (ROS camera_info)")
    return 0

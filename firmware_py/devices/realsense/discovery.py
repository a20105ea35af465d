"""Finding the camera: pyrealsense2 imported on demand, devices from a librealsense context (or from whatever
the caller passes: the harness's software device), sensors chosen by the stream they offer."""
from __future__ import annotations

import importlib
from collections.abc import Callable, Sequence
from typing import Any, Protocol

from ..base import DeviceNotFound

INSTALL_HINT = ("pip install 'snake-pathfollow[realsense]' (pyrealsense2; aarch64 wheels for CPython 3.9, "
                "3.10 and 3.12: docs/operations.md), or use devices.camera.kind: v4l2")


def import_pyrealsense2(name: str) -> Any:
    """The pyrealsense2 module, or DeviceNotFound naming the camera and how to install it."""
    try:
        return importlib.import_module("pyrealsense2")
    except ImportError as exc:
        raise DeviceNotFound(f"{name}: pyrealsense2 is not installed ({exc}); {INSTALL_HINT}") from None


class DeviceSource(Protocol):
    """Where the driver finds devices: the seam the harness's software device plugs into."""

    def devices(self) -> Sequence[Any]: ...


class ContextDevices:
    """The devices of one librealsense context, kept for the driver's life: its devices-changed callback
    tells the driver at once when a camera is unplugged (`on_change(event)`, an rs.event_information)."""

    def __init__(self, rs: Any, on_change: Callable[[Any], None]):
        self._ctx = rs.context()
        self._ctx.set_devices_changed_callback(on_change)

    def devices(self) -> Sequence[Any]:
        return list(self._ctx.query_devices())


def stream_sensor(rs: Any, device: Any, stream: Any) -> Any:
    """The device's sensor that offers `stream` (rs.stream.color, rs.stream.gyro), or None. Chosen by what it
    streams, not by its extension type, which a software device's sensors do not carry."""
    for sensor in device.query_sensors():
        if any(p.stream_type() == stream for p in sensor.get_stream_profiles()):
            return sensor
    return None

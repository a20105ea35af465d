"""The RealSense D435i through librealsense (the optional extra `realsense`: pyrealsense2, imported when a
camera is opened). `d435i.py` holds the device's settings as data, `clock_map.py` maps its timestamps onto the
daemon's clock, `discovery.py` finds it, `camera.py` is the driver (docs/devices.md)."""
from .camera import RealsenseCamera
from .d435i import FactoryIntrinsics

__all__ = ["FactoryIntrinsics", "RealsenseCamera"]

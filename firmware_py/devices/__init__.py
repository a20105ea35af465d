"""Device layer: small interfaces (base), real drivers (camera_v4l2, realsense, dynamixel, maestro), typed errors.

Link supervision (retries, heartbeat, reconnect, torque recovery) is in `supervision/`, the frozen-frame
check in `frame_screen.py`; both report through a sink the daemon provides and import nothing above this layer.

Drivers are imported from their modules (e.g. `from firmware_py.devices.maestro import MaestroJointBus`) so
that importing the interfaces does not pull in OpenCV or the Dynamixel SDK.
"""
from .base import (
                   Camera,
                   Clock,
                   DeviceConfigError,
                   DeviceDisconnected,
                   DeviceError,
                   DeviceNotFound,
                   DeviceNotOpen,
                   DeviceTimeout,
                   Frame,
                   GyroSample,
                   JointBus,
                   LimitError,
                   ModelMismatch,
                   PanAxis,
                   PanStatus,
                   ProtocolError,
                   ServoStatusError,
)

__all__ = ["Camera", "Clock", "DeviceConfigError", "DeviceDisconnected", "DeviceError", "DeviceNotFound",
           "DeviceNotOpen", "DeviceTimeout", "Frame", "GyroSample", "JointBus", "LimitError", "ModelMismatch", "PanAxis",
           "PanStatus", "ProtocolError", "ServoStatusError"]

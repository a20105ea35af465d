"""Dynamixel AX-12A (Protocol 1.0): the camera pan axis."""
from .pan_axis import Ax12aPanAxis
from .pan_mount import PanCalibration

__all__ = ["Ax12aPanAxis", "PanCalibration"]

"""Controllers behind one interface: the ONNX policy, the line-of-sight baseline and the plain gait."""
from firmware_py.controllers.base import ControlInput, Controller, ControllerFault, ControlOutput
from firmware_py.controllers.gait_only import PlainGait
from firmware_py.controllers.los import LineOfSight, LosParams

__all__ = [
    "ControlInput",
    "ControlOutput",
    "Controller",
    "ControllerFault",
    "LineOfSight",
    "LosParams",
    "PlainGait",
]

from __future__ import annotations

from firmware_py.controllers.base import ControlInput, Controller, ControlOutput


class PlainGait(Controller):
    """Open loop: the gait with a constant offset (0 = straight ahead). For tests and bring-up."""

    name = "gait"

    def __init__(self, offset_rad: float = 0.0):
        self.offset_rad = float(offset_rad)

    def act(self, inp: ControlInput) -> ControlOutput:
        return ControlOutput(gait_offset_rad=self.offset_rad)

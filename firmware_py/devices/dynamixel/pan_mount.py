"""How the pan servo is mounted: servo ticks ↔ camera angle. Shared by the driver and the sim twin; the
config's `devices.pan` section extends it (firmware_py.config.PanDevCfg), so the fields are declared once."""
from __future__ import annotations

from dataclasses import dataclass

from firmware_py.schema import check_fields, spec

from .ax12a_table import POSITION_CENTRE_TICKS, POSITION_MAX_TICKS, TICKS_PER_RAD


@dataclass(frozen=True)
class PanCalibration:
    """The defaults serve tests and tools; the config must set both fields (`required`)."""

    # servo position with the camera straight along the head
    zero_ticks: float = spec(0, POSITION_MAX_TICKS, default=POSITION_CENTRE_TICKS, required=True)
    # +1 if servo ticks grow with the camera turning counter-clockwise (seen from above)
    direction: int = spec(choices=(-1, 1), default=1, required=True)

    def __post_init__(self) -> None:
        check_fields(self)

    def angle_to_ticks(self, angle_rad: float) -> float:
        """Unrounded, so callers decide how to round and check the range."""
        return self.zero_ticks + self.direction * angle_rad * TICKS_PER_RAD

    def ticks_to_angle(self, ticks: float) -> float:
        return self.direction * (ticks - self.zero_ticks) / TICKS_PER_RAD

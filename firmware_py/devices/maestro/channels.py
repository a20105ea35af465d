"""One joint's hobby servo on a Maestro channel: angle ↔ pulse width. Each entry of the config's
`devices.joints.channels` is one of these (the ranges below are the ones the loader checks)."""
from __future__ import annotations

import math
from dataclasses import dataclass

from firmware_py.schema import FieldError, check_fields, spec

# HS-5585MH: about 0.079° per µs of pulse width → 1 / radians(0.079) ≈ 725 µs per radian.
HS5585MH_US_PER_RAD = 1.0 / math.radians(0.079)


@dataclass(frozen=True)
class JointCalibration:
    """The defaults serve tests and tools; the config must set every field (`required`)."""

    channel: int = spec(0, 23)  # Maestro channel this joint's servo is plugged into
    neutral_us: float = spec(500.0, 2500.0, default=1500.0, required=True)  # pulse with the joint straight
    us_per_rad: float = spec(100.0, 2000.0, default=HS5585MH_US_PER_RAD, required=True)
    # +1 if a longer pulse turns the joint the positive way (docs/conventions)
    direction: int = spec(choices=(-1, 1), default=1, required=True)
    # refuse (LimitError) pulses outside [min_us, max_us]: mechanical end stops
    min_us: float = spec(500.0, 2500.0, default=800.0, required=True)
    max_us: float = spec(500.0, 2500.0, default=2200.0, required=True)

    def __post_init__(self) -> None:
        check_fields(self)
        if not self.min_us <= self.neutral_us <= self.max_us:
            raise FieldError("neutral_us", "min_us <= neutral_us <= max_us", self.neutral_us)

    def pulse_us(self, angle_rad: float) -> float:
        return self.neutral_us + self.direction * self.us_per_rad * angle_rad

    def angle_rad(self, pulse_us: float) -> float:
        return self.direction * (pulse_us - self.neutral_us) / self.us_per_rad

    def within_limits(self, pulse_us: float) -> bool:
        return self.min_us <= pulse_us <= self.max_us  # False for NaN

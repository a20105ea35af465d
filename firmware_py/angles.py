"""Angle arithmetic shared by the controllers and localisation (both import it; neither imports the other)."""
from __future__ import annotations

import math


def wrap_angle(a: float) -> float:
    """Wrap to [−π, π)."""
    return (float(a) + math.pi) % (2.0 * math.pi) - math.pi

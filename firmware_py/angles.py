"""Angle arithmetic shared by the controllers, localisation and the observation (all import it; none imports the
others). The one convention (docs/conventions.md): an angle is wrapped to [−π, π), so π itself maps to −π."""
from __future__ import annotations

import math
from typing import overload

import numpy as np
from numpy.typing import ArrayLike

TWO_PI = 2.0 * math.pi


@overload
def wrap_angle(a: float) -> float: ...


@overload
def wrap_angle(a: np.ndarray) -> np.ndarray: ...


@overload
def wrap_angle(a: ArrayLike) -> float | np.ndarray: ...


def wrap_angle(a: ArrayLike) -> float | np.ndarray:
    """`a` (rad) wrapped to [−π, π): a float for a number (the tick's scalars, no numpy call), an array of the
    same shape for an array (the batched environments, N robots at once)."""
    x = float(a) if isinstance(a, (int, float)) else np.asarray(a, dtype=float)
    w = (x + math.pi) % TWO_PI - math.pi
    # a hair below −π: x + π rounds to −1e-16 and `%` to exactly 2π, i.e. w = π; that is −π in [−π, π)
    return w - TWO_PI * (w >= math.pi)

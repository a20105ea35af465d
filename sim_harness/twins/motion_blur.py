"""Motion blur of the camera twin's frames: the image smeared along its motion over the exposure time.

A frame is rendered at the middle of its exposure. Over the exposure T the image moves by (u̇, v̇)·T pixels,
with (u̇, v̇) the motion at the image centre of a static point at depth Z straight ahead, from the camera's
angular velocity ω and velocity v in its optical axes (x right, y down, z forward; Ṗ = −ω × P − v):
    u̇ = f · (−ω_y − v_x / Z),   v̇ = f · (ω_x − v_y / Z).
ω_y is the camera's yaw rate (head yaw rate plus the pan's), which dominates: at 1 rad/s and f = 615 px a
10 ms exposure smears 6 px. Z is the distance to the nearest marker board ahead (the scene the detector
needs). One kernel per frame (the same smear everywhere: roll and the off-centre terms are second order),
a directional box filter (cv2.filter2D) applied only when the smear exceeds MIN_BLUR_PX.
"""
from __future__ import annotations

import math

import cv2
import numpy as np

MIN_BLUR_PX = 0.5  # below this the frame is left as rendered (no visible change, no cost)
MAX_BLUR_PX = 60.0  # a longer smear is clipped (the kernel's size and cost grow with it; no tag survives it)


def image_motion_px_s(focal_px: float, omega_rad_s: np.ndarray, velocity_m_s: np.ndarray,
                      depth_m: float) -> tuple[float, float]:
    """(u̇, v̇) in px/s at the image centre for a static point `depth_m` ahead (formula in the module doc)."""
    z = max(depth_m, 0.05)
    return (float(focal_px * (-omega_rad_s[1] - velocity_m_s[0] / z)),
            float(focal_px * (omega_rad_s[0] - velocity_m_s[1] / z)))


def blur_kernel(dx_px: float, dy_px: float) -> np.ndarray | None:
    """A normalised line kernel of the smear (dx, dy) px centred on the pixel, or None when it is too short."""
    length = math.hypot(dx_px, dy_px)
    if length < MIN_BLUR_PX:
        return None
    if length > MAX_BLUR_PX:
        dx_px, dy_px, length = dx_px * MAX_BLUR_PX / length, dy_px * MAX_BLUR_PX / length, MAX_BLUR_PX
    half = math.ceil(max(abs(dx_px), abs(dy_px)) / 2.0) + 1
    size = 2 * half + 1
    kernel = np.zeros((size, size), np.float32)
    n = max(2, math.ceil(4 * length))  # points along the segment, each split bilinearly over 4 pixels
    for s in np.linspace(-0.5, 0.5, n):
        x, y = half + s * dx_px, half + s * dy_px
        x0, y0 = math.floor(x), math.floor(y)
        fx, fy = x - x0, y - y0
        kernel[y0, x0] += (1 - fx) * (1 - fy)
        kernel[y0, x0 + 1] += fx * (1 - fy)
        kernel[y0 + 1, x0] += (1 - fx) * fy
        kernel[y0 + 1, x0 + 1] += fx * fy
    return kernel / kernel.sum()


def apply_blur(image: np.ndarray, smear_px: tuple[float, float] | None) -> np.ndarray:
    """`image` smeared by (dx, dy) px (in place where possible); unchanged when the smear is short or None."""
    kernel = None if smear_px is None else blur_kernel(*smear_px)
    if kernel is None:
        return image
    cv2.filter2D(image, -1, kernel, dst=image, borderType=cv2.BORDER_REPLICATE)
    return image

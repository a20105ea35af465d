"""Per-detection geometry and the localisation equations (paper eqs. 3–5, generalised in docs/localization.md).

Frames
- Camera (OpenCV): x right, y down, z along the optical axis. The camera is mounted level on the pan axis,
  so its y axis is the world's −z.
- Tag (pupil-apriltags): origin at the tag centre, x to the right and y down as seen facing the printed face,
  z into the board (away from a camera that faces it). A camera facing the tag squarely has pose_R = I.
  Corner order of a detection, in tag coordinates: (−s/2, +s/2), (+s/2, +s/2), (+s/2, −s/2), (−s/2, −s/2),
  i.e. bottom-left, bottom-right, top-right, top-left as seen facing the tag.
- pose_R, pose_t map tag to camera coordinates: X_cam = pose_R · X_tag + pose_t.
- World: x, y on the floor, z up, yaw counter-clockwise from +x.

θ_ac (rad) is the yaw of the board's "into" axis (tag z) relative to the optical axis, measured in the
camera's horizontal (x–z) plane, counter-clockwise seen from above (about the camera's up axis, −y):
θ_ac = atan2(−R[0,2], R[2,2]). So θ_ac = β_m − ψ_cam (docs/localization.md): θ_ac > 0 means the camera must turn left
(counter-clockwise) by θ_ac to face the marker squarely. In the real test images
(/work/shared/external/apriltag-rotation) θ_ac follows the file-name angle with the same sign.
"""
from __future__ import annotations

import math

import numpy as np

from firmware_py.angles import wrap_angle

PAN_LIMIT_RAD = math.radians(140.0)  # AX-12A used within ±140°


def theta_ac_rad(pose_R: np.ndarray) -> float:
    r = np.asarray(pose_R, dtype=float)
    return math.atan2(-r[0, 2], r[2, 2])


def distance_m(pose_t: np.ndarray) -> float:
    """Optical centre to tag centre."""
    return float(np.linalg.norm(np.ravel(pose_t)))


def camera_in_tag_m(pose_R: np.ndarray, pose_t: np.ndarray) -> np.ndarray:
    """Optical centre in the tag frame: −Rᵀt (its z is negative: the camera is in front of the face)."""
    r = np.asarray(pose_R, dtype=float)
    return -r.T @ np.ravel(pose_t).astype(float)


def level_frame_in_world(yaw_rad: float) -> np.ndarray:
    """Rotation whose columns are (right, down, forward) of a level viewer looking along world yaw `yaw_rad`.

    It is both R^w_cam for a level camera with yaw ψ and R^w_tgt for a vertical board with β (the camera
    faces the board squarely when the two coincide, which is why pose_R = I then).
    """
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([[s, 0.0, c], [-c, 0.0, s], [0.0, -1.0, 0.0]])


def tag_rotation_in_world(beta_rad: float) -> np.ndarray:
    """R^w_tgt for a vertical board that the camera faces squarely when looking along world yaw β."""
    return level_frame_in_world(beta_rad)


def camera_yaw_rad(beta_rad: float, theta_ac: float) -> float:
    """ψ_cam = β_m − θ_ac, the world yaw of the optical axis."""
    return wrap_angle(beta_rad - theta_ac)


def head_yaw_rad(beta_rad: float, theta_ac: float, pan_rad: float) -> float:
    """Eq. 4 generalised: θ_head = β_m − θ_ac − θ_PT, θ_PT the pan angle when the frame was captured."""
    return wrap_angle(beta_rad - theta_ac - pan_rad)


def camera_position_world_m(rotation_tag_to_world: np.ndarray, tag_position_m: np.ndarray,
                            cam_in_tag_m: np.ndarray) -> np.ndarray:
    """Eq. 5, first line: X^w_cam = R^w_tgt · X^tgt_cam + p^w_tgt."""
    return np.asarray(rotation_tag_to_world) @ np.asarray(cam_in_tag_m) + np.asarray(tag_position_m, dtype=float)


def head_position_world_m(camera_position_m: np.ndarray, cam_yaw_rad: float,
                          camera_ahead_of_pan_axis_m: float) -> np.ndarray:
    """Eq. 5, second line, for a level camera: X^w_head = X^w_cam + R^w_cam · X^cam_head, returned as (x, y).

    The head point is the pan axis; the optical centre sits `camera_ahead_of_pan_axis_m` ahead of it along the
    optical axis, so X^cam_head = (0, ·, −d) and R^w_cam · X^cam_head = −d·(cos ψ, sin ψ) on the floor. The
    height part is dropped: the head position is reported on the floor.
    """
    p = np.asarray(camera_position_m, dtype=float)
    d = float(camera_ahead_of_pan_axis_m)
    return np.array([p[0] - d * math.cos(cam_yaw_rad), p[1] - d * math.sin(cam_yaw_rad)])


def pan_command_rad(beta_rad: float, head_yaw: float, limit_rad: float = PAN_LIMIT_RAD) -> float:
    """θ_PT = wrap(β_m − θ_head), clamped to ±limit (eq. 3 generalised)."""
    return float(np.clip(wrap_angle(beta_rad - head_yaw), -limit_rad, limit_rad))


def required_pan_rad(theta_ac: float, pan_rad: float) -> float:
    """Pan angle that would face the marker squarely with the head where it was at capture.

    Equals wrap(β_m − θ_head) by eq. 4, without needing β: θ_ac + θ_PT.
    """
    return wrap_angle(theta_ac + pan_rad)

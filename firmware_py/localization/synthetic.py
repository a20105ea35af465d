"""Synthetic camera frames with tag36h11 boards warped in at exact poses (tests, benchmarks).

Pure OpenCV: the tag bitmap comes from cv2.aruco (its APRILTAG_36h11 dictionary holds the same codes, drawn
rotated by 180° relative to AprilTag's canonical orientation, so it is turned back here). The frame is
rendered at `supersample`× resolution and area-averaged down, which gives anti-aliased edges like a real
lens would; pixel centres stay at integer coordinates in both images.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike

from .geometry import level_frame_in_world
from .intrinsics import CameraIntrinsics
from .tag_image import tag_square

_TAG_BITS = 8  # black square side in bits (6×6 data + 1-bit black border)
_QUIET_BITS = 1  # white margin around the black square, in bits


@dataclass(frozen=True)
class TagPlacement:
    tag_id: int
    pose_R: np.ndarray  # tag → camera (pupil-apriltags tag frame, see geometry.py)
    pose_t: np.ndarray  # tag centre in the camera frame, m


def tag_texture(tag_id: int, px_per_bit: int = 16) -> np.ndarray:
    """Board face (black square plus white margin) with row 0 at the top, column 0 at the left, facing it."""
    tag = tag_square(tag_id, px_per_bit, "tag36h11")
    m = _QUIET_BITS * px_per_bit
    return cv2.copyMakeBorder(tag, m, m, m, m, cv2.BORDER_CONSTANT, value=255)


def render_tags(intr: CameraIntrinsics, placements: list[TagPlacement], tag_size_m: float,
                background: int = 140, supersample: int = 4, black: int = 25, white: int = 230) -> np.ndarray:
    """Grey uint8 frame of size intr.width × intr.height; no lens distortion is simulated."""
    if intr.width is None or intr.height is None:
        raise ValueError("render_tags needs intrinsics with width and height")
    f = int(supersample)
    w, h = intr.width * f, intr.height * f
    k = np.array([[intr.fx * f, 0, intr.cx * f + (f - 1) / 2], [0, intr.fy * f, intr.cy * f + (f - 1) / 2], [0, 0, 1]])
    # a gentle gradient so the background is not a flat field the threshold step never sees in practice
    col = background + 10.0 * (np.arange(h, dtype=np.float32) / h - 0.5)
    row = 20.0 * (np.arange(w, dtype=np.float32) / w - 0.5)
    frame = np.add.outer(col, row).astype(np.uint8)
    for p in placements:
        tex = tag_texture(p.tag_id)
        tex = (black + (white - black) * (tex.astype(np.float32) / 255.0)).astype(np.uint8)
        n = tex.shape[0]
        half = 0.5 * tag_size_m * (_TAG_BITS + 2 * _QUIET_BITS) / _TAG_BITS
        obj = np.array([[-half, -half, 0], [half, -half, 0], [half, half, 0], [-half, half, 0]], dtype=np.float64)
        cam = obj @ np.asarray(p.pose_R).T + np.ravel(p.pose_t)
        if np.any(cam[:, 2] <= 1e-3):
            raise ValueError(f"tag {p.tag_id} is not entirely in front of the camera")
        rvec, _ = cv2.Rodrigues(np.asarray(p.pose_R, dtype=np.float64))
        img_pts, _ = cv2.projectPoints(obj, rvec, np.ravel(p.pose_t).astype(np.float64), k, None)
        # texture edge coordinates 0 and n are pixel centres −0.5 and n − 0.5
        src = np.array([[-0.5, -0.5], [n - 0.5, -0.5], [n - 0.5, n - 0.5], [-0.5, n - 0.5]], dtype=np.float32)
        hmat = cv2.getPerspectiveTransform(src, img_pts.reshape(4, 2).astype(np.float32))
        cv2.warpPerspective(tex, hmat, (w, h), dst=frame, flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_TRANSPARENT)
    return cv2.resize(frame, (intr.width, intr.height), interpolation=cv2.INTER_AREA)


def tag_corners_px(intr: CameraIntrinsics, placement: TagPlacement, tag_size_m: float) -> np.ndarray:
    """True corners of the black square, in the detector's order (see geometry.py)."""
    s = tag_size_m / 2
    obj = np.array([[-s, s, 0], [s, s, 0], [s, -s, 0], [-s, -s, 0]], dtype=np.float64)
    rvec, _ = cv2.Rodrigues(np.asarray(placement.pose_R, dtype=np.float64))
    pts, _ = cv2.projectPoints(obj, rvec, np.ravel(placement.pose_t).astype(np.float64), intr.matrix, None)
    return pts.reshape(4, 2)


# -- forward model: where a marker appears for a given head pose (the inverse of the estimator) ------------
def camera_pose_world(head_xy_m: Sequence[float] | np.ndarray, head_yaw_rad: float, pan_rad: float, camera_ahead_of_pan_axis_m: float,
                      camera_height_m: float) -> tuple[np.ndarray, float]:
    """Optical centre (x, y, z) in the world and the camera's world yaw, for a level camera on the pan axis."""
    psi = head_yaw_rad + pan_rad
    d = camera_ahead_of_pan_axis_m
    pos = np.array([head_xy_m[0] + d * np.cos(psi), head_xy_m[1] + d * np.sin(psi), camera_height_m])
    return pos, float(psi)


def tag_pose_in_camera(rotation_tag_to_world: np.ndarray, tag_position_m: ArrayLike, camera_position_m: ArrayLike,
                       camera_yaw: float) -> tuple[np.ndarray, np.ndarray]:
    """(pose_R, pose_t) the detector should report for this tag seen by a level camera at this pose."""
    r_cam_w = level_frame_in_world(camera_yaw)
    pose_r = r_cam_w.T @ np.asarray(rotation_tag_to_world)
    pose_t = r_cam_w.T @ (np.asarray(tag_position_m, dtype=float) - np.asarray(camera_position_m, dtype=float))
    return pose_r, pose_t

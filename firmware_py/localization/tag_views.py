"""One detection seen against the map: relabelled for the board as mounted, and turned into solver starts.

Both use only the detection and its map entry; the estimator combines them over all visible markers.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from firmware_py.angles import wrap_angle

from .detector import Detection
from .geometry import camera_in_tag_m, camera_position_world_m, camera_yaw_rad, theta_ac_rad
from .marker_map import Marker

_ROLL = np.array([[(i + k) % 4 for i in range(4)] for k in range(4)])  # row k: detected index of corner i
_QUARTER_TURN = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # tag (x, y) → (y, −x)


def upright(d: Detection) -> Detection:
    """The detection relabelled for the board as mounted: corners in the order of geometry.py, pose to match.

    The detector labels the corners by the printed code, so a board printed or hung turned by a quarter-turn
    multiple gets its corners (and pupil-apriltags pose) turned with it: boards drawn by OpenCV's aruco
    module as is come out turned by 180° against AprilTag's own images. A level camera sees a vertical
    board's top edge above its bottom edge, so the turn is found from the image: the labelling whose "top"
    corners (3, 2) are highest wins. With k quarter-turns, canonical corner i is detected corner (i + k) mod 4
    and R_canonical = R_detected · Q^k, Q the quarter-turn above.
    """
    c = d.corners_px
    y = c[:, 1]
    # rise[k]: how far the top edge is above the bottom edge (pixels, up > 0) when relabelled by k turns
    rise = y[_ROLL[:, 0]] + y[_ROLL[:, 1]] - y[_ROLL[:, 2]] - y[_ROLL[:, 3]]
    k = int(np.argmax(rise))
    if k == 0:
        return d
    # a pose not solved yet is solved later from the relabelled corners, which gives this same turn
    pose = d.pose and dataclasses.replace(d.pose, R=d.pose.R @ np.linalg.matrix_power(_QUARTER_TURN, k))
    return dataclasses.replace(d, corners_px=c[_ROLL[k]], pose=pose)


def solver_starts(marker: Marker, d: Detection, height_m: float, prior_yaw: float | None) -> list[tuple]:
    """Solver starts (x, y, z, ψ) from one detection: its own pose, that pose's mirror, and the yaw prior's."""
    cam = camera_position_world_m(marker.rotation_tag_to_world, marker.position_m, camera_in_tag_m(d.pose_R, d.pose_t))
    psi = camera_yaw_rad(marker.beta_rad, theta_ac_rad(d.pose_R))
    out = [(cam[0], cam[1], height_m, psi)]
    # The other near-square minimum: the camera mirrored about the board's normal line, still seeing the tag
    # at the same bearing (so ψ turns by the change of the sight line's direction).
    n = np.array([math.cos(marker.facing_yaw_rad), math.sin(marker.facing_yaw_rad)])
    r = cam[:2] - marker.position_m[:2]
    r2 = 2.0 * float(r @ n) * n - r
    turn = math.atan2(-r2[1], -r2[0]) - math.atan2(-r[1], -r[0])
    out.append((marker.position_m[0] + r2[0], marker.position_m[1] + r2[1], height_m, wrap_angle(psi + turn)))
    if prior_yaw is not None:  # bearing and range of the tag centre are good even when its rotation is not
        t = np.ravel(d.pose_t)
        sight = prior_yaw + math.atan2(-t[0], t[2])
        rng = math.hypot(t[0], t[2])
        out.append((marker.position_m[0] - rng * math.cos(sight), marker.position_m[1] - rng * math.sin(sight),
                    height_m, prior_yaw))
    return out

"""The pan aims at the board (our rule) or square to it (the paper's)."""
import math

import numpy as np
import pytest

from firmware_py.localization.estimator import HeadGeometry, LocalizationEstimator
from firmware_py.localization.marker_map import marker_map_from_dict

MAP = marker_map_from_dict({"tag_family": "tag36h11", "tag_size_m": 0.24, "markers": [
    {"id": 0, "position_m": [2.0, 3.3, 0.25], "facing_yaw_rad": -math.pi / 2},  # a board of two tags
    {"id": 1, "position_m": [2.4, 3.3, 0.25], "facing_yaw_rad": -math.pi / 2},
    {"id": 2, "position_m": [-2.5, 0.0, 0.25], "facing_yaw_rad": 0.0},
]})


def estimator(aim):
    est = LocalizationEstimator(MAP, HeadGeometry(0.03, 0.12), aim=aim)
    est.marker_id = 0
    return est


def test_marker_aim_looks_at_the_board_centre_between_its_tags():
    est = estimator("marker")
    head_xy, head_yaw = np.array([0.0, 0.0]), 0.3
    bearing = math.atan2(3.3, 2.2)  # to (2.2, 3.3), midway between tags 0 and 1
    assert est.pan_command(head_yaw, head_xy) == pytest.approx(bearing - head_yaw)


def test_square_aim_is_the_papers_rule():
    est = estimator("square")
    assert est.pan_command(0.3, np.array([0.0, 0.0])) == pytest.approx(math.pi / 2 - 0.3)  # β − θ_head


def test_hands_over_to_a_board_in_reach_before_the_current_one_is_lost():
    est = estimator("marker")
    est.marker_id = 2  # behind the robot: beyond the pan's reach
    cmd = est.pan_command(0.0, np.array([0.0, -0.1]))
    assert est.marker_id in (0, 1)
    assert cmd == pytest.approx(math.atan2(3.4, 2.2))


def test_a_board_behind_with_no_other_waits_at_the_limit_on_its_side():
    only_behind = marker_map_from_dict({"tag_family": "tag36h11", "tag_size_m": 0.24, "markers": [
        {"id": 2, "position_m": [-2.5, 0.0, 0.25], "facing_yaw_rad": 0.0}]})
    est = LocalizationEstimator(only_behind, HeadGeometry(0.03, 0.12), aim="marker")
    est.marker_id = 2
    assert est.pan_command(0.0, np.array([0.0, 0.1])) == pytest.approx(-est.pan_limit_rad)  # bearing −177°
    # drifting across the line behind the robot the bearing flips to +177°: the pan must not swing round
    assert est.pan_command(0.0, np.array([0.0, -0.1])) == pytest.approx(-est.pan_limit_rad)


def test_obliqueness_is_zero_face_on_and_grows_sideways():
    est = estimator("marker")
    board0 = MAP.get(0)
    assert est.pan.obliqueness(board0, (2.2, 0.0)) == pytest.approx(0.0, abs=1e-9)
    assert est.pan.obliqueness(board0, (2.2 + 3.3, 0.0)) == pytest.approx(math.pi / 4)

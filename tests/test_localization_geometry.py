"""Localisation math (eqs. 3–5 generalised) against hand-computed and exact synthetic poses."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_py.localization import (
    HeadGeometry,
    Marker,
    camera_in_tag_m,
    head_pose_from_detection,
    theta_ac_rad,
)
from firmware_py.localization.geometry import (
    PAN_LIMIT_RAD,
    level_frame_in_world,
    pan_command_rad,
    required_pan_rad,
    wrap_angle,
)
from firmware_py.localization.synthetic import camera_pose_world, tag_pose_in_camera

GEOM = HeadGeometry(camera_ahead_of_pan_axis_m=0.05, camera_height_m=0.25)


def _ang_diff(a, b):
    return abs(wrap_angle(a - b))


def test_hand_computed_square_view():
    # Marker on a wall at x = 2 m, face pointing −x (facing_yaw π) so β = 0. Head at the origin with yaw 0.2,
    # pan −0.2: the camera looks along +x and faces the marker squarely from (0.05, 0, 0.25).
    m = Marker(7, np.array([2.0, 0.0, 0.25]), math.pi)
    assert m.beta_rad == pytest.approx(0.0, abs=1e-15)
    pose_r, pose_t = np.eye(3), np.array([0.0, 0.0, 1.95])
    p = head_pose_from_detection(m, pose_r, pose_t, pan_rad=-0.2, geometry=GEOM, stamp_s=3.0)
    assert (p.x_m, p.y_m) == pytest.approx((0.0, 0.0), abs=1e-12)
    assert p.yaw_rad == pytest.approx(0.2, abs=1e-12)
    assert p.theta_ac_rad == pytest.approx(0.0, abs=1e-12)
    assert p.camera_z_m == pytest.approx(0.25, abs=1e-12)
    assert p.distance_m == pytest.approx(1.95)
    assert (p.marker_id, p.stamp_s) == (7, 3.0)


def test_hand_computed_oblique_view():
    # Paper's marker: β = π/2 (face points −y, on a wall at y = 3). Camera at (0.5, 0, 0.25) with yaw
    # π/2 − 0.3, i.e. turned 0.3 rad clockwise from square: it must turn left by 0.3, so θ_ac = +0.3.
    m = Marker(1, np.array([0.0, 3.0, 0.25]), -math.pi / 2)
    psi = math.pi / 2 - 0.3
    r, t = tag_pose_in_camera(m.rotation_tag_to_world, m.position_m, [0.5, 0.0, 0.25], psi)
    # by hand: tag z (world +y) in camera coordinates is (−sin 0.3, 0, cos 0.3)
    assert r[:, 2] == pytest.approx([-math.sin(0.3), 0.0, math.cos(0.3)], abs=1e-12)
    assert theta_ac_rad(r) == pytest.approx(0.3, abs=1e-12)
    # eq. 4 with θ_PT = 0.1: θ_head = π/2 − 0.3 − 0.1
    p = head_pose_from_detection(m, r, t, pan_rad=0.1, geometry=GEOM)
    assert p.yaw_rad == pytest.approx(math.pi / 2 - 0.4, abs=1e-12)
    # head (pan axis) is 0.05 m behind the optical centre along the optical axis
    assert (p.x_m, p.y_m) == pytest.approx((0.5 - 0.05 * math.cos(psi), -0.05 * math.sin(psi)), abs=1e-12)


def test_square_view_gives_identity_pose():
    m = Marker(0, np.array([1.0, 2.0, 0.3]), 0.7)
    cam = m.position_m - 1.5 * np.array([math.cos(m.beta_rad), math.sin(m.beta_rad), 0.0])
    r, t = tag_pose_in_camera(m.rotation_tag_to_world, m.position_m, cam, m.beta_rad)
    assert r == pytest.approx(np.eye(3), abs=1e-12)
    assert t == pytest.approx([0.0, 0.0, 1.5], abs=1e-12)


def test_frames_are_right_handed_rotations():
    for yaw in (-3.0, -1.0, 0.0, 0.4, 2.9):
        r = level_frame_in_world(yaw)
        assert r.T @ r == pytest.approx(np.eye(3), abs=1e-12)
        assert np.linalg.det(r) == pytest.approx(1.0)


@settings(max_examples=200, deadline=None)
@given(x=st.floats(-6, 6), y=st.floats(-6, 6), yaw=st.floats(-math.pi, math.pi),
       pan=st.floats(-PAN_LIMIT_RAD, PAN_LIMIT_RAD), mx=st.floats(-8, 8), my=st.floats(-8, 8),
       mz=st.floats(0.0, 1.0), facing=st.floats(-4, 4), ahead=st.floats(-0.1, 0.1), height=st.floats(0.05, 0.5))
def test_round_trip_exact_pose(x, y, yaw, pan, mx, my, mz, facing, ahead, height):
    g = HeadGeometry(ahead, height)
    m = Marker(3, np.array([mx, my, mz]), facing)
    cam, psi = camera_pose_world((x, y), yaw, pan, ahead, height)
    r, t = tag_pose_in_camera(m.rotation_tag_to_world, m.position_m, cam, psi)
    p = head_pose_from_detection(m, r, t, pan, g)
    assert abs(p.x_m - x) < 1e-9 and abs(p.y_m - y) < 1e-9
    assert _ang_diff(p.yaw_rad, yaw) < 1e-9
    assert abs(p.camera_z_m - height) < 1e-9
    # the required pan θ_ac + θ_PT is β − θ_head (eq. 4 rearranged)
    assert _ang_diff(required_pan_rad(p.theta_ac_rad, pan), m.beta_rad - yaw) < 1e-9


def test_camera_in_tag_is_minus_rt_t():
    rng = np.random.default_rng(0)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.linalg.det(q))
    t = np.array([0.1, -0.2, 1.3])
    c = camera_in_tag_m(q, t)
    assert q @ c + t == pytest.approx(np.zeros(3), abs=1e-12)


@pytest.mark.parametrize("beta, head, expected", [
    (math.pi / 2, 0.0, math.pi / 2),  # paper's marker, head along +x: pan left 90°
    (math.pi / 2, math.pi / 2, 0.0),  # facing it already
    (0.0, 0.3, -0.3),  # eq. 3: θ_PT = −θ_head in the marker's frame
    (3.0, -3.0, 6.0 - 2 * math.pi),  # wrap-around: −0.283, not +6.0 clamped
    (-3.0, 3.0, 2 * math.pi - 6.0),
    (math.pi, -0.2, -PAN_LIMIT_RAD),  # wrap(π + 0.2) = −2.94, beyond −140°: clamped
    (math.pi, 0.2, PAN_LIMIT_RAD),
    (2.4, 0.0, 2.4),  # inside the limit, untouched
    (2.5, 0.0, PAN_LIMIT_RAD),
])
def test_pan_command_wraps_then_clamps(beta, head, expected):
    assert pan_command_rad(beta, head) == pytest.approx(expected, abs=1e-12)


def test_pan_limit_is_140_degrees():
    assert pytest.approx(2.443, abs=1e-3) == PAN_LIMIT_RAD
    assert pan_command_rad(math.pi, 0.0, limit_rad=1.0) == -1.0  # wrap(π) = −π, then clamped


def test_wrap_angle_range():
    for a in np.linspace(-20, 20, 401):
        w = wrap_angle(a)
        assert -math.pi <= w < math.pi
        assert math.isclose(math.cos(w), math.cos(a), abs_tol=1e-9)
        assert math.isclose(math.sin(w), math.sin(a), abs_tol=1e-9)

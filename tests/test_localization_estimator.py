"""Estimator: what each fix reports (the markers used, most prominent first), unknown tags, ageing; and with
the pan's owner beside it, as the Localizer holds them, the marker choice, the pan command, the sweep."""
import math

import cv2
import numpy as np
import pytest

from firmware_py.localization import (
    CameraIntrinsics,
    Detection,
    EstimatorTuning,
    HeadGeometry,
    LocalizationEstimator,
    Marker,
    MarkerMap,
    search_pan_angle,
)
from firmware_py.localization.detector import TagPose
from firmware_py.localization.geometry import PAN_LIMIT_RAD, wrap_angle
from firmware_py.localization.pan_aim import PanAim
from firmware_py.localization.synthetic import camera_pose_world, tag_pose_in_camera

K = CameraIntrinsics(615.0, 615.0, 320.0, 240.0, (), 640, 480)
# The marker-choice poses below put some tags outside a 640×480 frame (a perfect detector with an unbounded
# image plane); without an image size the estimator's frame-edge filter is off, so those stay usable.
K_UNBOUNDED = CameraIntrinsics(615.0, 615.0, 320.0, 240.0, ())
GEOM = HeadGeometry(camera_ahead_of_pan_axis_m=0.04, camera_height_m=0.25, height_tolerance_m=0.1)
SIZE_M = 0.24
# two boards on the wall y = 3 (faces point −y, β = π/2) and one on the wall x = 6 (face −x, β = 0)
MAP = MarkerMap("tag36h11", SIZE_M, {
    0: Marker(0, np.array([0.0, 3.0, 0.25]), -math.pi / 2),
    1: Marker(1, np.array([1.0, 3.0, 0.25]), -math.pi / 2),
    2: Marker(2, np.array([6.0, 0.0, 0.25]), math.pi),
})


def seen(tag_id, head_xy, head_yaw, pan, marker=None, margin=50.0, height=GEOM.camera_height_m):
    """The Detection a perfect detector would report for map marker `tag_id` (or `marker`)."""
    m = marker or MAP.markers[tag_id]
    cam, psi = camera_pose_world(head_xy, head_yaw, pan, GEOM.camera_ahead_of_pan_axis_m, height)
    r, t = tag_pose_in_camera(m.rotation_tag_to_world, m.position_m, cam, psi)
    s = SIZE_M / 2
    obj = np.array([[-s, s, 0], [s, s, 0], [s, -s, 0], [-s, -s, 0]])
    px, _ = cv2.projectPoints(obj, cv2.Rodrigues(r)[0], t, K.matrix, None)
    px = px.reshape(4, 2)
    return Detection(m.id, "tag36h11", px, px.mean(axis=0), np.eye(3), margin, 0, SIZE_M, pose=TagPose(r, t, 0.0))


def est():
    return LocalizationEstimator(MAP, GEOM, tuning=EstimatorTuning(switch_margin_deg=15.0), intrinsics=K_UNBOUNDED)


class Tracked:
    """The estimator and the pan's owner as the Localizer wires them: the fix reports against the followed
    board, then the owner decides on it (aim "square", the paper's rule)."""

    def __init__(self, estimator=None):
        self.e = estimator or est()
        self.pan = PanAim(MAP, PAN_LIMIT_RAD, math.radians(15.0), "square")

    def update(self, dets, pan, stamp_s):
        p = self.e.update(dets, pan, stamp_s, followed_id=self.pan.followed_id)
        if p is not None:
            self.pan.on_fix(p.marker_ids, (p.x_m, p.y_m), p.yaw_rad)
        return p

    def pan_command(self, head_yaw_rad):
        return self.pan.command(0.0, head_yaw_rad, None) if self.pan.followed_id is not None else None


def test_single_marker_pose():
    e = Tracked()
    p = e.update([seen(0, (0.2, 0.5), 1.2, 0.3)], 0.3, stamp_s=1.0)
    assert p is not None and p.marker_id == 0 and p.marker_ids == (0,)
    assert (p.x_m, p.y_m, p.yaw_rad) == pytest.approx((0.2, 0.5, 1.2), abs=1e-4)
    assert e.pan.followed_id == 0


def test_unknown_and_weak_tags_ignored():
    e = Tracked(LocalizationEstimator(MAP, GEOM, tuning=EstimatorTuning(min_decision_margin=20.0),
                                      intrinsics=K_UNBOUNDED))
    stranger = seen(0, (0.0, 0.5), 1.5, 0.0, marker=Marker(99, np.array([0.3, 3.0, 0.25]), -math.pi / 2))
    assert e.update([stranger], 0.0, 1.0) is None
    assert e.update([seen(0, (0.0, 0.5), 1.5, 0.0, margin=5.0)], 0.0, 1.0) is None
    assert e.pan.followed_id is None and e.e.last is None
    p = e.update([stranger, seen(1, (0.0, 0.5), 1.5, 0.0)], 0.0, 1.1)
    assert p.marker_id == 1


def test_implausible_camera_height_rejected():
    e = est()
    # a pose that puts the camera 0.5 m up (e.g. a misread tag size) is not used
    assert e.update([seen(0, (0.0, 0.5), 1.5, 0.0, height=0.75)], 0.0, 1.0) is None


def test_first_choice_is_largest_in_range():
    e = Tracked()
    head, yaw, pan = (0.9, 1.0), 1.6, 0.0  # nearer marker 1 than marker 0
    dets = [seen(0, head, yaw, pan), seen(1, head, yaw, pan)]
    assert dets[1].area_px > dets[0].area_px
    p = e.update(dets, pan, 1.0)
    assert p.marker_id == 1 and p.marker_ids == (1, 0) and e.pan.followed_id == 1  # most prominent first


def test_keeps_current_marker_while_visible_and_in_range():
    e = Tracked()
    e.update([seen(0, (0.0, 1.0), 1.6, 0.0)], 0.0, 1.0)
    assert e.pan.followed_id == 0
    # marker 1 is now closer (bigger), but marker 0 is still visible and reachable: no switch
    head = (0.9, 1.0)
    dets = [seen(1, head, 1.6, 0.0), seen(0, head, 1.6, 0.0)]
    assert dets[0].area_px > dets[1].area_px
    p = e.update(dets, 0.0, 1.1)
    assert p.marker_id == 0 and e.pan.followed_id == 0  # reported against the board the pan follows
    assert (p.x_m, p.y_m) == pytest.approx(head, abs=1e-4)


def test_switches_when_current_marker_needs_too_much_pan():
    e = Tracked()
    head = (5.0, 0.0)
    e.update([seen(0, head, 0.0, 2.0)], 2.0, 1.0)
    assert e.pan.followed_id == 0
    # head yaw −0.8: marker 0 (β = π/2) would need pan 2.37 rad > 140° − 15°; marker 2 (β = 0) needs 0.8
    dets = [seen(0, head, -0.8, 2.0), seen(2, head, -0.8, 2.0)]
    p = e.update(dets, 2.0, 1.1)
    assert e.pan.followed_id == 2 and set(p.marker_ids) == {0, 2}
    assert p.yaw_rad == pytest.approx(-0.8, abs=1e-4)
    assert e.pan_command(p.yaw_rad) == pytest.approx(0.8, abs=1e-4)


def test_out_of_range_marker_still_used_when_alone():
    e = Tracked()
    p = e.update([seen(0, (5.0, 0.0), -0.8, 2.0)], 2.0, 1.0)
    assert p is not None and p.marker_id == 0 and e.pan.followed_id == 0


def test_ageing_and_out_of_order_frames():
    e = est()
    assert e.age_s(10.0) == math.inf
    e.update([seen(0, (0.0, 1.0), 1.6, 0.0)], 0.0, stamp_s=2.0)
    assert e.age_s(2.5) == pytest.approx(0.5)
    assert e.update([], 0.0, 3.0) is None  # nothing seen: the estimate ages
    assert e.age_s(3.0) == pytest.approx(1.0)
    assert e.update([seen(0, (0.0, 1.0), 1.6, 0.0)], 0.0, stamp_s=1.5) is None  # older than the last
    assert e.last.stamp_s == 2.0
    e.reset()
    assert e.age_s(3.0) == math.inf


def test_pan_command_for_chosen_marker():
    e = Tracked()
    assert e.pan_command(0.0) is None
    p = e.update([seen(0, (0.0, 1.0), 1.3, 0.2)], 0.2, 1.0)
    assert e.pan_command(p.yaw_rad) == pytest.approx(math.pi / 2 - 1.3, abs=1e-4)
    assert e.pan_command(-math.pi / 2 + 0.1) == pytest.approx(PAN_LIMIT_RAD)  # π − 0.1 → clamped to +140°
    # β − θ_head wraps to −π + 0.1: still behind, so the pan waits at the limit it is at, not swinging round
    assert e.pan_command(-math.pi / 2 - 0.1) == pytest.approx(PAN_LIMIT_RAD)
    assert e.pan_command(3.0) == pytest.approx(wrap_angle(math.pi / 2 - 3.0))


def test_search_sweep_covers_limits_and_starts_where_told():
    lim, rate = PAN_LIMIT_RAD, 1.0
    assert search_pan_angle(0.0, start_rad=0.5, direction=1, sweep_rad_s=rate) == pytest.approx(0.5)
    assert search_pan_angle(0.1, start_rad=0.5, direction=1, sweep_rad_s=rate) == pytest.approx(0.6)
    assert search_pan_angle(0.1, start_rad=0.5, direction=-1, sweep_rad_s=rate) == pytest.approx(0.4)
    ts = np.arange(0.0, 4 * lim / rate + 0.01, 0.01)
    a = np.array([search_pan_angle(t, 0.5, 1, rate) for t in ts])
    assert a.max() == pytest.approx(lim, abs=0.02) and a.min() == pytest.approx(-lim, abs=0.02)
    assert np.all(np.abs(a) <= lim + 1e-12)
    assert np.abs(np.diff(a)).max() <= rate * 0.01 + 1e-9  # continuous, at the sweep rate
    assert search_pan_angle(4 * lim / rate, 0.5, 1, rate) == pytest.approx(0.5)  # periodic
    assert abs(search_pan_angle(1.0, start_rad=5.0)) <= lim  # a start beyond the limit is clamped

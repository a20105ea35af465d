"""Rendered frames (tag warped in at an exact pose) through the real detector: head pose, ROI, distortion."""
import math

import cv2
import numpy as np
import pytest

from firmware_py.localization import (
    CameraIntrinsics,
    HeadGeometry,
    LocalizationEstimator,
    Marker,
    MarkerMap,
    TagDetector,
    wrap_angle,
)
from firmware_py.localization.synthetic import (
    TagPlacement,
    camera_pose_world,
    render_tags,
    tag_corners_px,
    tag_pose_in_camera,
)

K = CameraIntrinsics(615.0, 615.0, 320.0, 240.0, (), 640, 480)
SIZE_M = 0.24
GEOM = HeadGeometry(camera_ahead_of_pan_axis_m=0.04, camera_height_m=0.25, height_tolerance_m=0.05)
MAP = MarkerMap("tag36h11", SIZE_M, {
    5: Marker(5, np.array([2.0, 3.0, 0.25]), -math.pi / 2),  # β = π/2
    6: Marker(6, np.array([2.6, 3.0, 0.25]), -math.pi / 2),
})


def noisy(img, seed):
    rng = np.random.default_rng(seed)
    return np.clip(img + rng.normal(0.0, 2.0, img.shape), 0, 255).astype(np.uint8)


def view(head_xy, head_yaw, pan, ids=(5,), extra=()):
    """Frame seen from this head pose, with the given map markers (and extra (Marker) strangers)."""
    cam, psi = camera_pose_world(head_xy, head_yaw, pan, GEOM.camera_ahead_of_pan_axis_m, GEOM.camera_height_m)
    placements = []
    for m in [MAP.markers[i] for i in ids] + list(extra):
        r, t = tag_pose_in_camera(m.rotation_tag_to_world, m.position_m, cam, psi)
        placements.append(TagPlacement(m.id, r, t))
    return render_tags(K, placements, SIZE_M), placements


def head_for(marker, dist_m, theta_ac, bearing_off, pan):
    """Head pose whose camera is dist_m from the marker, θ_ac off square, marker bearing_off off its axis."""
    psi = marker.beta_rad - theta_ac
    cam = marker.position_m[:2] - dist_m * np.array([math.cos(psi + bearing_off), math.sin(psi + bearing_off)])
    head = cam - GEOM.camera_ahead_of_pan_axis_m * np.array([math.cos(psi), math.sin(psi)])
    return float(head[0]), float(head[1]), wrap_angle(psi - pan)


# (distance m, θ_ac, bearing offset, pan): 0.8–1.2 m away, 0.15–0.45 rad off square
POSES = [(0.8, 0.3, 0.1, 0.4), (1.0, -0.45, -0.2, -0.3), (1.2, 0.15, 0.0, 1.2), (1.1, -0.2, 0.15, -2.0)]


@pytest.mark.parametrize("dist, theta, off, pan", POSES)
def test_head_pose_from_rendered_frame_sub_cm(dist, theta, off, pan):
    x, y, yaw = head_for(MAP.markers[5], dist, theta, off, pan)
    img, _ = view((x, y), yaw, pan)
    dets = TagDetector().detect(noisy(img, 1), K, SIZE_M)
    est = LocalizationEstimator(MAP, GEOM, intrinsics=K)
    p = est.update(dets, pan, stamp_s=0.5)
    assert p is not None and p.marker_id == 5
    assert p.theta_ac_rad == pytest.approx(theta, abs=math.radians(0.5))
    assert math.hypot(p.x_m - x, p.y_m - y) < 0.01
    assert abs(wrap_angle(p.yaw_rad - yaw)) < math.radians(0.5)


def test_two_markers_and_a_stranger_in_one_frame():
    stranger = Marker(40, np.array([2.3, 3.0, 0.25]), -math.pi / 2)
    x, y, yaw = head_for(MAP.markers[5], 1.1, 0.3, 0.25, 0.25)  # 5 left of the axis, 6 right of it
    img, _ = view((x, y), yaw, 0.25, ids=(5, 6), extra=(stranger,))
    dets = TagDetector().detect(img, K, SIZE_M)
    assert sorted(d.id for d in dets) == [5, 6, 40]
    p = LocalizationEstimator(MAP, GEOM, intrinsics=K).update(dets, 0.25, 1.0)
    biggest = max((d for d in dets if d.id in MAP), key=lambda d: d.area_px)
    assert p.marker_id == biggest.id
    assert math.hypot(p.x_m - x, p.y_m - y) < 0.02


def test_rendered_corners_match_projection():
    x, y, yaw = head_for(MAP.markers[5], 1.0, 0.3, 0.0, 0.0)
    img, (pl,) = view((x, y), yaw, 0.0)
    (d,) = TagDetector(quad_decimate=1.0).detect(img, K, SIZE_M)
    assert np.abs(d.corners_px - tag_corners_px(K, pl, SIZE_M)).max() < 0.35


@pytest.mark.parametrize("t_xyz", [(0.05, 0.02, 0.6), (0.2, 0.05, 1.2), (-0.4, 0.1, 2.5), (0.9, -0.1, 4.0)])
@pytest.mark.parametrize("yaw", [0.0, 0.6])
def test_roi_path_agrees_with_full_frame(t_xyz, yaw):
    c, s = math.cos(yaw), math.sin(yaw)
    img = noisy(render_tags(K, [TagPlacement(9, np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]), np.array(t_xyz))],
                            SIZE_M), 2)
    det = TagDetector()
    (full,) = det.track(img, K, SIZE_M, focus_id=9)
    assert det.last_path == "full"
    (roi,) = det.track(img, K, SIZE_M, focus_id=9)
    assert det.last_path == "roi"
    assert np.abs(full.corners_px - roi.corners_px).max() <= 0.5
    assert abs(full.theta_ac_rad - roi.theta_ac_rad) <= math.radians(1.0)
    assert np.linalg.norm(full.pose_t - roi.pose_t) <= 0.005 * full.distance_m


def test_track_follows_motion_and_falls_back_when_lost():
    det = TagDetector()
    r = np.eye(3)
    frame = lambda x: render_tags(K, [TagPlacement(3, r, np.array([x, 0.0, 1.5]))], SIZE_M)
    assert [d.id for d in det.track(frame(0.0), K, SIZE_M)] == [3] and det.last_path == "full"
    assert [d.id for d in det.track(frame(0.03), K, SIZE_M)] == [3] and det.last_path == "roi"  # ~12 px move
    assert [d.id for d in det.track(frame(-0.6), K, SIZE_M)] == [3] and det.last_path == "full"  # jumped away
    empty = render_tags(K, [], SIZE_M)
    assert det.track(empty, K, SIZE_M) == [] and det.last_path == "full"
    assert det.track(frame(0.0), K, SIZE_M, predicted_corners_px=np.array([[300, 220], [340, 260]])) != []


def test_distorted_frame_is_undistorted_before_detection():
    dist = (-0.15, 0.03, 0.0, 0.0, 0.0)
    kd = CameraIntrinsics(K.fx, K.fy, K.cx, K.cy, dist, K.width, K.height)
    pl = TagPlacement(4, np.eye(3), np.array([0.45, 0.25, 1.2]))
    ideal = render_tags(K, [pl], SIZE_M)
    # distorted image: pixel p_d shows what the ideal camera sees at undistort(p_d)
    grid = np.stack(np.meshgrid(np.arange(K.width), np.arange(K.height)), -1).reshape(-1, 1, 2).astype(np.float64)
    und = cv2.undistortPoints(grid, K.matrix, np.array(dist), P=K.matrix).reshape(K.height, K.width, 2)
    distorted = cv2.remap(ideal, und[..., 0].astype(np.float32), und[..., 1].astype(np.float32), cv2.INTER_LINEAR)
    truth = tag_corners_px(K, pl, SIZE_M)
    naive = TagDetector().detect(distorted, K, SIZE_M)
    assert np.abs(naive[0].corners_px - truth).max() > 2.0  # the distortion matters here
    det = TagDetector()
    (d,) = det.track(distorted, kd, SIZE_M)
    assert np.abs(d.corners_px - truth).max() < 0.5
    assert np.linalg.norm(d.pose_t - pl.pose_t) < 0.01
    (d2,) = det.track(distorted, kd, SIZE_M)  # ROI path undistorts only the crop
    assert det.last_path == "roi"
    assert np.abs(d2.corners_px - d.corners_px).max() <= 0.5


def test_image_size_must_match_intrinsics():
    with pytest.raises(ValueError, match="640×480"):
        TagDetector().detect(np.zeros((240, 320), np.uint8), K, SIZE_M)


def test_bench_smoke():
    from firmware_py.localization.detection_timing import bench_detection

    figures = bench_detection(n_frames=4, repeats=1)
    assert set(figures) >= {"detect_full_p50_ms", "detect_roi_p50_ms"}
    assert figures["detect_roi_hit_frac"] == 1.0


def test_close_frees_in_order_and_is_idempotent():
    det = TagDetector()
    det.detect(render_tags(K, [], SIZE_M), K, SIZE_M)
    det.close()
    det.close()
    assert det._detector.tag_detector_ptr is None and det._detector.tag_families == {}
    with pytest.raises(RuntimeError, match="after close"):
        det.detect(render_tags(K, [], SIZE_M), K, SIZE_M)

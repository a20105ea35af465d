"""The level-camera pose over all visible tags: solver maths, rendered frames, board orientation, ROI tracking.

Bounds come from measurements on these rendered frames (σ = 2 grey-level noise, 640×480, fx 615, 0.24 m
tags), with about 2× headroom; the measured figures are in docs/localization.md.
"""
import math
from types import SimpleNamespace

import numpy as np
import pytest

from firmware_py.localization import (
    CameraIntrinsics,
    EstimatorTuning,
    HeadGeometry,
    LocalizationEstimator,
    Marker,
    MarkerMap,
    TagDetector,
    head_pose_from_detection,
    wrap_angle,
)
from firmware_py.localization.geometry import level_frame_in_world
from firmware_py.localization.level_pose import (
    _residuals_and_jacobian,
    linear_start,
    solve_level_pose,
    tag_corners_world_m,
)
from firmware_py.localization.localizer import Localizer
from firmware_py.localization.synthetic import (
    TagPlacement,
    camera_pose_world,
    render_tags,
    tag_pose_in_camera,
)

K = CameraIntrinsics(615.0, 615.0, 320.0, 240.0, (), 640, 480)
KK = (K.fx, K.fy, K.cx, K.cy)
SIZE_M = 0.24
GEOM = HeadGeometry(camera_ahead_of_pan_axis_m=0.04, camera_height_m=0.25)
# a wall at y = 3 (faces point −y, β = π/2): 5 and 6 0.6 m apart, 7 2 m from 5 (the arena's board spacing)
MAP = MarkerMap("tag36h11", SIZE_M, {
    5: Marker(5, np.array([2.0, 3.0, 0.25]), -math.pi / 2),
    6: Marker(6, np.array([2.6, 3.0, 0.25]), -math.pi / 2),
    7: Marker(7, np.array([4.0, 3.0, 0.25]), -math.pi / 2),
})
QUARTER = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


@pytest.fixture(scope="module")
def det():
    d = TagDetector()
    yield d
    d.close()


def rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def frame(head_xy, head_yaw, pan, ids, roll_rad=0.0, turns=None, seed=0, geom=GEOM):
    """Noisy frame from this head pose; `roll_rad` rolls the camera, `turns` {id: k} prints tag id turned
    by k quarter-turns on its board."""
    cam, psi = camera_pose_world(head_xy, head_yaw, pan, geom.camera_ahead_of_pan_axis_m, geom.camera_height_m)
    placements = []
    for i in ids:
        m = MAP.markers[i]
        r, t = tag_pose_in_camera(m.rotation_tag_to_world, m.position_m, cam, psi)
        r = r @ np.linalg.matrix_power(QUARTER.T, (turns or {}).get(i, 0))  # the code's frame on the board
        placements.append(TagPlacement(i, rz(roll_rad).T @ r, rz(roll_rad).T @ t))
    img = render_tags(K, placements, SIZE_M)
    rng = np.random.default_rng(seed)
    return np.clip(img + rng.normal(0.0, 2.0, img.shape), 0, 255).astype(np.uint8)


def head_facing(centre_xy, dist_m, bearing_off, pan, geom=GEOM):
    """Head pose whose camera faces the wall squarely (θ_ac = 0) from dist_m, centre_xy bearing_off off axis."""
    psi = math.pi / 2
    cam = np.asarray(centre_xy) - dist_m * np.array([math.cos(psi + bearing_off), math.sin(psi + bearing_off)])
    head = cam - geom.camera_ahead_of_pan_axis_m * np.array([math.cos(psi), math.sin(psi)])
    return float(head[0]), float(head[1]), wrap_angle(psi - pan)


def errors(pose, x, y, yaw):
    return math.hypot(pose.x_m - x, pose.y_m - y), abs(wrap_angle(pose.yaw_rad - yaw))


def estimator(**kw):
    return LocalizationEstimator(MAP, GEOM, intrinsics=K, **kw)


# -- solver maths -------------------------------------------------------------------------------------------
def exact_corners(ids, cam_xyz, psi, roll=0.0, pitch=0.0):
    world = np.array([tag_corners_world_m(MAP.markers[i].position_m, MAP.markers[i].rotation_tag_to_world, SIZE_M)
                      for i in ids])
    r, _, _ = _residuals_and_jacobian(np.array([[*cam_xyz, psi, roll, pitch]]), world.reshape(-1, 3),
                                      np.zeros((4 * len(ids), 2)), KK, 1.0, [])
    n = 4 * len(ids)
    return world, np.stack([r[0, :n], r[0, n:2 * n]], 1).reshape(-1, 4, 2)


def test_projection_matches_the_level_camera_frame():
    cam, psi = np.array([2.2, 0.5, 0.25]), 1.4
    _, px = exact_corners((5,), cam, psi)
    world = tag_corners_world_m(MAP.markers[5].position_m, MAP.markers[5].rotation_tag_to_world, SIZE_M)
    xc = (world - cam) @ level_frame_in_world(psi)  # world → camera, columns of R^w_cam
    assert px.reshape(4, 2) == pytest.approx(np.stack([615 * xc[:, 0] / xc[:, 2] + 320,
                                                       615 * xc[:, 1] / xc[:, 2] + 240], 1), abs=1e-9)


def test_jacobian_matches_finite_differences():
    rng = np.random.default_rng(1)
    world, image = rng.uniform([1, 2, 0], [4, 4, 0.5], (8, 3)), rng.uniform(0, 600, (8, 2))
    priors = [(2, 0.12, 0.01, False), (4, 0.0, 0.01, False), (5, 0.0, 0.01, False), (3, 0.5, 0.05, True)]
    p = np.array([[0.3, -0.2, 0.15, 1.2, 0.05, -0.03], [0.1, 0.2, 0.1, 1.1, -0.02, 0.04]])
    _, jac, ok = _residuals_and_jacobian(p, world, image, (615.0, 600.0, 320.0, 240.0), 0.3, priors)
    assert ok.all()
    num = np.zeros_like(jac)
    for i in range(6):
        dp = np.zeros_like(p)
        dp[:, i] = 1e-6
        hi = _residuals_and_jacobian(p + dp, world, image, (615.0, 600.0, 320.0, 240.0), 0.3, priors)[0]
        lo = _residuals_and_jacobian(p - dp, world, image, (615.0, 600.0, 320.0, 240.0), 0.3, priors)[0]
        num[..., i] = (hi - lo) / 2e-6
    assert np.abs(jac - num).max() < 1e-5 * np.abs(jac).max()


def test_exact_corners_give_the_exact_pose_from_rough_starts():
    cam, psi, roll, pitch = np.array([2.9, 0.3, 0.25]), math.pi / 2 + 0.1, 0.004, -0.003
    world, px = exact_corners((5, 7), cam, psi, roll, pitch)
    lin = linear_start(world, px, KK, 0.25)  # algebraic fit: near, not exact (the camera is tilted)
    assert np.hypot(*(lin[:2] - cam[:2])) < 0.1 and abs(lin[3] - psi) < 0.02
    starts = np.array([[3.3, 0.0, 0.25, psi - 0.2], [2.5, 0.6, 0.25, psi + 0.2]])
    sol = solve_level_pose(world, px, KK, starts, 0.25, tilt_sigma_rad=1.0)
    assert sol.camera_xyz_m == pytest.approx(cam, abs=1e-6)
    assert (sol.camera_yaw_rad, sol.roll_rad, sol.pitch_rad) == pytest.approx((psi, roll, pitch), abs=1e-7)
    assert sol.reproj_rms_px < 1e-5 and sol.tag_rms_px.shape == (2,)


# -- rendered frames ----------------------------------------------------------------------------------------
def sweep(det, n, dist_m, ids, centre, seed, prior_sigma_deg=None, **kw):
    """(position error m, yaw error rad) over n square-on views; the prior's error is drawn from its σ."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        pan = rng.uniform(-1.5, 1.5)
        x, y, yaw = head_facing(centre, dist_m, rng.uniform(-0.08, 0.08), pan)
        prior = None
        if prior_sigma_deg is not None:
            sigma = math.radians(prior_sigma_deg)
            prior = (yaw + rng.normal(0.0, sigma), sigma)
        p = estimator(**kw).update(det.detect(frame((x, y), yaw, pan, ids, seed=seed + i), K, SIZE_M), pan, 0.0,
                                   head_yaw_prior=prior)
        assert p is not None and set(p.marker_ids) == set(ids)
        out.append(errors(p, x, y, yaw))
    return np.array(out)


def test_one_tag_square_on_2m(det):
    e = sweep(det, 12, 2.0, (5,), (2.0, 3.0), seed=10)  # measured over 36 views: mean 2.6 cm, max 11.6 cm
    assert e[:, 0].mean() < 0.05 and e[:, 0].max() < 0.2


def test_one_tag_square_on_3m_with_and_without_prior(det):
    """One small tag square-on at 3 m: its rotation is weakly observed, and error ≈ distance × yaw error.
    Measured over 36 views (mean / max): alone 7.0 / 32 cm, prior σ = 2° 6.1 / 24 cm, σ = 0.5° 2.2 / 5.4 cm
    (the prior's error drawn from its σ). A 2° prior bounds the worst case; only a sub-degree one gets the
    mean to 2 cm."""
    alone = sweep(det, 12, 3.0, (5,), (2.0, 3.0), seed=20)
    prior = sweep(det, 12, 3.0, (5,), (2.0, 3.0), seed=20, prior_sigma_deg=2.0)
    tight = sweep(det, 12, 3.0, (5,), (2.0, 3.0), seed=20, prior_sigma_deg=0.5)
    assert alone[:, 0].mean() < 0.15 and alone[:, 0].max() < 0.5 and alone[:, 1].max() < math.radians(9)
    assert prior[:, 0].mean() < 0.12 and prior[:, 0].max() < 0.35
    assert tight[:, 0].mean() < 0.035 and tight[:, 0].max() < 0.08


def test_two_tags_at_3m(det):
    near = sweep(det, 12, 3.0, (5, 6), (2.3, 3.0), seed=30)  # 0.6 m apart; measured: mean 1.3, max 4.2 cm
    arena = sweep(det, 12, 3.0, (5, 7), (3.0, 3.0), seed=40)  # 2 m apart; measured: mean 0.2, max 0.7 cm
    assert near[:, 0].mean() < 0.03 and near[:, 0].max() < 0.08
    assert arena[:, 0].mean() < 0.01 and arena[:, 0].max() < 0.02 and arena[:, 1].max() < math.radians(0.5)


def test_rolled_camera_two_tags():
    """The head rocks ±0.4° while crawling (harness: |roll| p99 0.35°). With the camera below the tags, as on
    the robot (0.12 m vs 0.25 m), a level-only model turns that roll into yaw: measured 10.4 cm mean error at
    3 m forced level vs 0.5 cm with roll and pitch as parameters under a 0.5° prior."""
    low = HeadGeometry(camera_ahead_of_pan_axis_m=0.04, camera_height_m=0.12)
    rng = np.random.default_rng(5)
    free, level = [], []
    for i in range(8):
        pan = rng.uniform(-1, 1)
        x, y, yaw = head_facing((3.0, 3.0), 3.0, rng.uniform(-0.05, 0.05), pan, low)
        img = frame((x, y), yaw, pan, (5, 7), roll_rad=math.radians(0.4) * (-1) ** i, seed=i, geom=low)
        dets = TagDetector().detect(img, K, SIZE_M)
        free.append(errors(LocalizationEstimator(MAP, low, intrinsics=K).update(dets, pan, 0.0), x, y, yaw)[0])
        forced = LocalizationEstimator(MAP, low, intrinsics=K,
                                       tuning=EstimatorTuning(tilt_sigma_deg=math.degrees(1e-6), max_reproj_px=10.0))
        level.append(errors(forced.update(dets, pan, 0.0), x, y, yaw)[0])
    assert np.mean(free) < 0.015 and np.mean(level) > 3 * np.mean(free)


def test_no_flips_over_random_single_tag_views(det):
    """40 views 1–3 m away, up to 0.5 rad off square: a flipped solution is off by about twice the angle
    off square (up to 57°); measured worst here 4.6° / 18.5 cm (8 % of the distance), pupil-apriltags' own
    pose 5.3° / 21.7 cm."""
    rng = np.random.default_rng(2)
    worst_yaw, worst_rel = 0.0, 0.0
    for i in range(40):
        d, th, pan = rng.uniform(1.0, 3.0), rng.uniform(-0.5, 0.5), rng.uniform(-2.0, 2.0)
        psi = MAP.markers[5].beta_rad - th
        cam = MAP.markers[5].position_m[:2] - d * np.array([math.cos(psi + rng.uniform(-0.2, 0.2)),
                                                            math.sin(psi + rng.uniform(-0.2, 0.2))])
        head = cam - GEOM.camera_ahead_of_pan_axis_m * np.array([math.cos(psi), math.sin(psi)])
        yaw = wrap_angle(psi - pan)
        p = estimator().update(det.detect(frame(head, yaw, pan, (5,), seed=100 + i), K, SIZE_M), pan, 0.0)
        e_xy, e_yaw = errors(p, head[0], head[1], yaw)
        worst_yaw, worst_rel = max(worst_yaw, e_yaw), max(worst_rel, e_xy / d)
    assert worst_yaw < math.radians(8.0) and worst_rel < 0.15


@pytest.mark.parametrize("turns", [2, 1])
def test_board_turned_on_its_mount_is_relabelled(det, turns):
    """OpenCV's aruco drawing of tag36h11 is AprilTag's image turned by 180° (the harness and the print tool
    use it as is): corners and pose are relabelled from the image, so the pose does not care."""
    x, y, yaw = head_facing((2.3, 3.0), 2.0, 0.05, 0.3)
    dets = det.detect(frame((x, y), yaw, 0.3, (5, 6), turns={5: turns, 6: turns}), K, SIZE_M)
    d5 = next(d for d in dets if d.id == 5)
    naive = head_pose_from_detection(MAP.markers[5], d5.pose_R, d5.pose_t, 0.3, GEOM)
    assert errors(naive, x, y, yaw)[0] > 0.1 or abs(naive.camera_z_m - 0.25) > 0.1  # the raw pose is turned
    p = estimator().update(dets, 0.3, 0.0)
    e_xy, e_yaw = errors(p, x, y, yaw)
    assert e_xy < 0.02 and e_yaw < math.radians(0.5)


def test_a_tag_off_its_map_position_is_dropped(det):
    """Three tags, one 0.3 m from where the map says: the worst-fitting tag goes, the pose is the others'.
    (With only two inconsistent tags nothing says which is wrong; the worse fit is dropped all the same.)"""
    x, y, yaw = head_facing((3.0, 3.0), 3.0, 0.0, 0.0)
    dets = det.detect(frame((x, y), yaw, 0.0, (5, 6, 7)), K, SIZE_M)
    moved = MarkerMap("tag36h11", SIZE_M, {**MAP.markers, 6: Marker(6, np.array([2.9, 3.0, 0.25]), -math.pi / 2)})
    p = LocalizationEstimator(moved, GEOM, intrinsics=K).update(dets, 0.0, 0.0)
    assert sorted(p.marker_ids) == [5, 7] and errors(p, x, y, yaw)[0] < 0.02
    assert p.reproj_err_px < 0.5 and p.yaw_sigma_rad > 0 and p.xy_sigma_m > 0


def test_tags_cut_by_the_frame_edge_are_not_used(det):
    # tag 5's left edge 1.3 px outside the frame: it still decodes, with that edge found 11 px inside
    x, y, yaw = head_facing((2.3, 3.0), 1.0, 0.1, 0.0)
    dets = det.detect(frame((x, y), yaw, 0.0, (5, 6)), K, SIZE_M)
    assert sorted(d.id for d in dets) == [5, 6]
    p = estimator().update(dets, 0.0, 0.0)
    assert p.marker_ids == (6,) and errors(p, x, y, yaw)[0] < 0.01


# -- tracking all tags through the ROI path -----------------------------------------------------------------
def test_localizer_tracks_every_tag_and_finds_one_entering_view():
    loc = Localizer(K, MAP, GEOM, pan_limit_rad=2.4)
    try:
        # the head slides right along the wall (15 px a frame): tag 7 enters the view from the right
        xs = np.arange(1.6, 3.0, 0.07)
        seen = []
        for i, x in enumerate(xs):
            f = SimpleNamespace(image=frame((x, 0.0), math.pi / 2, 0.0, (5, 6, 7), seed=i), stamp_s=0.1 * i)
            p = loc.update(f, 0.0)
            seen.append((sorted(p.marker_ids), loc.detector.last_path))
            assert errors(p, x, 0.0, math.pi / 2)[0] < max(0.03, 2.5 * p.xy_sigma_m), (i, p)  # within its own σ
        assert seen[0] == ([5, 6], "full")
        assert all(path == "roi" for _, path in seen[1:])  # no full scans after the first frame
        assert [5, 6, 7] in [ids for ids, _ in seen]  # 7 joined through the prediction, not a full scan
    finally:
        loc.close()


def test_crop_cutting_a_tag_returns_no_detection(det):
    x, y, yaw = head_facing((2.0, 3.0), 1.5, 0.0, 0.0)
    img = frame((x, y), yaw, 0.0, (5,))
    (full,) = det.detect(img, K, SIZE_M)
    lo, hi = full.corners_px.min(axis=0), full.corners_px.max(axis=0)
    for cut in (2, 4, 6):  # the crop's left edge a few pixels inside the black square
        x0 = int(lo[0]) + cut
        found = det.detect_roi(img, K, SIZE_M, (x0, int(lo[1]) - 30, int(hi[0]) + 30, int(hi[1]) + 30))
        assert found == []

"""Stateful head-pose estimator: the level pose from all visible markers, eqs. 4–5, and the marker choice.
(Which board the pan follows, where it looks, the hand-over and the acquire sweep are pan_aim.py.)

Pose: the camera's x, y, z and yaw ψ (and a small roll and pitch) are solved from every corner of every
usable marker at once (level_pose.py: the camera is level, its height known), started from the largest
tag's own pupil-apriltags pose, that pose's mirror (the other near-square minimum), the optional yaw
prior, the previous estimate and a linear fit.
Then θ_head = ψ − θ_PT (eq. 4 with θ_ac = β_m − ψ) and the head point from the camera (eq. 5). A solution
in which a tag's RMS corner error exceeds `max_reproj_px` is refused; with three or more tags the pose is
then solved leaving each tag out in turn, and the best of those that fit is kept (one wrong tag).

The estimator reports, the pan's owner decides (pan_aim.py, PanAim.on_fix): a HeadPose lists the markers it
was solved from, most prominent first (largest in the image, then the smaller |θ_ac|, then the smaller id), and
is reported against the board the pan follows when the frame used it, else against the most prominent:
1. Only detections whose id is in the marker map and whose decision margin is at least
   `min_decision_margin` are used; everything else is ignored. When `height_tolerance_m` is set, a
   solution whose camera height is further than that from the configured one is refused.
2. θ_ac (of the reported marker) comes from the solved ψ, not from the single tag's own pose.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from firmware_py.angles import wrap_angle
from firmware_py.schema import spec

from .detector import BITS_ACROSS, Detection, wholly_inside
from .geometry import (
    camera_in_tag_m,
    camera_position_world_m,
    camera_yaw_rad,
    head_position_world_m,
    head_yaw_rad,
    theta_ac_rad,
)
from .intrinsics import CameraIntrinsics
from .level_pose import LevelPoseSolution, project_level, solve_level_pose, tag_corners_world_m
from .marker_map import Marker, MarkerMap
from .tag_views import solver_starts, upright


@dataclass(frozen=True)
class EstimatorTuning:
    """The config's `localization.estimator` section: how the pose solver weighs and refuses evidence, and
    the pan aim's hand-over limits. The defaults are the values the shipped configs set."""

    # the pan's tuning (pan_aim.PanAim, built from this section): keep the followed marker while the pan needs
    # less than pan.limit_rad less this to face it
    switch_margin_deg: float = spec(0.0, 90.0, default=15.0)
    min_decision_margin: float = spec(0.0, 1000.0, default=0.0)  # AprilTag decision margin; below: ignored
    # assumed corner noise: weighs the priors against the corners and scales the reported sigmas
    corner_sigma_px: float = spec(0.001, 10.0, default=0.1)
    height_sigma_m: float = spec(1e-4, 1.0, default=0.01)  # how well the optical centre's height is known
    # how far from level the camera may be (roll and pitch; the head rocks while it crawls)
    tilt_sigma_deg: float = spec(1e-6, 30.0, default=0.5)
    max_reproj_px: float = spec(0.01, 100.0, default=0.5)  # largest RMS corner error of a tag in a solution
    # tags with a corner nearer the frame edge than this or one code bit (side / 8), whichever is more: unused
    edge_margin_px: float = spec(0.0, 100.0, default=3.0)
    # aim "marker": the pan keeps its board while it is seen within this of face-on
    max_obliqueness_deg: float = spec(1.0, 89.0, default=45.0)
    max_range_m: float = spec(0.1, 100.0, default=5.0)  # a 0.24 m tag is ~30 px across at 5 m: still decoded
    # aim "marker": a followed board whose detections give no accepted fix this long is no longer kept (while
    # it is in the image or other boards give fixes), and is not chosen again until it gives one or this passes
    board_drop_after_s: float = spec(0.05, 10.0, default=0.4)
    # aim "marker": a board handed over to that has not appeared in the image within this is given up
    handover_appear_s: float = spec(0.05, 10.0, default=0.6)
    # a stale fix: the pan sweeps around where the boards should be at this rate before the robot stops
    look_sweep_rad_s: float = spec(0.1, 12.0, default=2.0)
    # a fix further from the prediction than this (χ² over x, y and yaw with the prediction's and the fix's σ;
    # 16.3: 0.1 % of good fixes) is held back until the next frame's agrees with it; 0 = no gate
    fix_gate_chi2: float = spec(0.0, 1e6, default=16.3)


@dataclass(frozen=True)
class HeadGeometry:
    camera_ahead_of_pan_axis_m: float  # optical centre ahead of the pan axis, along the optical axis
    camera_height_m: float  # optical centre above the floor
    height_tolerance_m: float | None = None  # reject poses whose camera height is further off; None = off


@dataclass(frozen=True)
class HeadPose:
    x_m: float
    y_m: float
    yaw_rad: float  # θ_head, world yaw of the head module
    marker_id: int  # the marker it is reported against: the pan's board when the frame used it, else the most prominent
    stamp_s: float  # capture time of the frame it came from
    theta_ac_rad: float = 0.0  # of marker_id: β_m − ψ_cam
    distance_m: float = 0.0  # optical centre to marker_id's centre
    camera_z_m: float = 0.0  # estimated optical-centre height, a plausibility figure
    reproj_err_px: float = 0.0  # RMS corner reprojection error of the solution (u and v, all tags used)
    marker_ids: tuple[int, ...] = ()  # every marker the pose was solved from, most prominent first
    yaw_sigma_rad: float = 0.0  # 1σ of ψ (hence θ_head) if corners are good to corner_sigma_px
    xy_sigma_m: float = 0.0  # 1σ of the position along its worst horizontal direction, same assumption


@dataclass(frozen=True)
class PosePrior:
    """What the daemon predicts for the head at a frame's exposure (its between-fix estimator), and how sure
    it is: the solver's yaw prior, and the gate a fix must pass."""

    x_m: float
    y_m: float
    yaw_rad: float
    sigma_xy_m: float
    sigma_yaw_rad: float


@dataclass
class GateStats:
    """How the gate has judged the fixes (for the run summary and the study of wrong fixes)."""

    accepted: int = 0  # passed the gate (or no prediction to judge them by)
    held_back: int = 0  # further from the prediction than the gate: held until a second frame agreed
    confirmed: int = 0  # held back, then confirmed by the next frame: accepted
    last_chi2: float | None = None  # of the last solution judged


def head_pose_from_detection(marker: Marker, det_R: np.ndarray, det_t: np.ndarray, pan_rad: float,
                             geometry: HeadGeometry, stamp_s: float = 0.0) -> HeadPose:
    """Eqs. 4–5 for one detection's own 6-DOF pose (the paper's estimate; a start for the level solver)."""
    th = theta_ac_rad(det_R)
    cam_w = camera_position_world_m(marker.rotation_tag_to_world, marker.position_m, camera_in_tag_m(det_R, det_t))
    psi = camera_yaw_rad(marker.beta_rad, th)
    xy = head_position_world_m(cam_w, psi, geometry.camera_ahead_of_pan_axis_m)
    return HeadPose(float(xy[0]), float(xy[1]), head_yaw_rad(marker.beta_rad, th, pan_rad), marker.id,
                    float(stamp_s), th, float(np.linalg.norm(det_t)), float(cam_w[2]), marker_ids=(marker.id,))


_TRACK_FROM_LAST_S = 0.5  # a solution at most this old is a start good enough to solve from alone
_MAX_PRIOR_SIGMAS = 5.0  # a solution this many σ from level fits the corners by tilting, not by being right
# the prediction's yaw as the solver's prior is never trusted to better than this: a gyro's yaw drifts ~0.1°/s
# and carries the pan's reading error; 0.5° still tells a single tag's mirror pose (2θ_ac away) from the robot
_PRIOR_YAW_FLOOR_RAD = math.radians(0.5)
_FIX_XY_SIGMA_FLOOR_M = 0.01  # the solver's σ assumes perfect corners: a fix is never held to better than this
_FIX_YAW_SIGMA_FLOOR_RAD = math.radians(0.3)
_CONFIRM_WITHIN_S = 0.5  # a held-back fix is confirmed only by a frame this soon after it
_CONFIRM_MOTION_M, _CONFIRM_MOTION_RAD = 0.03, 0.02  # the prediction's own error between two frames

DEFAULT_TUNING = EstimatorTuning()


class LocalizationEstimator:
    def __init__(self, marker_map: MarkerMap, geometry: HeadGeometry, tuning: EstimatorTuning = DEFAULT_TUNING,
                 intrinsics: CameraIntrinsics | None = None):
        """`tuning`: the config's localization.estimator (see EstimatorTuning). `intrinsics`: the pinhole
        (fx, fy, cx, cy) of the (undistorted) corners; `update` needs it."""
        self.tuning = tuning
        self.tilt_sigma_rad = math.radians(tuning.tilt_sigma_deg)
        self.marker_map = marker_map
        self.geometry = geometry
        self.intrinsics = intrinsics
        self.last: HeadPose | None = None
        self.last_solution: LevelPoseSolution | None = None
        self._map_corners = None  # cache for expected_corners_px
        self._world: dict[tuple, np.ndarray] = {}  # (tag id, size) → world corners
        self._history: deque = deque(maxlen=2)  # (stamp, camera xyz, θ_head) of the last solutions
        self.gate = GateStats()
        self._pending: tuple[HeadPose, PosePrior] | None = None  # a fix held back, and the prediction it met

    def _candidates(self, detections: list[Detection]) -> list[tuple[Detection, Marker]]:
        out = []
        k = self.intrinsics
        for d in detections:
            marker = self.marker_map.get(d.id)
            if marker is None or d.decision_margin < self.tuning.min_decision_margin:
                continue
            # a tag cut by the frame edge decodes, misplaced
            if k.width is not None and not wholly_inside(d.corners_px, k.width, k.height, self.tuning.edge_margin_px):
                continue
            out.append((upright(d), marker))
        return out

    def _world_corners(self, marker: Marker, tag_size_m: float) -> np.ndarray:
        key = (marker.id, tag_size_m)
        if key not in self._world:
            self._world[key] = tag_corners_world_m(marker.position_m, marker.rotation_tag_to_world, tag_size_m)
        return self._world[key]

    def _solve(self, cands, prior_yaw: tuple[float, float] | None, stamp_s: float,
               pan_rad: float) -> LevelPoseSolution | None:
        h, k = self.geometry.camera_height_m, self.intrinsics
        world = np.array([self._world_corners(m, d.tag_size_m) for d, m in cands])
        image = np.array([d.corners_px for d, _ in cands])
        args = (world, image, (k.fx, k.fy, k.cx, k.cy))
        t = self.tuning
        kw = {"height_sigma_m": t.height_sigma_m, "yaw_prior": prior_yaw, "corner_sigma_px": t.corner_sigma_px,
              "tilt_sigma_rad": self.tilt_sigma_rad}
        last = self.last_solution
        if (last is not None and len(cands) >= 2 and self.last is not None
                and stamp_s - self.last.stamp_s <= _TRACK_FROM_LAST_S):
            # tracking: with two or more tags the joint fit has one basin, and the pose carried on from the
            # last frames is next to it, so that one start converges in a step or two (the starts below cost
            # 0.4 ms to make); a result that does not fit falls through to the full set
            start = np.array([self._carried_start(stamp_s, pan_rad)])
            sol = solve_level_pose(*args, start, h, add_linear_start=False, **kw)
            if self._fits(sol):
                return sol
        # starts from the largest tag only: with two or more tags the joint fit has one basin, and the solver
        # also starts from its own linear fit; every start costs iterations when it is slow to give up
        d0, m0 = max(cands, key=lambda c: c[0].area_px)
        starts = solver_starts(m0, d0, h, None if prior_yaw is None else prior_yaw[0])
        if last is not None:
            starts.append((*last.camera_xyz_m, last.camera_yaw_rad))
        return solve_level_pose(*args, np.array(starts), h, **kw)

    def _carried_start(self, stamp_s: float, pan_rad: float) -> tuple[float, float, float, float]:
        """(x, y, z, ψ) of the camera at stamp_s, carried on from the last two solutions at their rate (the
        gait swings the head's yaw by up to 0.08 rad between frames; carried on, the error is ~0.01 rad)
        with this frame's pan added to the head's yaw; the last solution alone if there is only one."""
        (t1, xyz1, head1) = self._history[-1]
        xyz, head = xyz1, head1
        if len(self._history) == 2:
            t0, xyz0, head0 = self._history[0]
            if 0.0 < t1 - t0 <= _TRACK_FROM_LAST_S:
                f = (stamp_s - t1) / (t1 - t0)
                xyz, head = xyz1 + f * (xyz1 - xyz0), head1 + f * wrap_angle(head1 - head0)
        return float(xyz[0]), float(xyz[1]), float(xyz[2]), wrap_angle(head + pan_rad)

    def _fits(self, sol: LevelPoseSolution | None) -> bool:
        return sol is not None and float(sol.tag_rms_px.max()) <= self.tuning.max_reproj_px

    def update(self, detections: list[Detection], pan_angle_at_capture_rad: float, stamp_s: float,
               head_yaw_prior: tuple[float, float] | None = None, followed_id: int | None = None,
               prior: PosePrior | None = None) -> HeadPose | None:
        """New estimate from one frame's detections, or None (no usable marker, a solution that does not fit
        the corners, a frame older than the last, or a fix held back by the gate).

        `prior`: the daemon's prediction of the head at capture (PosePrior). Its yaw is the solver's yaw prior
        (σ no better than 0.5°): with one or two tags in view the rotation is weakly observed, and the mirror
        pose and other wrong basins fit the corners as well as the right one; the prior tells them apart. A
        solution further from the prediction than `fix_gate_chi2` is held back until the next frame agrees.
        `head_yaw_prior` = (θ_head, σ) in rad at capture time: a yaw prior alone, when there is no prediction.
        `followed_id`: the board the pan follows (PanAim's), reported against when the frame used it.
        """
        if self.intrinsics is None:
            raise ValueError("LocalizationEstimator needs `intrinsics` to solve the pose from the corners")
        if self.last is not None and stamp_s < self.last.stamp_s:
            return None  # out-of-order frame: never move the estimate back in time
        pan = float(pan_angle_at_capture_rad)
        cands = self._candidates(detections)
        if prior is not None:
            head_yaw_prior = (prior.yaw_rad, math.hypot(prior.sigma_yaw_rad, _PRIOR_YAW_FLOOR_RAD))
        yaw_prior = None if head_yaw_prior is None else (wrap_angle(head_yaw_prior[0] + pan), float(head_yaw_prior[1]))
        if not cands:
            return None
        return self._judged(self._solve_checked(cands, yaw_prior, stamp_s, pan, followed_id), prior)

    def _solve_checked(self, cands, prior, stamp_s: float, pan: float, followed_id: int | None):
        """(solution, its HeadPose) from the candidates, or None: a tag off is left out (three or more tags);
        a solution that does not fit, leaves the camera's height or tilts it is refused."""
        sol = self._solve(cands, prior, stamp_s, pan)
        if not self._fits(sol):
            if len(cands) < 3:
                return None  # one tag that does not fit, or two that disagree: nothing says which is wrong
            # one tag off (misread, or moved since the map was made) can drag the joint fit into a wrong
            # basin, so the worst tag of that fit is no guide: solve without each in turn, keep the best fit
            subsets = [cands[:i] + cands[i + 1:] for i in range(len(cands))]
            fits = [(s, self._solve(s, prior, stamp_s, pan)) for s in subsets]
            fits = [(s, f) for s, f in fits if self._fits(f)]
            if not fits:
                return None
            cands, sol = min(fits, key=lambda sf: sf[1].cost)
        g = self.geometry
        if g.height_tolerance_m is not None and abs(sol.camera_xyz_m[2] - g.camera_height_m) > g.height_tolerance_m:
            return None  # e.g. a misread tag size: the corners pulled the camera off its known height
        if max(abs(sol.roll_rad), abs(sol.pitch_rad)) > _MAX_PRIOR_SIGMAS * self.tilt_sigma_rad:
            return None  # only a tilted camera fits these corners: a wrong map entry or tag size, not the robot
        psi = sol.camera_yaw_rad
        # (detection, marker, θ_ac from the solved yaw), most prominent first: the order the report lists them in
        rows = sorted(((d, m, wrap_angle(m.beta_rad - psi)) for d, m in cands),
                      key=lambda r: (-r[0].area_px, abs(r[2]), r[0].id))
        reported = next((r for r in rows if r[1].id == followed_id), rows[0])
        return sol, self._pose(reported, sol, psi, pan, rows, stamp_s)

    def _pose(self, reported, sol, psi, pan, rows, stamp_s) -> HeadPose:
        """The HeadPose of a solution, reported against the row `reported` (θ_ac, distance of that marker)."""
        _, marker, th = reported
        cam = sol.camera_xyz_m
        xy = head_position_world_m(cam, psi, self.geometry.camera_ahead_of_pan_axis_m)
        return HeadPose(float(xy[0]), float(xy[1]), wrap_angle(psi - pan), marker.id, float(stamp_s), th,
                        float(np.linalg.norm(marker.position_m - cam)), float(cam[2]), sol.reproj_rms_px,
                        tuple(r[0].id for r in rows), sol.yaw_sigma_rad, sol.xy_sigma_m)

    # ------------------------------------------------------------------------------------------ the gate
    def _judged(self, solved, prior: PosePrior | None) -> HeadPose | None:
        """The solution through the gate: accepted (it becomes the estimator's last, its tracking start), or
        held back (None: nothing of it is kept but the pose, for the next frame to confirm)."""
        if solved is None:
            return None
        sol, pose = solved
        if not self._passes(pose, prior):
            return None
        self.gate.accepted += 1
        self.last_solution, self.last = sol, pose
        self._history.append((pose.stamp_s, sol.camera_xyz_m, pose.yaw_rad))
        return pose

    def _passes(self, pose: HeadPose, prior: PosePrior | None) -> bool:
        """Within the gate of the prediction; or, held back before, agreeing with the fix held back (both moved
        as the prediction moved between them): a second frame confirms what the prediction did not expect."""
        gate = self.tuning.fix_gate_chi2
        if prior is None or gate <= 0.0:
            return True
        chi2 = _chi2(pose, (prior.x_m, prior.y_m, prior.yaw_rad), prior.sigma_xy_m, prior.sigma_yaw_rad)
        self.gate.last_chi2 = chi2
        pending, self._pending = self._pending, None
        if chi2 <= gate:
            return True
        if pending is not None and 0.0 < pose.stamp_s - pending[0].stamp_s <= _CONFIRM_WITHIN_S:
            held, was = pending
            moved = (held.x_m + prior.x_m - was.x_m, held.y_m + prior.y_m - was.y_m,
                     held.yaw_rad + prior.yaw_rad - was.yaw_rad)  # the held fix carried as the prediction moved
            if _chi2(pose, moved, math.hypot(_fix_sigmas(held)[0], _CONFIRM_MOTION_M),
                     math.hypot(_fix_sigmas(held)[1], _CONFIRM_MOTION_RAD)) <= gate:
                self.gate.confirmed += 1
                return True
        self._pending = (pose, prior)
        self.gate.held_back += 1
        return False

    def expected_corners_px(self, min_side_px: float = 12.0, slack_px: float = 0.0, stamp_s: float | None = None,
                            pan_rad: float | None = None) -> dict[int, np.ndarray]:
        """Where each mapped tag should be in the image (id → corners), for the tags that would be wholly in
        view, facing the camera and at least `min_side_px` across: the detector searches there, so a tag
        entering the view joins the pose on its first frame. The camera pose is the last solution's, or,
        given the next frame's `stamp_s` and pan angle, the pose carried on to it (_carried_start): the pan
        turns the view by up to 0.6 rad between frames while it hands over between boards, which only the
        pan angle predicts. `slack_px` widens the view on every side: tags just outside may be inside after
        all, and the detector, which sees where the tags it found have moved, keeps those that are."""
        sol, k = self.last_solution, self.intrinsics
        if sol is None or k.width is None:
            return {}
        cam_xyz, cam_yaw = sol.camera_xyz_m, sol.camera_yaw_rad
        if stamp_s is not None and pan_rad is not None and self._history:
            x, y, z, cam_yaw = self._carried_start(stamp_s, pan_rad)
            cam_xyz = np.array([x, y, z])
        if self._map_corners is None:  # every mapped tag's world corners and facing direction, once
            ms = list(self.marker_map.markers.values())
            self._map_corners = (np.array([m.id for m in ms]), np.array([
                tag_corners_world_m(m.position_m, m.rotation_tag_to_world, self.marker_map.tag_size_m) for m in ms]),
                np.array([[math.cos(m.facing_yaw_rad), math.sin(m.facing_yaw_rad)] for m in ms]),
                np.array([m.position_m[:2] for m in ms]))
        ids, corners, facing, centres = self._map_corners
        to_cam = cam_xyz[:2] - centres
        # seen from behind or too edge-on (> ~78° off its normal) to decode
        ok = np.einsum("ij,ij->i", to_cam, facing) > 0.2 * np.linalg.norm(to_cam, axis=1)
        if not ok.any():
            return {}
        px, depth = project_level(corners[ok].reshape(-1, 3), cam_xyz, cam_yaw,
                                  (k.fx, k.fy, k.cx, k.cy))
        px, depth = px.reshape(-1, 4, 2), depth.reshape(-1, 4)
        # all tags at once (a per-tag loop of small numpy calls cost 0.3 ms a frame): wholly_inside (its
        # clearance in array form) less the slack, in front of the camera, tall enough
        lo, hi = px.min(axis=1), px.max(axis=1)  # (n, 2)
        clear = np.maximum(self.tuning.edge_margin_px, (hi - lo).max(axis=1) / BITS_ACROSS) - slack_px
        keep = ((depth > 0.1).all(axis=1) & (lo.min(axis=1) >= clear) & (hi[:, 0] <= k.width - 1 - clear)
                & (hi[:, 1] <= k.height - 1 - clear) & (hi[:, 1] - lo[:, 1] >= min_side_px))
        return {int(i): c for i, c in zip(ids[ok][keep], px[keep])}

    def age_s(self, now_s: float) -> float:
        """How old the latest estimate is (inf before the first one)."""
        return math.inf if self.last is None else max(0.0, now_s - self.last.stamp_s)

    def reset(self) -> None:
        self.last = None
        self.last_solution = None
        self._history.clear()
        self._pending = None


def _fix_sigmas(pose: HeadPose) -> tuple[float, float]:
    return max(pose.xy_sigma_m, _FIX_XY_SIGMA_FLOOR_M), max(pose.yaw_sigma_rad, _FIX_YAW_SIGMA_FLOOR_RAD)


def _chi2(pose: HeadPose, expected: tuple[float, float, float], sigma_xy_m: float, sigma_yaw_rad: float) -> float:
    """(pose − expected)² over the expected's and the pose's own variances: x, y (isotropic) and yaw."""
    fix_xy, fix_yaw = _fix_sigmas(pose)
    var_xy, var_yaw = sigma_xy_m ** 2 + fix_xy ** 2, sigma_yaw_rad ** 2 + fix_yaw ** 2
    d2 = (pose.x_m - expected[0]) ** 2 + (pose.y_m - expected[1]) ** 2
    return d2 / var_xy + wrap_angle(pose.yaw_rad - expected[2]) ** 2 / var_yaw

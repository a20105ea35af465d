"""The daemon's view of localisation: one frame in, a head pose (or None) out, and the pan's owner beside it.

The pose is solved from every mapped tag in the frame at once (estimator.py, level_pose.py), so with ROI
tracking on, every tag is tracked, not only the one the pan axis follows.

Wraps the detector (created once), the intrinsics, the marker map, the estimator and the pan's owner (`pan`, a
PanAim: the board it follows, its commands, the acquire sweep), so the control loop holds one object and the
harness and the robot build it from the same config keys. The estimator reports each fix (the markers it used);
`update` hands it to the owner, which decides which board the pan follows; the detector searches first where
that board is.
"""
from __future__ import annotations

import math

from .detector import TagDetector
from .estimator import (
    DEFAULT_TUNING,
    EstimatorTuning,
    GateStats,
    HeadGeometry,
    HeadPose,
    LocalizationEstimator,
    PosePrior,
)
from .intrinsics import CameraIntrinsics, load_intrinsics
from .marker_map import MarkerMap, load_marker_map
from .pan_aim import PanAim

EXPECTED_SLACK_PX = 48.0  # tags this far outside the predicted view are searched too, if the found ones say so


class Localizer:
    def __init__(self, intrinsics: CameraIntrinsics, marker_map: MarkerMap, geometry: HeadGeometry,
                 pan_limit_rad: float, decimate: float = 2.0, roi_tracking: bool = True, aim: str = "square",
                 tuning: EstimatorTuning = DEFAULT_TUNING):
        self.intrinsics, self.marker_map, self.roi_tracking = intrinsics, marker_map, roi_tracking
        self.detector = TagDetector(family=marker_map.tag_family, quad_decimate=decimate)
        self.estimator = LocalizationEstimator(marker_map, geometry, tuning=tuning, intrinsics=intrinsics)
        self.pan = PanAim(marker_map, pan_limit_rad, math.radians(tuning.switch_margin_deg), aim,
                          math.radians(tuning.max_obliqueness_deg), tuning.max_range_m,
                          board_drop_after_s=tuning.board_drop_after_s, handover_appear_s=tuning.handover_appear_s,
                          look_sweep_rad_s=tuning.look_sweep_rad_s)
        self._ids: list[int] = []
        self.last_detections: list = []  # every tag found in the last frame (Detection)

    def update(self, frame, pan_angle_at_capture_rad: float,
               head_yaw_prior: tuple[float, float] | None = None, prior: PosePrior | None = None) -> HeadPose | None:
        """Head pose from this frame, or None. `prior`: the daemon's prediction of the head at the frame's
        exposure (the solver's yaw prior and the fix gate, estimator.py); `head_yaw_prior` = (θ_head, σ) rad at
        capture, a yaw prior alone: only worth passing if good to well under a degree (docs/localization.md)."""
        gray = frame.image  # grey or BGR: the detector turns only the crops it searches grey
        size = self.marker_map.tag_size_m
        pan = float(pan_angle_at_capture_rad)
        if self.roi_tracking:
            # every tag seen last frame, and every mapped tag the pose carried on to this frame puts in view, each
            # in its crop: the pose is solved from all of them, not just the one the pan follows
            expected = self.estimator.expected_corners_px(slack_px=EXPECTED_SLACK_PX, stamp_s=frame.stamp_s,
                                                          pan_rad=pan)
            dets = self.detector.track_many(gray, self.intrinsics, size, focus_id=self.pan.followed_id,
                                            expected_corners_px=expected)
        else:
            dets = self.detector.detect(gray, self.intrinsics, size, estimate_pose=False)
        self.last_detections = dets
        self._ids = [d.id for d in dets]
        self.pan.on_frame(frame.stamp_s, self._ids)
        fix = self.estimator.update(dets, pan_angle_at_capture_rad, frame.stamp_s, head_yaw_prior,
                                    followed_id=self.pan.followed_id, prior=prior)
        if fix is not None:
            self.pan.on_fix(fix.marker_ids, (fix.x_m, fix.y_m), fix.yaw_rad, fix.stamp_s)
        return fix

    def last_detection_ids(self) -> list[int]:
        return self._ids

    @property
    def gate(self) -> GateStats:
        """How the fix gate has judged the solutions so far (the estimator's)."""
        return self.estimator.gate

    def close(self) -> None:
        self.detector.close()


def build_localizer(intrinsics_file: str, marker_map_file: str, camera_ahead_of_pan_axis_m: float,
                    camera_height_m: float, pan_limit_rad: float, decimate: float, roi_tracking: bool,
                    aim: str = "square", tuning: EstimatorTuning = DEFAULT_TUNING) -> Localizer:
    geometry = HeadGeometry(camera_ahead_of_pan_axis_m, camera_height_m)
    return Localizer(load_intrinsics(intrinsics_file), load_marker_map(marker_map_file), geometry,
                     pan_limit_rad, decimate, roi_tracking, aim, tuning)

"""The daemon's view of localisation: one frame in, a head pose (or None) out, and the pan's owner beside it.

The pose is solved from every mapped tag in the frame at once (estimator.py, level_pose.py), so with ROI
tracking on, every tag is tracked, not only the one the pan axis follows.

Wraps the detector (created once), the intrinsics, the marker map, the estimator and the pan's owner (`pan`, a
PanAim: the board it follows, its commands, the acquire sweep), so the control loop holds one object and the
harness and the robot build it from the same config keys. The estimator reports each fix (the markers it used);
`update` hands it to the owner, which decides which board the pan follows; the detector searches first where
that board is.

Two halves, for the worker (worker.py) that runs detection beside the control loop: `locate` is the compute
(detector and estimator: only the worker's thread touches them), `take` is what the loop does with a result (the
pan's owner hears of the fix; the detections become the last ones: only the loop's thread touches those).
`exchange` is both at once, in the loop (`localization.worker: inline`); `update` is the same for tools and tests.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from firmware_py.compute_scale import ComputeStretch, spin_releasing_gil

from .detector import Detection, DetectWork, TagDetector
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
from .synthetic import TagPlacement, render_tags, tag_pose_in_camera

EXPECTED_SLACK_PX = 48.0  # tags this far outside the predicted view are searched too, if the found ones say so
WARM_UP_RANGE_M = 1.5  # the warm-up frame shows the first mapped board from this far, square on


class Frame(Protocol):
    """What localisation needs of a camera frame (firmware_py.devices.base.Frame has it; localisation does not
    import the devices: the import contract keeps them independent)."""

    @property
    def image(self) -> np.ndarray: ...  # grey or BGR

    @property
    def stamp_s(self) -> float: ...  # its exposure, on the daemon's clock


@dataclass(frozen=True)
class Located:
    """One frame's result: its detections and head pose (None: no fix), and what the work cost."""

    frame: object  # the Frame (firmware_py.devices.base) the result is of
    pan_rad: float  # the pan angle at its exposure, as used
    detections: list[Detection]
    fix: HeadPose | None
    detect_s: float  # the detection stage's CPU time (its thread's), of which `work.c_s` in C with the GIL released
    pose_s: float  # the pose stage's CPU time (Python and numpy: the GIL held)
    work: DetectWork  # the searches: regions, decimated pixels, tags decoded
    solve_starts: int = 0  # starts of the solve that gave the fix (1: tracked from the last pose); 0: no fix

    @property
    def compute_s(self) -> float:
        return self.detect_s + self.pose_s


class Localizer:
    def __init__(self, intrinsics: CameraIntrinsics, marker_map: MarkerMap, geometry: HeadGeometry,
                 pan_limit_rad: float, decimate: float = 2.0, roi_tracking: bool = True, aim: str = "square",
                 tuning: EstimatorTuning = DEFAULT_TUNING, detector_threads: int = 1):
        self.intrinsics, self.marker_map, self.roi_tracking = intrinsics, marker_map, roi_tracking
        self.detector = TagDetector(family=marker_map.tag_family, quad_decimate=decimate, nthreads=detector_threads)
        self.estimator = LocalizationEstimator(marker_map, geometry, tuning=tuning, intrinsics=intrinsics)
        self.pan = PanAim(marker_map, pan_limit_rad, math.radians(tuning.switch_margin_deg), aim,
                          math.radians(tuning.max_obliqueness_deg), tuning.max_range_m,
                          board_drop_after_s=tuning.board_drop_after_s, handover_appear_s=tuning.handover_appear_s,
                          look_sweep_rad_s=tuning.look_sweep_rad_s)
        self._ids: list[int] = []
        self.last_detections: list = []  # every tag found in the last frame the loop took (Detection)
        self.located_frames = 0  # results the loop took

    def start(self) -> None:
        """Inline (`localization.worker: inline`): the warm-up, on the loop's thread, before its first tick."""
        self.warm_up()

    def update(self, frame: Frame, pan_angle_at_capture_rad: float,
               head_yaw_prior: tuple[float, float] | None = None, prior: PosePrior | None = None) -> HeadPose | None:
        """Head pose from this frame, or None, at once (tools and tests). `prior`: the daemon's prediction of the
        head at the frame's exposure (the solver's yaw prior and the fix gate, estimator.py); `head_yaw_prior` =
        (θ_head, σ) rad at capture, a yaw prior alone: only worth passing if good to well under a degree
        (docs/localization.md)."""
        return self.take(self.locate(frame, pan_angle_at_capture_rad, self.pan.followed_id, head_yaw_prior,
                                     prior=prior)).fix

    def exchange(self, frame: Frame | None, pan_angle_at_capture_rad: float | None,
                 prior: PosePrior | None = None) -> Located | None:
        """The loop's call (`localization.worker: inline`): this frame located now; None without a frame."""
        if frame is None:
            return None
        return self.take(self.locate(frame, float(pan_angle_at_capture_rad), self.pan.followed_id, prior=prior))

    def locate(self, frame: Frame, pan_angle_at_capture_rad: float, followed_id: int | None,
               head_yaw_prior: tuple[float, float] | None = None, stretch: ComputeStretch | None = None,
               prior: PosePrior | None = None) -> Located:
        """Markers and head pose of one frame, the pan at its exposure, the board the pan followed when it was
        handed over and the prediction then (`prior`) given; the detector and estimator only. `stretch`: the
        compute scale (compute_scale.py), each stage stretched as it holds the CPU (detection's C with the GIL
        released, the rest holding it)."""
        t0 = time.thread_time()  # the stages' own compute: this thread's CPU time (not waits, not other processes)
        work0 = self.detector.work
        self.detector.work = DetectWork()
        try:
            dets = self._detect(frame, float(pan_angle_at_capture_rad), followed_id)
            work = self.detector.work
        finally:
            self.detector.work = work0
        detect_s = time.thread_time() - t0
        if stretch is not None:
            stretch.stretch(work.c_s, spin_releasing_gil)
            stretch.stretch(detect_s - work.c_s)
        t1 = time.thread_time()
        fix = self.estimator.update(dets, pan_angle_at_capture_rad, frame.stamp_s, head_yaw_prior,
                                    followed_id=followed_id, prior=prior)
        pose_s = time.thread_time() - t1
        if stretch is not None:
            stretch.stretch(pose_s)
        starts = self.estimator.last_solution.n_starts if fix is not None else 0
        return Located(frame, float(pan_angle_at_capture_rad), dets, fix, detect_s, pose_s, work, starts)

    def _detect(self, frame: Frame, pan: float, followed_id: int | None) -> list[Detection]:
        gray = frame.image  # grey or BGR: the detector turns only the crops it searches grey
        size = self.marker_map.tag_size_m
        if not self.roi_tracking:
            return self.detector.detect(gray, self.intrinsics, size, estimate_pose=False)
        # every tag seen last frame, and every mapped tag the pose carried on to this frame puts in view, each
        # in its crop: the pose is solved from all of them, not just the one the pan follows
        expected = self.estimator.expected_corners_px(slack_px=EXPECTED_SLACK_PX, stamp_s=frame.stamp_s, pan_rad=pan)
        return self.detector.track_many(gray, self.intrinsics, size, focus_id=followed_id,
                                        expected_corners_px=expected)

    def take(self, located: Located) -> Located:
        """A result reaches the loop: the pan's owner hears of its fix; its detections become the last ones."""
        self.last_detections = located.detections
        self._ids = [d.id for d in located.detections]
        self.located_frames += 1
        self.pan.on_frame(located.frame.stamp_s, self._ids)
        fix = located.fix
        if fix is not None:
            self.pan.on_fix(fix.marker_ids, (fix.x_m, fix.y_m), fix.yaw_rad, fix.stamp_s)
        return located

    def warm_up(self) -> None:
        """One full scan and one tracked search of a synthetic frame of the first mapped board, and a pose solved
        from it by a throwaway estimator, on the calling thread: the first real frame then costs what every
        frame does (the detector's buffers and thread pool, OpenCV's and numpy's first calls are paid here).
        The detector's tracking state is left as it was (empty)."""
        marker = next(iter(self.marker_map.markers.values()), None)
        if marker is None or self.intrinsics.width is None:
            return
        beta = marker.beta_rad
        cam = marker.position_m + np.array([-math.cos(beta), -math.sin(beta), 0.0]) * WARM_UP_RANGE_M
        cam[2] = self.estimator.geometry.camera_height_m
        pose_r, pose_t = tag_pose_in_camera(marker.rotation_tag_to_world, marker.position_m, cam, beta)
        image = render_tags(self.intrinsics, [TagPlacement(marker.id, pose_r, pose_t)], self.marker_map.tag_size_m,
                            supersample=2)
        scratch = LocalizationEstimator(self.marker_map, self.estimator.geometry, self.estimator.tuning,
                                        self.intrinsics)
        size = self.marker_map.tag_size_m
        for stamp_s in (0.0, 0.1):
            dets = self.detector.track_many(image, self.intrinsics, size, focus_id=marker.id)
            scratch.update(dets, 0.0, stamp_s)
        self.detector.forget()

    def last_detection_ids(self) -> list[int]:
        """The ids of the last result the loop took."""
        return self._ids

    @property
    def gate(self) -> GateStats:
        """How the fix gate has judged the solutions so far (the estimator's)."""
        return self.estimator.gate

    def close(self) -> None:
        self.detector.close()


def build_localizer(intrinsics_file: str, marker_map_file: str, camera_ahead_of_pan_axis_m: float,
                    camera_height_m: float, pan_limit_rad: float, decimate: float, roi_tracking: bool,
                    aim: str = "square", tuning: EstimatorTuning = DEFAULT_TUNING,
                    detector_threads: int = 1) -> Localizer:
    geometry = HeadGeometry(camera_ahead_of_pan_axis_m, camera_height_m)
    return Localizer(load_intrinsics(intrinsics_file), load_marker_map(marker_map_file), geometry,
                     pan_limit_rad, decimate, roi_tracking, aim, tuning, detector_threads)

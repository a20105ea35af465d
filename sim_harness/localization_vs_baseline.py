"""Localisation per frame, ours against pupil-apriltags on the full frame, on frames of a real harness run.

Record: the unchanged daemon runs in the lock-step harness; every frame its localisation worker locates is
logged in order with what the job carried (the pan at exposure, the board the pan followed).
Replay: a fresh Localizer built from the same config locates the same frames with the same inputs in the same
order, so it finds the same tags and poses as in the run; each frame is also handed to the baseline a user
would write, pupil-apriltags' Detector with its defaults on the whole grey frame with estimate_tag_pose. The
two are timed on the same frame one after the other (order alternating, so neither always finds the caches
warm).

Agreement: for every tag both found, the largest corner difference (px, both in OpenCV's pixel convention);
the tags only one of them found; and the head pose: ours against the same estimator state solving from the
full-frame detections (a copy of the estimator taken before the frame).
"""
from __future__ import annotations

import copy
import math
import tempfile
import time
from dataclasses import dataclass, field

import cv2
import numpy as np
import pupil_apriltags

from firmware_py.angles import wrap_angle
from firmware_py.compute_scale import ComputeStretch
from firmware_py.config import load_config
from firmware_py.daemon.factory import build_localizer
from firmware_py.devices.base import Frame
from firmware_py.localization.detector import free_detector
from sim_harness.harness import DEFAULT_CONFIG, Harness, with_overrides


@dataclass
class LocalizerCalls:
    """What the daemon's worker asked its localiser, in order: ("locate", image, pan, stamp, followed_id)."""

    calls: list = field(default_factory=list)
    update_ms: list = field(default_factory=list)  # as timed inside the run (the worker's own view)

    @property
    def frames(self) -> int:
        return len(self.calls)


class _Recording:
    """Wraps the worker's Localizer; passes everything through and logs each frame located."""

    def __init__(self, inner, log: LocalizerCalls):
        self._inner, self._log = inner, log

    def locate(self, frame, pan_angle_at_capture_rad, followed_id, head_yaw_prior=None, stretch=None, prior=None):
        self._log.calls.append(("locate", frame.image.copy(), float(pan_angle_at_capture_rad), float(frame.stamp_s),
                                followed_id, prior))
        t0 = time.perf_counter()
        out = self._inner.locate(frame, pan_angle_at_capture_rad, followed_id, head_yaw_prior, stretch, prior)
        self._log.update_ms.append((time.perf_counter() - t0) * 1e3)
        return out

    def __getattr__(self, name):
        return getattr(self._inner, name)


def record_run(duration_s: float = 60.0, controller: str = "los", path: str = "circle:r=2",
               start=(-0.25, 2.0, math.pi), **overrides):
    """Run the harness (lock-step, nothing written) with the localiser's calls recorded.
    Returns (HarnessRun, LocalizerCalls)."""
    cfg = with_overrides(load_config(DEFAULT_CONFIG), controller=controller, path=path, start=list(start),
                         duration=duration_s, target_distance=1e5, **overrides)
    log = LocalizerCalls()
    with tempfile.TemporaryDirectory() as tmp:
        h = Harness(cfg, DEFAULT_CONFIG, tmp, record=False)
        h.daemon.loc.localizer = _Recording(h.daemon.loc.localizer, log)  # the lock-step worker's localiser
        run = h.run()
    return run, log


def replay(cfg, log: LocalizerCalls, compute_scale: float = 1.0) -> dict:
    """Time ours and the full-frame baseline on every recorded frame and compare them (see the docstring).
    `compute_scale` K: ours stretched K× as on the worker (firmware_py/compute_scale.py); the baseline is not."""
    ours = build_localizer(cfg)
    ours.warm_up()  # as the daemon's worker is before its first frame
    baseline = pupil_apriltags.Detector(families=ours.marker_map.tag_family)  # the defaults a user gets
    try:
        return _replay(ours, baseline, log, ComputeStretch(compute_scale))
    finally:
        ours.close()
        free_detector(baseline)  # never leave a bare Detector to its own __del__ (it can segfault)


def _replay(ours, baseline, log: LocalizerCalls, stretch: ComputeStretch) -> dict:
    intr, size = ours.intrinsics, ours.marker_map.tag_size_m
    camera_params = (intr.fx, intr.fy, intr.cx + 0.5, intr.cy + 0.5)  # AprilTag's pixel-centre convention
    t_ours, t_base, corner_diff, pose_dxy, pose_dyaw = [], [], [], [], []
    only_base = only_ours = both = full_scans = 0
    n = 0
    for _, image, pan, stamp, followed_id, prior in log.calls:
        frame = Frame(image=image, stamp_s=stamp, frame_id=n)
        shadow = copy.deepcopy(ours.estimator)  # the estimator as it was before this frame
        if n % 2 == 0:
            base_dets, tb = _time(_detect_full_frame, baseline, image, camera_params, size)
            located, to = _time(ours.locate, frame, pan, followed_id, None, stretch, prior)
        else:
            located, to = _time(ours.locate, frame, pan, followed_id, None, stretch, prior)
            base_dets, tb = _time(_detect_full_frame, baseline, image, camera_params, size)
        pose = ours.take(located).fix
        n += 1
        full_scans += ours.detector.last_path == "full"
        t_ours.append(to)
        t_base.append(tb)
        mine = {d.id: d for d in ours.last_detections}
        theirs = {int(d.tag_id): d.corners - 0.5 for d in base_dets if int(d.tag_id) in ours.marker_map.markers}
        both += len(mine.keys() & theirs.keys())
        only_ours += len(mine.keys() - theirs.keys())
        only_base += len(theirs.keys() - mine.keys())
        corner_diff += [float(np.max(np.abs(mine[i].corners_px - theirs[i]))) for i in mine.keys() & theirs.keys()]
        # the pose the same estimator state gives from the full frame's detections
        full = ours.detector.detect(image, intr, size, estimate_pose=False)
        ref = shadow.update(full, pan, stamp, followed_id=followed_id, prior=prior)
        if pose is not None and ref is not None:
            pose_dxy.append(math.hypot(pose.x_m - ref.x_m, pose.y_m - ref.y_m))
            pose_dyaw.append(abs(wrap_angle(pose.yaw_rad - ref.yaw_rad)))
    pct = lambda xs, q: float(np.percentile(xs, q)) if xs else math.nan
    return {
        "loc_frames": n,
        "loc_full_frame_p50_ms": pct(t_base, 50), "loc_full_frame_p99_ms": pct(t_base, 99),
        "loc_ours_p50_ms": pct(t_ours, 50), "loc_ours_p99_ms": pct(t_ours, 99), "loc_ours_max_ms": max(t_ours),
        "loc_speedup_p50": pct(t_base, 50) / pct(t_ours, 50),
        "loc_in_run_p50_ms": pct(log.update_ms, 50), "loc_in_run_p99_ms": pct(log.update_ms, 99),
        "loc_full_scans": full_scans,  # frames ours searched whole (first frame, lost view, pan swing)
        "loc_tags_both": both, "loc_tags_only_full_frame": only_base, "loc_tags_only_ours": only_ours,
        "loc_corner_diff_p99_px": pct(corner_diff, 99), "loc_corner_diff_max_px": max(corner_diff, default=math.nan),
        "loc_pose_poses_compared": len(pose_dxy),
        "loc_pose_dxy_p99_m": pct(pose_dxy, 99),
        "loc_pose_dxy_max_m": max(pose_dxy, default=math.nan),  # a tag entering the view found a frame late
        "loc_pose_dyaw_max_rad": max(pose_dyaw, default=math.nan),
    }


def _detect_full_frame(baseline, image, camera_params, size_m: float):
    """The baseline as a user would call it: the grey conversion is part of its time."""
    return baseline.detect(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY), True, camera_params, size_m)


def _time(fn, *args):
    """fn(*args) and its wall time in ms."""
    t0 = time.perf_counter()
    out = fn(*args)
    return out, (time.perf_counter() - t0) * 1e3

"""Detection timing on synthetic 640×480 frames (for `make bench`): full frame vs the ROI fast path, and
the level pose solve.

The frames show one 0.24 m tag36h11 board 1–3 m away, swinging a few pixels per frame as the head does,
with σ = 2 grey-level sensor noise (noise matters: it is what makes the full-frame threshold step slow).
"""
from __future__ import annotations

import math
import time

import numpy as np

from .detector import TagDetector
from .geometry import level_frame_in_world
from .intrinsics import CameraIntrinsics
from .level_pose import project_level, solve_level_pose, tag_corners_world_m
from .synthetic import TagPlacement, render_tags


def _frames(n: int, seed: int = 0) -> list[np.ndarray]:
    intr = CameraIntrinsics(615.0, 615.0, 320.0, 240.0, (), 640, 480)
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        z = 1.0 + 2.0 * i / max(1, n - 1)  # approaching from 3 m to 1 m, played backwards
        yaw = 0.3 * math.sin(0.4 * i)
        c, s = math.cos(yaw), math.sin(yaw)
        r = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
        img = render_tags(intr, [TagPlacement(1, r, np.array([0.05 * math.sin(0.3 * i), 0.02, z]))], 0.24,
                          supersample=2)
        out.append(np.clip(img + rng.normal(0, 2, img.shape), 0, 255).astype(np.uint8))
    return out


def bench_detection(n_frames: int = 20, repeats: int = 5, quad_decimate: float = 2.0) -> dict[str, float]:
    """p50/p99 detection times (ms) per 640×480 frame, one thread."""
    intr = CameraIntrinsics(615.0, 615.0, 320.0, 240.0, (), 640, 480)
    frames = _frames(n_frames)
    det = TagDetector(quad_decimate=quad_decimate, nthreads=1)
    full, roi = [], []
    for _ in range(repeats):
        for f in frames:
            t0 = time.perf_counter()
            det.detect(f, intr, 0.24)
            full.append(time.perf_counter() - t0)
    for _ in range(repeats):
        det.forget()
        for f in frames:  # a sequence: each frame is searched around where the previous one showed the tag
            t0 = time.perf_counter()
            det.track(f, intr, 0.24, focus_id=1)
            if det.last_path == "roi":
                roi.append(time.perf_counter() - t0)
    ms = lambda xs, q: float(np.percentile(np.array(xs) * 1e3, q)) if xs else math.nan
    solve = _solve_times(repeats * n_frames)
    return {"detect_full_p50_ms": ms(full, 50), "detect_full_p99_ms": ms(full, 99),
            "detect_roi_p50_ms": ms(roi, 50), "detect_roi_p99_ms": ms(roi, 99),
            "detect_roi_hit_frac": len(roi) / max(1, repeats * (n_frames - 1)),  # first frame: full
            "level_pose_p50_ms": ms(solve, 50), "level_pose_p99_ms": ms(solve, 99)}


def _solve_times(n: int) -> list[float]:
    """solve_level_pose for two 0.24 m tags 0.6 m apart, 3 m away, corners with 0.1 px noise, 4 starts."""
    k = (615.0, 615.0, 320.0, 240.0)
    world = np.array([tag_corners_world_m(np.array([x, 3.0, 0.25]), level_frame_in_world(math.pi / 2), 0.24)
                      for x in (2.0, 2.6)]).reshape(-1, 3)
    cam, yaw = np.array([2.3, 0.0, 0.12]), math.pi / 2
    px, _ = project_level(world, cam, yaw, k)
    px = px + np.random.default_rng(0).normal(0.0, 0.1, px.shape)
    starts = np.array([[2.4, -0.1, 0.12, yaw - 0.05], [2.2, 0.1, 0.12, yaw + 0.1], [2.3, 0.0, 0.12, yaw]])
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        solve_level_pose(world, px, k, starts, 0.12)
        out.append(time.perf_counter() - t0)
    return out


if __name__ == "__main__":
    for k, v in bench_detection().items():
        print(f"{k:24s} {v:8.3f}")

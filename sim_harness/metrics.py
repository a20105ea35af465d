"""The path-following figures (defined below), computed once from arrays: `run_summary` is the one function the
harness, the evaluation and the analysis of a recorded run all call, and `track_path` the one replay of the
path tracker over a head trajectory.

- converged: |d_p| of the true head stays within `band_m` (0.10 m) for `hold_s` (5 s) while the head moves
  along the path at no less than half the nominal gait speed over that stretch (a robot standing still on the
  path has not converged); convergence_time_s is the start of the first such stretch;
- cross_track_*: |d_p| over the run after convergence (the whole run when it never converges);
- head_swing_p95_rad: 95th percentile of |φ¹(t+1) − φ¹(t)| over policy steps;
- reached_target, time_to_target_s: whether and when the run ended at its target point;
- speed_along_path_m_s: progress along the path (arc length) per second, up to the target when reached;
- progress_m: arc length followed along the path (within the join band, from where the robot joined it) up to
  the last sample: the goal rule's progress (firmware_py.path_tracker.TrackerBatch);
- localization_error_*: |estimate − truth| of the head over the samples that have an estimate;
- pan_abs_max_rad, marker_visible_frac: the largest |pan angle|, the fraction of frames with a marker seen.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from firmware_py.path_tracker import DEFAULT_JOIN_BAND_M, PathTracker
from firmware_py.paths import Path

BAND_M = 0.10
HOLD_S = 5.0
NOMINAL_SPEED_M_S = 0.27  # the straight gait's speed (docs/sim_model.md: α 0.3 rad, 0.5 Hz, δ −1.2 rad)
MIN_SPEED_FRACTION = 0.5


def convergence_time_s(t_s: np.ndarray, d_p_m: np.ndarray, band_m: float = BAND_M, hold_s: float = HOLD_S,
                       progress_m: np.ndarray | None = None,
                       min_speed_m_s: float = MIN_SPEED_FRACTION * NOMINAL_SPEED_M_S):
    """Start of the first stretch of at least hold_s with |d_p| ≤ band_m (and, given the arc-length progress,
    at least `min_speed_m_s` along the path over the stretch), or None."""
    t = np.asarray(t_s, dtype=float)
    inside = np.abs(np.asarray(d_p_m, dtype=float)) <= band_m
    outside_before = np.concatenate([[0], np.cumsum(~inside)])  # outside samples in [0, i)
    ends = np.searchsorted(t, t + hold_s - 1e-9)  # first sample at least hold_s after each start
    for i in np.flatnonzero(inside):
        j = ends[i]
        if j >= len(t):
            return None
        if outside_before[j + 1] - outside_before[i]:
            continue
        if progress_m is not None:
            speed = (progress_m[j] - progress_m[i]) / (t[j] - t[i])
            if speed < min_speed_m_s:
                continue
        return float(t[i])
    return None


def tracking_figures(t_s, d_p_m, head_cmd_rad, band_m: float = BAND_M, hold_s: float = HOLD_S,
                     progress_m=None, reached_target: bool | None = None) -> dict:
    """The figures of one run. progress_m (arc length since the start, per sample) makes `converged` need
    motion along the path as well, and gives the speed; reached_target says whether the run ended at the
    target (its last sample is then the arrival)."""
    t = np.asarray(t_s, dtype=float)
    d = np.abs(np.asarray(d_p_m, dtype=float))
    prog = None if progress_m is None else np.asarray(progress_m, dtype=float)
    t_conv = convergence_time_s(t, d, band_m, hold_s, prog)
    after = d[t >= t_conv] if t_conv is not None else d
    duration = float(t[-1] - t[0]) if t.size else 0.0
    out = {
        "converged": t_conv is not None,
        "convergence_time_s": t_conv,
        "cross_track_mean_m": float(np.mean(after)) if after.size else None,
        "cross_track_p95_m": float(np.percentile(after, 95)) if after.size else None,
        "cross_track_max_m": float(np.max(after)) if after.size else None,
        "head_swing_p95_rad": head_swing_p95_rad(head_cmd_rad),
    }
    if reached_target is not None:
        out["reached_target"] = bool(reached_target)
        out["time_to_target_s"] = duration if reached_target else None
    if prog is not None:
        out["speed_along_path_m_s"] = float(prog[-1] - prog[0]) / duration if duration > 0 else None
    return out


def head_swing_p95_rad(head_cmd_rad) -> float | None:
    """95th percentile of |φ¹(t+1) − φ¹(t)| over the policy steps' head commands (None for fewer than two)."""
    swing = np.abs(np.diff(np.asarray(head_cmd_rad, dtype=float)))
    return float(np.percentile(swing, 95)) if swing.size else None


def localization_figures(true_xy, est_xy) -> dict:
    """Error of the estimate against the truth over the ticks that have an estimate."""
    pairs = [(t, e) for t, e in zip(true_xy, est_xy) if e is not None]
    if not pairs:
        return {"localization_error_mean_m": None, "localization_error_p95_m": None}
    err = np.array([np.hypot(t[0] - e[0], t[1] - e[1]) for t, e in pairs])
    return {"localization_error_mean_m": float(np.mean(err)), "localization_error_p95_m": float(np.percentile(err, 95))}


@dataclass(frozen=True)
class PathTrack:
    """The path tracker's view of one head trajectory, sample by sample."""

    d_p_m: np.ndarray  # cross-track error, + left of the path
    progress_m: np.ndarray  # arc length since the first sample
    s_m: np.ndarray  # arc length of the closest path point
    s_start_m: float
    s_target_m: float
    target_xy: np.ndarray


def track_path(path: Path, target_distance_m: float, head_xy, join_band_m: float = DEFAULT_JOIN_BAND_M) -> PathTrack:
    """Replay the path tracker over head_xy ((N, 2), N ≥ 1), measured from its first point: the task starts
    where the robot stands when it starts following, as in the daemon and the environment, and progress
    counts from where it joins the path (the goal rule, firmware_py.path_tracker.TrackerBatch)."""
    xy = np.asarray(head_xy, dtype=float).reshape(-1, 2)
    tracker = PathTracker(path, target_distance_m, join_band_m)
    tracker.reset(xy[0])
    states = [tracker.update(p) for p in xy]
    return PathTrack(np.array([s.d_p_m for s in states]), np.array([s.progress_m for s in states]),
                     np.array([s.s_m for s in states]), tracker.s_start_m, tracker.s_target_m, tracker.target_xy)


def run_summary(t_s, head_xy, head_cmd_rad, path: Path | None = None, target_distance_m: float | None = None, *,
                track: PathTrack | None = None, est_xy=None, reached_target: bool | None = None,
                pan_rad=None, marker_seen=None, join_band_m: float = DEFAULT_JOIN_BAND_M) -> dict:
    """The summary figures of one run (module docstring) from its series: t_s and head_xy (true head, per
    sample), head_cmd_rad (φ¹ at each policy step), the path and target distance (or their `track`, already
    replayed over head_xy), and optionally est_xy (the estimate at each sample, None where there is none),
    reached_target, pan_rad (per sample) and marker_seen (per camera frame: a marker was detected)."""
    if track is None and len(head_xy):
        track = track_path(path, target_distance_m, head_xy, join_band_m)
    # no head position at all (a robot run without a single fix): the tracking figures are None
    d_p, progress = (track.d_p_m, track.progress_m) if track is not None else (np.zeros(0), np.zeros(0))
    out = tracking_figures(t_s, d_p, head_cmd_rad, progress_m=progress, reached_target=reached_target)
    out["progress_m"] = float(progress[-1]) if progress.size else None
    if pan_rad is not None:
        pan = np.abs(np.asarray(pan_rad, dtype=float))
        out["pan_abs_max_rad"] = float(np.max(pan)) if pan.size else None
    if marker_seen is not None:
        seen = np.asarray(marker_seen, dtype=bool)
        out["marker_visible_frac"] = float(np.mean(seen)) if seen.size else 0.0
    if est_xy is not None:
        out.update(localization_figures(head_xy, est_xy))
    return out

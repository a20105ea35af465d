"""The summary of one recorded run: the harness summary's figures through sim_harness.metrics.run_summary
(the same function the harness and the evaluation call), plus timing, frames, fixes and state transitions.

The figures come from the true head positions (/truth) when the run has them (harness), else from the
daemon's estimate (robot), as `cross_track_source` says; the estimate's own figures are under `estimated`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from firmware_py.daemon.states import State
from firmware_py.paths import Path, parse_path
from sim_harness.analysis.load import Run, Series, number, series_of
from sim_harness.metrics import PathTrack, run_summary, track_path

LOCALIZATION_KEYS = ("localization_error_mean_m", "localization_error_p95_m")


@dataclass
class Trajectory:
    """One head trajectory (true or estimated) over the samples where it is known, and its path track."""

    t_s: np.ndarray
    xy: np.ndarray  # (N, 2)
    track: PathTrack


@dataclass
class Analysis:
    """What the plots need besides the summary."""

    series: Series
    path: Path
    true: Trajectory | None
    est: Trajectory | None


def trajectory(path: Path, target_distance_m: float, t: np.ndarray, xy: np.ndarray) -> Trajectory | None:
    ok = np.all(np.isfinite(xy), axis=1) & np.isfinite(t) if len(xy) else np.zeros(0, dtype=bool)
    if not ok.any():
        return None
    return Trajectory(t[ok], xy[ok], track_path(path, target_distance_m, xy[ok]))


def estimate_at_truth(s: Series, tick_s: float) -> list:
    """The daemon's estimate paired with each true sample as the harness pairs them: the truth stamped t
    (recorded once before the first tick and after each tick) with the estimate the tick at t logged."""
    if not len(s.truth_t) or not len(s.t):
        return [None] * len(s.truth_t)
    idx = np.searchsorted(s.t, s.truth_t + 0.5 * tick_s, side="right") - 1
    out = []
    for i, t in zip(idx, s.truth_t):
        same = i >= 0 and abs(s.t[i] - t) < 0.5 * tick_s
        e = s.est_xy[i] if same else (math.nan, math.nan)
        out.append(None if not np.all(np.isfinite(e)) else (float(e[0]), float(e[1])))
    return out


def _pct(a: np.ndarray, q: float):
    a = a[np.isfinite(a)]
    return float(np.percentile(a, q)) if a.size else None


def _pan(s: Series) -> tuple[np.ndarray, str]:
    """The pan angle per sample and where it comes from: true, else measured, else commanded."""
    if s.truth_t.size:
        pan, source = s.truth_pan, "truth"
    elif np.isfinite(s.pan_meas).any():
        pan, source = s.pan_meas, "measured"
    else:
        pan, source = s.pan_cmd, "command"
    return pan[np.isfinite(pan)], source


def final_state(s: Series) -> str | None:
    """The last tick's state, or the state a transition after it went to (go_safe at the end of a run)."""
    last_tick_t = float(s.t[-1]) if len(s.t) else -math.inf
    if s.transitions and number(s.transitions[-1]["t_s"]) >= last_tick_t:
        return s.transitions[-1]["to"]
    return s.state[-1] if s.state else None


def faults_of(transitions: list[dict]) -> dict[str, int]:
    """The faults that stopped the robot, by kind (the reason's text before its first colon)."""
    faults: dict[str, int] = {}
    for tr in transitions:
        if tr["to"] == State.FAULT.value:
            kind = str(tr["reason"] or "").split(":", 1)[0] or "unknown"
            faults[kind] = faults.get(kind, 0) + 1
    return faults


def _figures(s: Series, main: Trajectory | None, head_steps: np.ndarray, tick_s: float, reached: bool) -> dict:
    """run_summary over the main trajectory (truth, else estimate), with the pan and marker figures."""
    pan, _ = _pan(s)
    # the estimate's error needs the truth: without it (a robot run) there is nothing to pair
    est_xy = estimate_at_truth(s, tick_s) if main is not None and s.truth_t.size else None
    figures = run_summary(main.t_s if main else [], main.xy if main else [], head_steps,
                          track=main.track if main else None, est_xy=est_xy, reached_target=reached,
                          pan_rad=pan, marker_seen=s.det_count[s.located] > 0)
    if est_xy is None:
        figures.update(dict.fromkeys(LOCALIZATION_KEYS))
    return figures


def _estimated_figures(est: Trajectory | None, head_steps: np.ndarray) -> dict | None:
    if est is None:
        return None
    figures = run_summary(est.t_s, est.xy, head_steps, track=est.track)
    figures.pop("head_swing_p95_rad")  # the same commands as the main figures'
    return figures


def _timing(s: Series) -> dict:
    return {"tick_p50_ms": _pct(s.compute_ms, 50), "tick_p99_ms": _pct(s.compute_ms, 99),
            "tick_max_ms": _pct(s.compute_ms, 100), "tick_period_ms": s.period_ms,
            "deadline_misses": int(s.deadline_miss.sum())}


def _counts(run: Run, s: Series) -> dict:
    fix_age = s.fix_age[np.isfinite(s.fix_age)]
    return {"ticks": len(run.ticks), "frames": int(s.has_frame.sum()), "fixes": int(s.new_fix.sum()),
            "policy_steps": int(s.policy_step.sum()),
            "fix_age_max_s": float(fix_age.max()) if fix_age.size else None}


def summarize(run: Run, path_spec: str | None = None, target_distance_m: float | None = None) -> tuple[dict, Analysis]:
    """The summary dict of the run (path and target distance: the config's unless given) and the plots' data."""
    cfg = run.config
    spec = path_spec or cfg.task.path
    td = float(target_distance_m if target_distance_m is not None else cfg.task.target_distance_m)
    s = series_of(run)
    path = parse_path(spec)
    true = trajectory(path, td, s.truth_t, s.truth_xy)
    est = trajectory(path, td, s.t, s.est_xy)
    main = true if true is not None else est
    head_steps = s.head_cmd[s.policy_step]
    head_steps = head_steps[np.isfinite(head_steps)]
    t_all = s.truth_t if s.truth_t.size else s.t
    t_all = t_all[np.isfinite(t_all)]
    end_state = final_state(s)
    out = {
        "run": run.name, "run_dir": str(run.path), "source": "harness" if run.is_harness else "robot",
        "telemetry_complete": run.telemetry_complete, "summary_json_present": run.recorded_summary is not None,
        "path": spec, "target_distance_m": td, "controller": cfg.controller.kind,
        "duration_s": float(t_all[-1] - t_all[0]) if t_all.size else 0.0,
        "cross_track_source": "truth" if true is not None else "estimate" if est is not None else None,
        **_figures(s, main, head_steps, 1.0 / cfg.rates.tick_hz, end_state == State.GOAL.value),
        "pan_source": _pan(s)[1],
        **_counts(run, s), **_timing(s),
        "final_state": end_state, "faults": faults_of(s.transitions), "transitions": s.transitions,
        "estimated": _estimated_figures(est, head_steps) if true is not None else None,
    }
    return out, Analysis(s, path, true, est)

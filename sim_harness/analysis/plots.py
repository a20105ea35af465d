"""The plots of one analysed run: trajectory.png, timeseries.png, timing.png (analyze.py's docstring says
what each shows). matplotlib is imported on first use, so the summary alone (--no-plots) needs none of it."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from firmware_py.config import Config
from firmware_py.daemon.states import State
from sim_harness.analysis.load import Series, number
from sim_harness.analysis.summary import Analysis, Trajectory
from sim_harness.metrics import BAND_M

FIGURES = ("trajectory.png", "timeseries.png", "timing.png")
STATE_COLOURS = {State.STARTUP.value: "0.55", State.ACQUIRE.value: "tab:orange", State.FOLLOW.value: "tab:green",
                 State.GOAL.value: "tab:blue", State.FAULT.value: "tab:red", State.SAFE.value: "tab:purple"}


def pyplot():
    import matplotlib  # noqa: PLC0415 - heavy, optional (sim extra): only the plots need it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415 - only after the backend is chosen

    return plt


def write_plots(res: dict, a: Analysis, cfg: Config, out: Path) -> list[Path]:
    plt = pyplot()
    return [plot_trajectory(res, a, out, plt), plot_timeseries(res, a, cfg, out, plt), plot_timing(res, a, out, plt)]


# -------------------------------------------------------------------------------------------- trajectory
def _path_samples(path, trajectories: list[Trajectory]) -> np.ndarray:
    s_vals = [v for tr in trajectories
              for v in (tr.track.s_start_m, tr.track.s_target_m, np.min(tr.track.s_m), np.max(tr.track.s_m))]
    lo, hi = min(s_vals) - 0.5, max(s_vals) + 0.5
    if hi - lo > 200:  # a runaway estimate: do not sample kilometres of path
        hi = lo + 200
    return path.sample(lo, hi, step_m=max(0.01, (hi - lo) / 2000))


def _draw_path(ax, res: dict, a: Analysis) -> None:
    trajectories = [tr for tr in (a.true, a.est) if tr is not None]
    if not trajectories:
        return
    pts = _path_samples(a.path, trajectories)
    ax.plot(pts[:, 0], pts[:, 1], color="0.35", lw=2.0, ls="--", label=f"desired path ({res['path']})", zorder=2)
    ref = trajectories[0].track
    ax.plot(*a.path.point_at(ref.s_start_m), "o", color="tab:green", ms=9, zorder=5,
            label="start (closest path point)")
    ax.plot(*ref.target_xy, "*", color="tab:red", ms=16, zorder=5,
            label=f"target ({res['target_distance_m']:g} m along the path)")


def plot_trajectory(res: dict, a: Analysis, out: Path, plt) -> Path:
    s = a.series
    fig, ax = plt.subplots(figsize=(9, 8), dpi=110)
    _draw_path(ax, res, a)
    if s.truth_xy.size:
        ax.plot(s.truth_xy[:, 0], s.truth_xy[:, 1], color="tab:blue", lw=1.6, label="true head (/truth)", zorder=3)
        ax.plot(*s.truth_xy[0], "s", color="tab:blue", ms=7, zorder=6, label="true head at t = 0")
    ok = np.all(np.isfinite(s.est_xy), axis=1)
    if ok.any():
        fx = s.new_fix & ok
        pts = s.est_xy[fx] if fx.any() else s.est_xy[ok]
        ax.plot(pts[:, 0], pts[:, 1], ".", color="tab:orange", ms=4, alpha=0.8, zorder=4,
                label="estimated head (/tick head_pose, each fix)")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(True, alpha=0.3)
    _legend(ax, loc="best", fontsize=9)
    if not ax.get_legend_handles_labels()[0]:
        ax.text(0.5, 0.5, "no positions in this run", transform=ax.transAxes, ha="center")
    ax.set_title(_title(res, "trajectory"))
    return _save(fig, out / "trajectory.png", plt)


# -------------------------------------------------------------------------------------------- time series
def _cross_track_axis(ax, a: Analysis) -> None:
    if a.true is not None:
        ax.plot(a.true.t_s, a.true.track.d_p_m, color="tab:blue", lw=1.4, label="true d_p")
    if a.est is not None:
        ax.plot(a.est.t_s, a.est.track.d_p_m, color="tab:orange", lw=1.0, label="estimated d_p")
    ax.axhspan(-BAND_M, BAND_M, color="tab:green", alpha=0.12, label=f"±{BAND_M:g} m convergence band")
    ax.axhline(0, color="0.4", lw=0.8)
    ax.set_ylabel("cross-track error d_p (m)\n+ left of the path")


def _joint_axis(ax, s: Series) -> None:
    ax.plot(s.t, s.head_cmd, color="tab:purple", lw=0.9, label="head joint φ¹ command (joints.cmd_rad[0])")
    ax.plot(s.t, s.phi_o, color="tab:red", lw=1.6, label="gait offset φ_o (controller.phi_o_rad)")
    ax.axhline(0, color="0.4", lw=0.8)
    ax.set_ylabel("angle (rad)")


def _pan_axis(ax, s: Series) -> None:
    ax.plot(s.t, s.pan_cmd, color="tab:cyan", lw=1.2, label="pan command")
    if np.isfinite(s.pan_meas).any():
        ax.plot(s.t, s.pan_meas, color="tab:olive", lw=1.0, ls=":", label="pan measured")
    if s.truth_t.size:
        ax.plot(s.truth_t, s.truth_pan, color="tab:blue", lw=1.0, alpha=0.8, label="pan true (/truth)")
    ax.set_ylabel("pan angle (rad)")


def _detections_axis(ax, s: Series, cfg: Config) -> None:
    from matplotlib.ticker import MaxNLocator  # noqa: PLC0415 - matplotlib: heavy, optional (see pyplot())

    ax.step(s.t[s.located], s.det_count[s.located], where="post", color="tab:gray", lw=1.0,
            label="markers detected per frame")
    ax.set_ylabel("markers detected (count)")
    ax.set_ylim(bottom=-0.2)
    ax.yaxis.set_major_locator(MaxNLocator(integer=True))
    ax2 = ax.twinx()
    ax2.plot(s.t, s.fix_age, color="tab:brown", lw=1.2, label="fix age")
    loc = cfg.localization
    for name, value, ls in (("fix_slow_after_s", loc.fix_slow_after_s, ":"),
                            ("fix_stop_after_s", loc.fix_stop_after_s, "--")):
        ax2.axhline(value, color="tab:brown", lw=0.9, ls=ls, alpha=0.7, label=f"{name} = {value:g} s")
    ax2.set_ylabel("fix age (s)")
    ax2.set_ylim(bottom=0)
    h1, l1 = ax.get_legend_handles_labels()
    h2, l2 = ax2.get_legend_handles_labels()
    if h1 + h2:
        ax.legend(h1 + h2, l1 + l2, loc="upper left", bbox_to_anchor=(1.07, 1.0), fontsize=8)
    ax.set_xlabel("run time (s)")
    ax.grid(True, alpha=0.3)


def plot_timeseries(res: dict, a: Analysis, cfg: Config, out: Path, plt) -> Path:
    s = a.series
    fig, axes = plt.subplots(4, 1, figsize=(13, 12), dpi=110, sharex=True)
    _cross_track_axis(axes[0], a)
    _joint_axis(axes[1], s)
    _pan_axis(axes[2], s)
    _detections_axis(axes[3], s, cfg)
    for ax in axes[:3]:
        ax.grid(True, alpha=0.3)
        _legend(ax, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    _mark_transitions(axes, s.transitions, label_ax=axes[0], t_range=_t_range(s))
    fig.suptitle(_title(res, "time series"), y=0.995)
    fig.tight_layout()
    return _save(fig, out / "timeseries.png", plt)


# -------------------------------------------------------------------------------------------- timing
def _compute_histogram(axh, compute_ms: np.ndarray, period_ms: float) -> None:
    if compute_ms.size:
        hi = max(float(compute_ms.max()), period_ms) * 1.05
        axh.hist(compute_ms, bins=np.linspace(0, hi, 60), color="tab:blue", alpha=0.8)
        for q, ls in ((50, ":"), (99, "--")):
            v = float(np.percentile(compute_ms, q))
            axh.axvline(v, color="k", lw=1.0, ls=ls, label=f"p{q} = {v:.2f} ms")
        axh.axvline(period_ms, color="tab:red", lw=1.2, ls="--", label="deadline")
        axh.set_yscale("log")
        axh.legend(fontsize=8)
    axh.set_xlabel("compute time (ms)")
    axh.set_ylabel("ticks")
    axh.grid(True, alpha=0.3)


def plot_timing(res: dict, a: Analysis, out: Path, plt) -> Path:
    s = a.series
    fig, (ax, axh) = plt.subplots(1, 2, figsize=(13, 4.8), dpi=110, gridspec_kw={"width_ratios": [2.2, 1]})
    ok = np.isfinite(s.compute_ms)
    ax.plot(s.t[ok], s.compute_ms[ok], color="tab:blue", lw=0.7, label="compute per tick")
    ax.axhline(s.period_ms, color="tab:red", lw=1.2, ls="--", label=f"deadline (tick period {s.period_ms:g} ms)")
    if s.deadline_miss.any():
        ax.plot(s.t[s.deadline_miss], s.compute_ms[s.deadline_miss], "x", color="tab:red", ms=7,
                label=f"deadline misses ({int(s.deadline_miss.sum())})")
    ax.set_xlabel("run time (s)")
    ax.set_ylabel("compute time (ms)")
    ax.set_yscale("log")
    ax.grid(True, which="both", alpha=0.3)
    _mark_transitions([ax], s.transitions, label_ax=ax, t_range=_t_range(s))
    _legend(ax, loc="upper right", fontsize=8)
    _compute_histogram(axh, s.compute_ms[ok], s.period_ms)
    fig.suptitle(_title(res, "loop timing"))
    fig.tight_layout()
    return _save(fig, out / "timing.png", plt)


# -------------------------------------------------------------------------------------------- helpers
def _mark_transitions(axes, transitions: list[dict], label_ax=None, t_range=None) -> None:
    """A dashed line per state transition on every axis; the new state's name above label_ax, stacked
    when transitions are close together."""
    ts = [(number(tr["t_s"]), tr) for tr in transitions]
    ts = [(t, tr) for t, tr in ts if math.isfinite(t)]
    lo, hi = t_range or (min((t for t, _ in ts), default=0.0), max((t for t, _ in ts), default=1.0))
    span = max(hi - lo, 1e-9)
    level, last = 0, -math.inf
    for t, tr in ts:
        colour = STATE_COLOURS.get(tr["to"], "k")
        for ax in axes:
            ax.axvline(t, color=colour, lw=1.0, ls="--", alpha=0.8, zorder=1)
        if label_ax is None:
            continue
        level = level + 1 if (t - last) / span < 0.06 else 0
        last = t
        label_ax.annotate(f"→ {tr['to']}", xy=(t, 1.0), xycoords=("data", "axes fraction"),
                          xytext=(2, 2 + 10 * (level % 4)), textcoords="offset points", fontsize=8,
                          color=colour, ha="left", va="bottom", annotation_clip=False)


def _t_range(s: Series):
    return (float(np.nanmin(s.t)), float(np.nanmax(s.t))) if np.isfinite(s.t).any() else None


def _legend(ax, **kw) -> None:
    if ax.get_legend_handles_labels()[0]:
        ax.legend(**kw)


def _title(res: dict, what: str) -> str:
    extra = "" if res["telemetry_complete"] else "  [telemetry truncated]"
    return f"{res['run']} ({res['source']}, {res['controller']}, {res['path']}): {what}{extra}"


def _save(fig, path: Path, plt) -> Path:
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)
    return path

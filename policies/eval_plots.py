"""The evaluation's plots: each controller's head trajectory on one case (like the paper's Figures 3-5, d_p below)
and every run of the suite in one grid."""
from __future__ import annotations

import os

import numpy as np

from firmware_py.path_tracker import PathTracker
from firmware_py.paths import parse_path
from policies.eval_report import COLOURS, LABELS
from policies.suite import Case


def plot_case(trajs: dict, case: Case, path_png: str, title: str) -> None:
    """Like the paper's Figures 3-5: the desired path and every controller's head trajectory; d_p below."""
    import matplotlib  # noqa: PLC0415 - heavy, optional (sim extra): only the plot needs it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415 - only after the backend is chosen

    fig, (ax, ax2) = plt.subplots(2, 1, figsize=(6.4, 7.2), gridspec_kw={"height_ratios": [3, 1.3]})
    path = parse_path(case.path)
    tracker = PathTracker(path, case.target_distance_m)
    tracker.reset(np.array(case.start[:2]))
    s0 = tracker.s_start_m
    ref = path.sample(s0 - 0.5, s0 + case.target_distance_m + 0.5)
    ax.plot(ref[:, 0], ref[:, 1], "k--", lw=1.2, label="desired path")
    for name, by_case in trajs.items():
        traj = by_case.get(case.name)
        if traj is None:
            continue
        xy = np.asarray(traj.xy)
        ax.plot(xy[:, 0], xy[:, 1], color=COLOURS.get(name), lw=1.2, label=LABELS.get(name, name))
        ax2.plot(traj.t_s, traj.d_p_m, color=COLOURS.get(name), lw=1.0)
    ax.plot(*case.start[:2], "ko", ms=4)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8, loc="best")
    ax.grid(alpha=0.3)
    ax2.axhspan(-0.10, 0.10, color="0.9")
    ax2.set_xlabel("t (s)")
    ax2.set_ylabel("d_p (m)")
    ax2.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path_png, dpi=90)
    plt.close(fig)


FIGURES = (("fig3_line.png", "line_1", "Line"), ("fig4_sine.png", "sine_1", "Sine"),
           ("fig5_circle.png", "circle_1", "Circle"), ("exp_line.png", "paper_line", "Paper experiment: line"),
           ("exp_circle.png", "paper_circle", "Paper experiment: circle"))


def plot_all(trajs: dict, cases: list[Case], out_dir: str, only=("residual_los", "hierarchical", "end_to_end", "los")) -> None:
    by_name = {c.name: c for c in cases}
    shown = {k: v for k, v in trajs.items() if k in only} or trajs
    for png, case_name, title in FIGURES:
        if case_name in by_name:
            c = by_name[case_name]
            plot_case(shown, c, os.path.join(out_dir, png), f"{title}: {c.path}, start {c.start[:2]}")
    plot_suite(shown, cases, os.path.join(out_dir, "suite_paths.png"))


def plot_suite(trajs: dict, cases: list[Case], png: str) -> None:
    """Every run of the suite in one grid (no choosing): desired path and each controller's head trajectory."""
    import matplotlib  # noqa: PLC0415 - heavy, optional (sim extra): only the plot needs it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415 - only after the backend is chosen

    cols = 5
    rows = (len(cases) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(3.0 * cols, 2.8 * rows), squeeze=False)
    for ax, case in zip(axes.flat, cases, strict=False):
        path = parse_path(case.path)
        tracker = PathTracker(path, case.target_distance_m)
        tracker.reset(np.array(case.start[:2]))
        ref = path.sample(tracker.s_start_m - 0.5, tracker.s_start_m + case.target_distance_m + 0.5)
        ax.plot(ref[:, 0], ref[:, 1], "k--", lw=0.8)
        for name, by_case in trajs.items():
            if case.name in by_case:
                xy = np.asarray(by_case[case.name].xy)
                ax.plot(xy[:, 0], xy[:, 1], color=COLOURS.get(name), lw=0.8, label=LABELS.get(name, name))
        ax.plot(*case.start[:2], "ko", ms=3)
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title(f"{case.name}: {case.path}", fontsize=6)
        ax.tick_params(labelsize=6)
    for ax in list(axes.flat)[len(cases):]:
        ax.axis("off")
    axes.flat[0].legend(fontsize=6, loc="best")
    fig.tight_layout()
    fig.savefig(png, dpi=70)
    plt.close(fig)

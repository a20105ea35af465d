"""The evaluation's figures and tables: one summary row per controller (over the suite, per path kind, per group),
paired comparisons, the Markdown tables and the files written (eval_runs.csv, eval_summary.csv/.json,
eval_tables.md); the controllers' display names and colours that every report and plot uses."""
from __future__ import annotations

import csv
import math
import os

import numpy as np

from firmware_py import strict_json
from policies.common import mean_present, median_present

LABELS = {"hierarchical": "hierarchical PPO", "end_to_end": "end-to-end PPO",
          "hierarchical_no_head_penalty": "hierarchical, no p_h", "los": "LOS",
          "end_to_end_sampled": "end-to-end, sampled (training policy)", "los_textbook": "LOS, textbook (Δ 1 m)",
          "hierarchical_randomized": "hierarchical, randomised training", "residual_los": "residual on LOS",
          "residual_los+selected": "residual on LOS, checkpoint chosen on the suite",
          "residual_los+shipped_reward": "residual on LOS, shipped reward (c_p_fine 1)"}
COLOURS = {"hierarchical": "tab:red", "end_to_end": "tab:blue", "hierarchical_no_head_penalty": "tab:orange",
           "los": "tab:green", "end_to_end_sampled": "tab:pink", "los_textbook": "tab:olive",
           "hierarchical_randomized": "tab:brown", "residual_los": "tab:purple", "residual_los+selected": "black",
           "residual_los+shipped_reward": "tab:cyan"}


def _subset_figures(runs: list[dict], tag: str) -> dict:
    """The figures of one path kind or group of a controller's runs, each key suffixed with its tag."""
    conv = [r["convergence_time_s"] for r in runs if r["converged"]]
    return {f"converged_frac_{tag}": float(np.mean([r["converged"] for r in runs])) if runs else None,
            f"success_frac_{tag}": float(np.mean([r["success"] for r in runs])) if runs else None,
            f"cross_track_mean_{tag}_m": mean_present(r["cross_track_mean_m"] for r in runs),
            f"convergence_time_median_{tag}_s": median_present(conv),
            f"time_to_target_median_{tag}_s": median_present(r["time_to_target_s"] for r in runs),
            f"board_visible_frac_min_{tag}": min((r["board_visible_frac"] for r in runs if "board_visible_frac" in r),
                                                 default=None)}


def summarise(rows: list[dict]) -> list[dict]:
    """One row per controller: over the whole suite, per path kind and per group (regular, hard, paper,
    issue). Cross-track figures are after convergence; a run that never converged contributes its whole run."""
    out = []
    for name in dict.fromkeys(r["controller"] for r in rows):
        mine = [r for r in rows if r["controller"] == name]
        conv = [r["convergence_time_s"] for r in mine if r["converged"]]
        row = {
            "controller": name, "runs": len(mine),
            "converged_frac": len(conv) / len(mine),
            "cross_track_mean_m": mean_present(r["cross_track_mean_m"] for r in mine),
            "cross_track_mean_converged_runs_m": mean_present(r["cross_track_mean_m"] for r in mine if r["converged"]),
            "cross_track_p95_m": mean_present(r["cross_track_p95_m"] for r in mine),
            "convergence_time_mean_s": mean_present(conv),
            "convergence_time_median_s": median_present(conv),
            "head_swing_p95_rad": mean_present(r["head_swing_p95_rad"] for r in mine),
            "success_frac": float(np.mean([r["success"] for r in mine])),
            "time_to_target_median_s": median_present(r["time_to_target_s"] for r in mine),
            "board_visible_frac": mean_present(r.get("board_visible_frac") for r in mine),
            "board_visible_frac_min": min((r["board_visible_frac"] for r in mine if "board_visible_frac" in r),
                                          default=None),
            "boards_lost_runs": sum(bool(r.get("boards_lost")) for r in mine),
            "progress_mean_m": mean_present(r["progress_m"] for r in mine),
            "speed_mean_m_s": mean_present(r["speed_along_path_m_s"] for r in mine),
            "episode_return_mean": mean_present(r["episode_return"] for r in mine),
            "p_h_frac": mean_present(r["p_h_frac"] for r in mine),
        }
        for k in ("line", "sine", "circle"):
            row.update(_subset_figures([r for r in mine if r["kind"] == k], k))
        for g in ("regular", "hard", "paper", "issue"):
            row.update(_subset_figures([r for r in mine if r.get("group") == g], g))
        out.append(row)
    return out


def paired_convergence(rows: list[dict], a: str, b: str) -> dict:
    """Mean convergence time and cross-track error after it of a and b over the runs where both converge."""
    by = {(r["controller"], r["case"]): r for r in rows}
    cases = [r["case"] for r in rows if r["controller"] == a]
    both = [c for c in cases if by.get((a, c), {}).get("converged") and by.get((b, c), {}).get("converged")]
    if not both:
        return {"runs": 0}
    out = {"runs": len(both)}
    for name in (a, b):
        out[f"{name}_s"] = float(np.mean([by[(name, c)]["convergence_time_s"] for c in both]))
        out[f"{name}_cross_track_mean_m"] = float(np.mean([by[(name, c)]["cross_track_mean_m"] for c in both]))
    return out


def fmt(v, digits=3):
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


def markdown_tables(rows: list[dict], summary: list[dict]) -> str:
    lines = ["## Summary (mean over the suite; cross-track after convergence)", "",
             ("| controller | runs | converged | hard starts converged | cross-track mean (m) | line | sine | circle | "
              "p95 (m) | convergence time median (s) | head swing p95 (rad) | reached target | "
              "speed along path (m/s) |"),
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for s in summary:
        lines.append(f"| {LABELS.get(s['controller'], s['controller'])} | {s['runs']} | {s['converged_frac']:.0%} | "
                     f"{fmt(s['converged_frac_hard'], 2)} | "
                     f"{fmt(s['cross_track_mean_m'])} | {fmt(s['cross_track_mean_line_m'])} | "
                     f"{fmt(s['cross_track_mean_sine_m'])} | {fmt(s['cross_track_mean_circle_m'])} | "
                     f"{fmt(s['cross_track_p95_m'])} | {fmt(s['convergence_time_median_s'], 1)} | "
                     f"{fmt(s['head_swing_p95_rad'])} | {s['success_frac']:.0%} | "
                     f"{fmt(s['speed_mean_m_s'], 3)} |")
    for name in dict.fromkeys(r["controller"] for r in rows):
        lines += ["", f"## {LABELS.get(name, name)}", "",
                  ("| run | path | start | converged | convergence time (s) | cross-track mean (m) | p95 (m) | "
                  "max (m) | head swing p95 (rad) | progress (m) | reached target (s) |"),
                  "|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in rows:
            if r["controller"] == name:
                lines.append(f"| {r['case']} | `{r['path']}` | {r['start']} | {fmt(r['converged'])} | "
                             f"{fmt(r['convergence_time_s'], 1)} | {fmt(r['cross_track_mean_m'])} | "
                             f"{fmt(r['cross_track_p95_m'])} | {fmt(r['cross_track_max_m'])} | "
                             f"{fmt(r['head_swing_p95_rad'])} | {fmt(r['progress_m'], 2)} | "
                             f"{fmt(r['time_to_target_s'], 1)} |")
    return "\n".join(lines) + "\n"


def write_outputs(rows, summary, out_dir: str, extra: dict | None = None) -> None:
    os.makedirs(out_dir, exist_ok=True)
    for name, data in (("eval_runs.csv", rows), ("eval_summary.csv", summary)):
        with open(os.path.join(out_dir, name), "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(data[0]))
            w.writeheader()
            w.writerows(data)
    with open(os.path.join(out_dir, "eval_summary.json"), "w") as f:
        strict_json.dump({"summary": summary, **(extra or {})}, f, indent=2)
    with open(os.path.join(out_dir, "eval_tables.md"), "w") as f:
        f.write("# Evaluation on the fixed suite\n\n" + markdown_tables(rows, summary))

"""The robot's computer made K× slower: the unchanged daemon in the lock-step harness at the camera's 30 fps, on a
subset of the evaluation suite, at each compute scale (`--compute-scale K`, firmware_py/compute_scale.py).

    python -m policies.compute_study                      # K = 1, 3, 5, 8 on the short suite → policies/reports/compute_scale/
    python -m policies.compute_study --scales 1,5 --suite tiny --out /tmp/cs
    python -m policies.compute_study --suite tiny --cases paper_circle,sine_1   # docs/performance.md's

Each run: the suite's case (policies.evaluate: path, start, the 7 m target) through sim_harness.harness.Harness
with sim_harness/configs/harness_30fps.yaml, the shipped policy (the config's controller.policy_file). The tick's stages are really stretched K×
(busy-waited), so its compute and deadline misses are measured on this machine; the localisation worker's
results arrive K × its modelled cost after their frame (sim_harness/compute_costs.py), so the tracking is the
same on any machine. Lock-step does not let a late tick delay the physics: a deadline miss is counted, not
felt; the real-time soak (`make soak SOAK_SCALE=K`) is where it would be.

Writes --out: runs.csv (one row per case and K), summary.json (per K, and the verdicts of issue 24's targets
at K = 5 against K = 1), compute_scale.png (tracking, tick p99 against the deadline, misses, pose age by K).
"""
from __future__ import annotations

import csv
import math
import os
import sys
import tempfile
from argparse import ArgumentTypeError

import numpy as np

from firmware_py import strict_json
from firmware_py.config import load_config, with_changes
from firmware_py.daemon.timing import BIN_MS, TickTimes
from policies.cli_checks import InputError, OneLineParser, exits_on_input_error, output_dir
from policies.common import POLICIES_DIR, REPORTS_DIR
from policies.suite import EPISODE_MAX_S, Case, suite_of
from sim_harness.harness import Harness, with_overrides
from sim_harness.soak import scale_arg

CONFIG = os.path.join(os.path.dirname(POLICIES_DIR), "sim_harness", "configs", "harness_30fps.yaml")
OUT = os.path.join(REPORTS_DIR, "compute_scale")
SCALES = (1.0, 3.0, 5.0, 8.0)
OVERRUN_FAULT_AFTER_S = 60.0  # recovery.overrun_fault_after_s at its longest (robot.yaml: 1 s)
KEYS = ("converged", "convergence_time_s", "cross_track_mean_m", "cross_track_p95_m", "reached_target",
        "time_to_target_s", "marker_visible_frac", "localization_error_mean_m", "tick_p99_ms", "deadline_misses",
        "pose_age_p50_ms", "pose_age_p99_ms", "final_state")


def run_case(case: Case, scale: float, policy: str | None) -> dict:
    """One case at one compute scale: the harness summary's figures, the daemon's own beside them."""
    cfg = with_overrides(load_config(CONFIG), controller="policy", policy=policy, path=case.path,
                         start=list(case.start), duration=EPISODE_MAX_S, target_distance=case.target_distance_m,
                         compute_scale=scale)
    # this machine's load makes ticks late in wall time that a robot's own core would not (lock-step does not
    # feel them otherwise): the overrun fault waits its longest, and the misses are counted on both clocks
    cfg = with_changes(cfg, {"recovery.overrun_fault_after_s": OVERRUN_FAULT_AFTER_S}, "the compute study")
    with tempfile.TemporaryDirectory() as tmp:
        run = Harness(cfg, CONFIG, tmp, record=False).run()
    s, daemon = run.summary, run.summary["daemon"]
    cpu = run.daemon.stats.compute_cpu
    return {"case": case.name, "group": case.group, "compute_scale": scale, **{k: s.get(k) for k in KEYS},
            "deadline_misses_cpu": misses_over(cpu, 1e3 / cfg.rates.tick_hz), "ticks": daemon["ticks"],
            "tick_p50_ms": daemon["tick_p50_ms"], "tick_max_ms": daemon["tick_max_ms"],
            "tick_cpu_p50_ms": daemon["tick_cpu_p50_ms"], "tick_cpu_p99_ms": daemon["tick_cpu_p99_ms"],
            "pose_age_max_ms": daemon["pose_age_max_ms"],
            "localisation_p50_ms": daemon["localisation"]["compute_p50_ms"],
            "frames_dropped_stale": daemon["localisation"]["frames_dropped_stale"]}


def misses_over(times: TickTimes, period_ms: float) -> int:
    """Ticks whose time (a TickTimes histogram of 10 µs bins) was over period_ms."""
    return int(times.counts[math.ceil(period_ms / BIN_MS):].sum())


def per_scale(rows: list[dict]) -> dict[float, dict]:
    """Per K: every run converged, the mean of the runs' cross-track means, the worst tick p99, all misses."""
    out = {}
    for k in sorted({r["compute_scale"] for r in rows}):
        rs = [r for r in rows if r["compute_scale"] == k]
        out[k] = {"runs": len(rs), "converged_all": all(r["converged"] for r in rs),
                  "cross_track_mean_m": float(np.mean([r["cross_track_mean_m"] for r in rs])),
                  "cross_track_p95_m_max": float(max(r["cross_track_p95_m"] for r in rs)),
                  "tick_p99_ms_max": float(max(r["tick_p99_ms"] for r in rs)),
                  "tick_max_ms": float(max(r["tick_max_ms"] for r in rs)),
                  "deadline_misses": int(sum(r["deadline_misses"] for r in rs)),
                  "deadline_misses_cpu": int(sum(r["deadline_misses_cpu"] for r in rs)),
                  "ticks": int(sum(r["ticks"] for r in rs)),
                  "tick_cpu_p99_ms_max": float(max(r["tick_cpu_p99_ms"] for r in rs)),
                  "pose_age_p50_ms": float(np.median([r["pose_age_p50_ms"] for r in rs])),
                  "pose_age_p99_ms_max": float(max(r["pose_age_p99_ms"] for r in rs)),
                  "frames_dropped_stale": int(sum(r["frames_dropped_stale"] for r in rs)),
                  "reached_all": all(r["reached_target"] for r in rs)}
    return out


def verdicts(summary: dict[float, dict], k: float = 5.0, base: float = 1.0) -> dict:
    """Issue 24's targets at K = 5: no deadline miss, tick p99 ≤ 10 ms, cross-track within 10 % (+5 mm) of K = 1,
    every run converged (None where a scale was not run)."""
    if k not in summary or base not in summary:
        return {}
    at, ref = summary[k], summary[base]
    allowed = 1.1 * ref["cross_track_mean_m"] + 0.005
    return {"no_deadline_miss": at["deadline_misses"] == 0, "tick_p99_le_10ms": at["tick_p99_ms_max"] <= 10.0,
            "no_deadline_miss_cpu": at["deadline_misses_cpu"] == 0, "tick_cpu_p99_le_10ms": at["tick_cpu_p99_ms_max"] <= 10.0,
            "cross_track_within_10pct_5mm": at["cross_track_mean_m"] <= allowed, "converged_every_run": at["converged_all"],
            "cross_track_allowed_m": allowed}


def plot(rows: list[dict], summary: dict[float, dict], png: str, period_ms: float = 20.0) -> None:
    import matplotlib  # noqa: PLC0415 - only the plot needs it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    ks = sorted(summary)
    cases = sorted({r["case"] for r in rows})
    fig, axes = plt.subplots(1, 4, figsize=(17, 4))
    panels = [("cross_track_mean_m", 100.0, "cross-track mean after convergence (cm)"),
              ("tick_cpu_p99_ms", 1.0, "tick CPU time p99 (ms)"),
              ("deadline_misses_cpu", 1.0, "ticks over 20 ms of CPU per run"),
              ("pose_age_p99_ms", 1.0, "pose age at use, p99 (ms)")]
    for ax, (key, scale, title) in zip(axes, panels):
        for case in cases:
            pts = sorted((r["compute_scale"], r[key]) for r in rows if r["case"] == case)
            ax.plot([p[0] for p in pts], [p[1] * scale for p in pts], "o-", color="0.75", lw=1, ms=3)
        med = [np.median([r[key] for r in rows if r["compute_scale"] == k]) * scale for k in ks]
        ax.plot(ks, med, "o-", color="tab:red", lw=2, label="median of the runs")
        ax.set_xlabel("compute scale K")
        ax.set_title(title, fontsize=10)
        ax.set_xticks(ks)
    wall = [np.median([r["tick_p99_ms"] for r in rows if r["compute_scale"] == k]) for k in ks]
    axes[1].plot(ks, wall, "s--", color="tab:blue", lw=1, label="wall-time p99 on this (loaded) machine")
    axes[1].axhline(period_ms, color="k", ls="--", lw=1, label=f"deadline {period_ms:.0f} ms")
    axes[1].legend(fontsize=8)
    axes[0].legend(fontsize=8)
    fig.suptitle(f"The daemon on a K× slower computer: lock-step harness, 30 fps, {', '.join(cases)}")
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    plt.close(fig)


def write_rows(rows: list[dict], out_dir: str) -> None:
    """runs.csv, rewritten after every run (a study stopped part way keeps the runs it made)."""
    with open(os.path.join(out_dir, "runs.csv"), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def write_outputs(rows: list[dict], out_dir: str) -> dict:
    write_rows(rows, out_dir)
    summary = per_scale(rows)
    result = {"per_scale": {f"{k:g}": v for k, v in summary.items()}, "k5_vs_k1": verdicts(summary)}
    with open(os.path.join(out_dir, "summary.json"), "w") as fh:
        strict_json.dump(result, fh, indent=2)
    plot(rows, summary, os.path.join(out_dir, "compute_scale.png"))
    return result


def chosen_cases(cases: list[Case], names: str) -> list[Case]:
    """The suite's cases named in `names` (comma-separated, run in that order; all when empty)."""
    wanted = [n for n in names.split(",") if n]
    by_name = {c.name: c for c in cases}
    unknown = sorted(set(wanted) - set(by_name))
    if unknown:
        raise InputError(f"--cases: {', '.join(unknown)} not in the suite (its cases: {', '.join(by_name)})")
    return [by_name[n] for n in wanted] if wanted else cases


@exits_on_input_error
def main(argv=None) -> dict:
    p = OneLineParser(prog="python -m policies.compute_study", description=__doc__.split("\n")[0])
    p.add_argument("--scales", default=",".join(f"{k:g}" for k in SCALES), help="compute scales, e.g. 1,3,5,8")
    p.add_argument("--suite", choices=["tiny", "short", "full"], default="short", help="evaluation suite subset")
    p.add_argument("--policy", default=None, help="ONNX policy (default: the shipped one the config names)")
    p.add_argument("--cases", default="", help="only these cases of the suite, e.g. sine_1,paper_circle")
    p.add_argument("--out", default=OUT, help="output folder")
    args = p.parse_args(argv)
    try:
        scales = [scale_arg(v) for v in args.scales.split(",")]
    except ArgumentTypeError as exc:
        raise InputError(f"--scales: {exc}") from None
    out_dir = output_dir(args.out, "--out")
    cases = chosen_cases(suite_of(args.suite, load_config(CONFIG)), args.cases)
    os.makedirs(out_dir, exist_ok=True)
    rows = []
    for i, (case, k) in enumerate((c, k) for c in cases for k in scales):  # case by case: each whole in K
        print(f"[{i + 1}/{len(scales) * len(cases)}] K = {k:g}, {case.name}", file=sys.stderr, flush=True)
        rows.append(run_case(case, k, args.policy))
        write_rows(rows, out_dir)
    result = write_outputs(rows, out_dir)
    print(strict_json.dumps(result, indent=2))
    return result


if __name__ == "__main__":
    outcome = main()
    raise SystemExit(outcome if isinstance(outcome, int) else 0)  # bad input: 2 (exits_on_input_error)

"""Choose the policy to ship from a sweep: every seed's policy on the evaluation suite, the best one copied.

    python -m policies.ship --sweep policies/runs/sweep/shipped [--randomised policies/runs/sweep/randomised]

For each method in the sweep, each seed's exported policy (run_dir/policy.onnx) runs the full suite
(policies.evaluate; `--policy-file selected.onnx`: the checkpoint policies.select chose). The shipped one is the seed that converges on the most runs, then reaches the most
targets, then tracks closest after convergence (cross-track mean). It is copied with its card to
policies/<method>.onnx (the randomised sweep's hierarchical policy to policies/hierarchical_randomized.onnx).
Every seed's suite figures, with their mean and spread over seeds, go to policies/reports/seeds.json and
seeds.md: the learned result as a distribution, not as its best draw.
"""
from __future__ import annotations

import json
import os
import shutil
import sys

import numpy as np

from firmware_py import strict_json
from policies.cli_checks import InputError, OneLineParser, existing_dir, exits_on_input_error, output_dir
from policies.common import POLICIES_DIR, REPORTS_DIR, load_harness_config
from policies.curves import find_runs
from policies.eval_report import summarise
from policies.evaluate import evaluate
from policies.suite import suite_of

SPREAD_KEYS = ("converged_frac", "converged_frac_hard", "success_frac", "cross_track_mean_line_m",
               "cross_track_mean_sine_m", "cross_track_mean_circle_m", "cross_track_mean_m",
               "convergence_time_median_s", "speed_mean_m_s", "head_swing_p95_rad")


def rank_key(s: dict) -> tuple:
    """Higher is better: converged on more runs, more targets reached, then closer tracking."""
    return (round(s["converged_frac"], 6), round(s["success_frac"], 6), -(s["cross_track_mean_m"] or 1e9))


def targets_rank_key(s: dict) -> tuple:
    """--by-targets: higher is better: more of issue 28's five suite targets met against the tuned LOS, then
    closer tracking (a seed fast enough and as close as LOS beats one closer still but slower)."""
    return (sum(t["met"] for t in s["targets"]), -(s["cross_track_mean_m"] or 1e9))


def add_targets(per_seed: list[dict], cases, cfg, seed_rows: list[dict]) -> None:
    """Each seed's five suite targets against the tuned LOS (policies.select's yardstick), in its figures."""
    from policies.pareto import method_targets  # noqa: PLC0415 - only --by-targets needs it
    from policies.select import TUNED_LOS  # noqa: PLC0415

    los_rows, _ = evaluate({"los": TUNED_LOS}, cases, cfg)
    los = summarise(los_rows)[0]
    tagged = [{"suite": "full", **r} for r in seed_rows + los_rows]
    for s in per_seed:
        s["targets"] = method_targets(s["controller"], "full", tagged, [s], los, "los")


def spread(per_seed: list[dict]) -> dict:
    out = {}
    for k in SPREAD_KEYS:
        v = np.array([s[k] for s in per_seed if s.get(k) is not None], dtype=float)
        if v.size:
            out[k] = {"mean": float(v.mean()), "std": float(v.std(ddof=1)) if v.size > 1 else 0.0,
                      "min": float(v.min()), "max": float(v.max())}
    return out


def evaluate_seeds(runs: list[dict], cases, cfg, policy_file: str = "policy.onnx") -> tuple[list[dict], list[dict]]:
    controllers = {f"{r['label']}#s{r['seed']}": os.path.join(r["dir"], policy_file) for r in runs}
    missing = [p for p in controllers.values() if not os.path.exists(p)]
    if missing:
        raise InputError(f"{missing[0]}: no exported policy (policies.train exports one at the end of a run)")
    rows, _ = evaluate(controllers, cases, cfg)
    by_name = {s["controller"]: s for s in summarise(rows)}
    return [{"seed": r["seed"], "run_dir": r["dir"], **by_name[f"{r['label']}#s{r['seed']}"]} for r in runs], rows


def ship(method: str, best: dict, out_name: str, policy_file: str = "policy.onnx") -> str:
    src = os.path.join(best["run_dir"], policy_file)
    dst = os.path.join(POLICIES_DIR, f"{out_name}.onnx")
    shutil.copyfile(src, dst)
    shutil.copyfile(os.path.splitext(src)[0] + ".json", os.path.splitext(dst)[0] + ".json")
    return dst


def markdown(report: dict) -> str:
    lines = ["# Every seed on the suite (policies.ship)", "",
             ("| method | seed | converged | hard starts | reached | cross-track line / sine / circle (m) | "
              "convergence median (s) | speed (m/s) | shipped |"), "|---|---|---|---|---|---|---|---|---|"]
    for method, entry in report.items():
        for s in entry["seeds"]:
            lines.append(f"| {method} | {s['seed']} | {s['converged_frac']:.0%} | {s['converged_frac_hard']:.0%} | "
                         f"{s['success_frac']:.0%} | {_f(s['cross_track_mean_line_m'])} / "
                         f"{_f(s['cross_track_mean_sine_m'])} / {_f(s['cross_track_mean_circle_m'])} | "
                         f"{_f(s['convergence_time_median_s'], 1)} | {_f(s['speed_mean_m_s'])} | "
                         f"{'yes' if s['seed'] == entry['shipped_seed'] else ''} |")
        sp = entry["spread"]
        lines.append(f"| {method} | mean ± sd | {_pm(sp, 'converged_frac', pct=True)} | "
                     f"{_pm(sp, 'converged_frac_hard', pct=True)} | {_pm(sp, 'success_frac', pct=True)} | "
                     f"{_pm(sp, 'cross_track_mean_line_m')} / {_pm(sp, 'cross_track_mean_sine_m')} / "
                     f"{_pm(sp, 'cross_track_mean_circle_m')} | {_pm(sp, 'convergence_time_median_s', 1)} | "
                     f"{_pm(sp, 'speed_mean_m_s')} | |")
    return "\n".join(lines) + "\n"


def _f(v, digits=3):
    return "–" if v is None else f"{v:.{digits}f}"


def _pm(sp: dict, key: str, digits: int = 3, pct: bool = False) -> str:
    if key not in sp:
        return "–"
    m, s = sp[key]["mean"], sp[key]["std"]
    return f"{m:.0%} ± {s:.0%}" if pct else f"{m:.{digits}f} ± {s:.{digits}f}"


def main(argv=None) -> dict:
    p = OneLineParser(prog="python -m policies.ship", description=__doc__.split("\n")[0])
    p.add_argument("--sweep", default=None, type=existing_dir, help="a policies.sweep directory (or a directory of run dirs)")
    p.add_argument("--randomised", default=None, type=existing_dir, help="the sweep of the randomised hierarchical policy")
    p.add_argument("--suite", choices=["full", "short"], default="full")
    p.add_argument("--no-copy", action="store_true", help="only evaluate and report, ship nothing")
    p.add_argument("--policy-file", default="policy.onnx",
                   help="each run's policy to weigh: policy.onnx (the end of training) or selected.onnx (policies.select)")
    p.add_argument("--by-targets", action="store_true",
                   help="rank the seeds by issue 28's five suite targets against the tuned LOS, then cross-track "
                        "(the residual's rule) instead of converged, reached, cross-track")
    p.add_argument("--out", default=REPORTS_DIR)
    args = p.parse_args(argv)
    output_dir(args.out, "--out")
    cfg = load_harness_config()
    cases = suite_of(args.suite, cfg)
    if not args.sweep and not args.randomised:
        raise InputError("give --sweep DIR and/or --randomised DIR")
    groups = [(r, r["method"]) for r in find_runs(args.sweep)] if args.sweep else []
    if args.randomised:
        groups += [(r, "hierarchical_randomized") for r in find_runs(args.randomised) if r["method"] == "hierarchical"]
    if not groups:
        raise InputError(f"--sweep {args.sweep} / --randomised {args.randomised}: no run directories found")
    report = {}
    for out_name in dict.fromkeys(name for _, name in groups):
        runs = [r for r, name in groups if name == out_name]
        per_seed, rows = evaluate_seeds(runs, cases, cfg, args.policy_file)
        if args.by_targets:
            add_targets(per_seed, cases, cfg, rows)
        best = max(per_seed, key=targets_rank_key if args.by_targets else rank_key)
        report[out_name] = {"seeds": per_seed, "spread": spread(per_seed), "shipped_seed": best["seed"]}
        if not args.no_copy:
            print(f"{out_name}: seed {best['seed']} shipped as "
                  f"{ship(runs[0]['method'], best, out_name, args.policy_file)}")
    os.makedirs(args.out, exist_ok=True)
    path = os.path.join(args.out, "seeds.json")
    merged = {}
    if os.path.exists(path):  # other methods shipped from other sweeps stay in the report
        with open(path) as f:
            merged = json.load(f)
    merged.update(report)
    with open(path, "w") as f:
        strict_json.dump(merged, f, indent=2)
    with open(os.path.join(args.out, "seeds.md"), "w") as f:
        f.write(markdown(merged))
    print(markdown(report))
    return report


if __name__ == "__main__":
    sys.exit(exits_on_input_error(lambda: main() and 0)())

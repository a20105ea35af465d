"""Choose each seed's checkpoint on the suite (early stopping on the selection suite; the held-out set judges it).

    python -m policies.select --runs policies/runs/sweep28/residual --method residual_los

For every run of METHOD under --runs, every checkpoint (checkpoints/step_<N>.zip, the final one included) is
exported and run on the evaluation suite (`full`, the one everything is selected on), and compared with the
baseline (default: the tuned LOS of docs/baselines.md, Δ 0.2 m / k_p 0.3) by issue 28's five suite targets
(policies.pareto.method_targets). The chosen checkpoint is the latest that meets all five; without one, the one
that meets the most, then tracks closest. It is written beside the run's own policy as `selected.onnx` (+ its
card, which records the step), and every checkpoint's figures go to `selection.json` in the run directory.
`policies.pareto --learned METHOD+selected=DIR@selected.onnx` then evaluates the chosen ones on both suites.

Why: the residual's training is not monotone in what the targets ask (measured on seed 1: all five met at 400 k
steps; at 300 k and 700 k one run of the suite failed; at 1 M it was 16 % faster than LOS but 1.2 × its
cross-track on lines). Choosing on the suite is choosing, so the held-out set is reported apart.
"""
from __future__ import annotations

import glob
import json
import os
import pickle
import re
import shutil
import sys

from firmware_py import strict_json
from policies.cli_checks import InputError, OneLineParser, exits_on_input_error
from policies.common import METHODS, load_harness_config
from policies.curves import find_runs
from policies.eval_report import summarise
from policies.evaluate import evaluate
from policies.pareto import method_targets
from policies.suite import suite_of

TUNED_LOS = "los:0.2,0.3"  # docs/baselines.md, round 3


def checkpoint_steps(run_dir: str) -> list[tuple[int, str]]:
    """(step, stem) of every checkpoint with its statistics, oldest first."""
    found = []
    for path in glob.glob(os.path.join(run_dir, "checkpoints", "step_*.zip")):
        m = re.fullmatch(r"step_(\d+)\.zip", os.path.basename(path))
        if m and os.path.exists(path[:-4] + "_vecnormalize.pkl"):
            found.append((int(m.group(1)), path[:-4]))
    return sorted(found)


def export_checkpoint(run_dir: str, stem: str, out: str) -> None:
    from stable_baselines3 import PPO  # noqa: PLC0415 - heavy (train extra)

    from policies.export import export_model, run_config  # noqa: PLC0415

    with open(os.path.join(run_dir, "run.json")) as f:
        run = json.load(f)
    model = PPO.load(stem + ".zip", device="cpu")
    with open(stem + "_vecnormalize.pkl", "rb") as f:
        vecnormalize = pickle.load(f)
    cfg = run_config(run, int(model.observation_space.shape[0]))
    training = {"seed": run["seed"], "commit": run.get("commit"), "checkpoint_step": int(model.num_timesteps),
                "config_overrides": run.get("config_overrides", []), "hyperparameters": run.get("hyperparameters")}
    export_model(model, vecnormalize, run["method"], out, cfg, training, run.get("residual_authority_rad"))


def rank(targets: list[dict], summary: dict, step: int) -> tuple:
    """Higher is better: all five met (then the latest), else the most met, then the closest tracking."""
    met = sum(t["met"] for t in targets)
    return (met == len(targets), step if met == len(targets) else 0, met, -(summary["cross_track_mean_m"] or 1e9))


def _earlier(run_dir: str, baseline: dict) -> dict[int, dict]:
    """The checkpoints' figures of an earlier selection.json, if it was against the same baseline."""
    path = os.path.join(run_dir, "selection.json")
    if not os.path.exists(path):
        return {}
    with open(path) as f:
        old = json.load(f)
    same = old.get("baseline", {}).get("cross_track_mean_m") == baseline["cross_track_mean_m"]
    return {f["step"]: f for f in old.get("checkpoints", [])} if same else {}


def select_run(run: dict, cases, cfg, baseline: dict, rows_baseline: list[dict], newest_first: bool = False) -> dict:
    """Every checkpoint of one run on the suite (newest_first: from the newest back, up to the first that meets
    all five, which is the same choice); the chosen one copied to selected.onnx."""
    work = os.path.join(run["dir"], "checkpoints")
    figures, earlier = [], _earlier(run["dir"], baseline)
    steps = checkpoint_steps(run["dir"])
    for step, stem in reversed(steps) if newest_first else steps:
        if step in earlier:  # evaluated by an earlier selection against the same baseline
            figures.append(earlier[step])
            continue
        onnx = f"{stem}.onnx"
        if not os.path.exists(onnx):
            export_checkpoint(run["dir"], stem, onnx)
        name = f"{run['method']}#s{run['seed']}@{step}"
        rows, _ = evaluate({name: onnx}, cases, cfg)
        summary = summarise(rows)[0]
        tagged = [{"suite": "full", **r} for r in rows + rows_baseline]
        targets = method_targets(run["method"], "full", tagged, [{"seed": run["seed"], **summary}], baseline, "los")
        figures.append({"step": step, "onnx": onnx, "summary": summary, "targets": targets,
                        "met": sum(t["met"] for t in targets)})
        print(f"{name}: {figures[-1]['met']}/5 targets met", file=sys.stderr, flush=True)
        if newest_first and figures[-1]["met"] == len(targets):
            break
    if not figures:
        raise InputError(f"{work}: no checkpoints (step_<N>.zip with its _vecnormalize.pkl)")
    best = max(figures, key=lambda f: rank(f["targets"], f["summary"], f["step"]))
    shutil.copyfile(best["onnx"], os.path.join(run["dir"], "selected.onnx"))
    shutil.copyfile(os.path.splitext(best["onnx"])[0] + ".json", os.path.join(run["dir"], "selected.json"))
    report = {"run_dir": run["dir"], "seed": run["seed"], "selected_step": best["step"],
              "checkpoints": sorted(figures, key=lambda f: f["step"]), "baseline": baseline}
    with open(os.path.join(run["dir"], "selection.json"), "w") as f:
        strict_json.dump(report, f, indent=2)
    return report


def main(argv=None) -> list[dict]:
    p = OneLineParser(prog="python -m policies.select", description=__doc__.split("\n")[0])
    p.add_argument("--runs", required=True, help="a sweep or a folder of run directories")
    p.add_argument("--method", required=True, choices=sorted(METHODS))
    p.add_argument("--baseline", default=TUNED_LOS, help="the yardstick (los:LOOKAHEAD_M,KP; default the tuned LOS)")
    p.add_argument("--suite", default="full", choices=("full", "short", "tiny"),
                   help="the suite to choose on (full; short and tiny for tests)")
    p.add_argument("--newest-first", action="store_true",
                   help="from the newest checkpoint back, stopping at the first that meets all five targets (the "
                        "same choice; the older ones are not evaluated)")
    args = p.parse_args(argv)
    if not os.path.isdir(args.runs):
        raise InputError(f"--runs {args.runs!r}: expected a sweep or a folder of run directories")
    runs = [r for r in find_runs(args.runs) if r["method"] == args.method]
    if not runs:
        raise InputError(f"--runs {args.runs}: no run of method {args.method}")
    cfg = load_harness_config()
    cases = suite_of(args.suite, cfg)
    rows_baseline, _ = evaluate({"los": args.baseline}, cases, cfg)
    baseline = summarise(rows_baseline)[0]
    reports = [select_run(r, cases, cfg, baseline, rows_baseline, args.newest_first) for r in runs]
    for r in reports:
        chosen = next(f for f in r["checkpoints"] if f["step"] == r["selected_step"])
        print(f"seed {r['seed']}: step {r['selected_step']} ({chosen['met']}/5 suite targets met); every "
              f"checkpoint: " + ", ".join(f"{f['step'] // 1000}k {f['met']}/5" for f in r["checkpoints"]))
    return reports


if __name__ == "__main__":
    sys.exit(exits_on_input_error(lambda: main() and 0)())

"""Sweeps on Ray Tune: one training trial per (method, seed, setting), local or on a cluster.

    python -m policies.sweep --methods hierarchical,end_to_end --seeds 1,2,3 --timesteps 1000000 --out runs/sweep
    python -m policies.sweep --methods hierarchical --seeds 1,2,3 --timesteps 1000000 --out runs/obs \\
        --set observation.layout=paper|heading_preview --set sim.start=around_path

Each `--set SECTION.KEY=VALUE` is a config override for every trial (policies.train --set); `V1|V2|…` makes
it a grid axis, and the settings are the product of the axes. Every trial is a policies.train run with its
own run directory DIR/runs/<method>_s<seed>[_<setting>] (run.json, episodes.csv, checkpoints, policy.onnx, tb/:
its TensorBoard curves, with the trial's final return and steps to 90 % as sweep/*),
so policies.curves, policies.evaluate and policies.report take it as they take a single run. A trial that
finds its run already complete is not trained again; an interrupted one resumes from its last checkpoint.

Ray: `ray.init()` runs a local cluster with one trial per core (each trial steps its batched env on one
rollout thread); with RAY_ADDRESS set (e.g. `ray start --head` on one machine, `ray start --address=HEAD:6379`
on the others) the same command spreads the trials over the cluster (docs/training.md).

Writes DIR/results.csv: one row per trial (method, seed, setting, timesteps, final_return, steps_to_90pct,
wall_s, run_dir) and DIR/summary.csv: mean ± standard deviation over seeds per (method, setting).
"""
from __future__ import annotations

import argparse
import csv
import itertools
import os
import re
import subprocess
import sys

import numpy as np

from policies.cli_checks import (
    InputError,
    OneLineParser,
    exits_on_input_error,
    output_dir,
    positive_float,
    positive_int,
    read_json,
    seed_int,
)
from policies.common import METHODS, REPO_DIR, OverrideError, load_harness_config, with_overrides
from policies.curves import learning_figures, read_episodes

RESULT_FIELDS = ["method", "seed", "setting", "timesteps", "final_return", "steps_to_90pct", "wall_s", "run_dir"]


class SweepError(InputError):
    """Bad sweep arguments: one line for the user."""


def parse_list(text: str, flag: str, cast) -> list:
    items = [t.strip() for t in text.split(",") if t.strip()]
    if not items:
        raise SweepError(f"{flag}: expected a comma-separated list, got {text!r}")
    try:
        return [cast(t) for t in items]
    except ValueError:
        raise SweepError(f"{flag}: expected a comma-separated list of {cast.__name__}, got {text!r}") from None


def settings_from(sets: list[str]) -> list[list[str]]:
    """The grid of override lists from `--set KEY=V1|V2` items (one empty setting without any)."""
    axes = []
    for item in sets:
        key, sep, values = item.partition("=")
        if not sep or "." not in key or not values:
            raise SweepError(f"--set {item!r}: expected SECTION.KEY=VALUE or SECTION.KEY=V1|V2|...")
        axes.append([f"{key}={v}" for v in values.split("|")])
    return [list(combo) for combo in itertools.product(*axes)] if axes else [[]]


def slug(overrides: list[str]) -> str:
    """A directory-safe name of a setting: the overrides that vary are all in it."""
    text = "_".join(o.split(".")[-1] for o in overrides)
    return re.sub(r"[^A-Za-z0-9=.+-]+", "-", text)[:80]


def trial_dir(out: str, method: str, seed: int, overrides: list[str]) -> str:
    name = f"{method}_s{seed}" + (f"_{slug(overrides)}" if overrides else "")
    return os.path.join(os.path.abspath(out), "runs", name)


def run_trial(spec: dict) -> dict:
    """Train one (method, seed, setting) with policies.train (resuming if interrupted) and return its figures."""
    out = spec["run_dir"]
    summary_path = os.path.join(out, "summary.json")
    done = None
    if os.path.exists(summary_path):
        done = read_json(summary_path, "the summary.json policies.train writes")
    if not done or done.get("timesteps", 0) < spec["timesteps"]:
        argv = ["--method", spec["method"], "--seed", str(spec["seed"]), "--timesteps", str(spec["timesteps"]),
                "--out", out, "--threads", str(spec.get("threads", 1)), "--resume"]
        for item in spec["overrides"]:
            argv += ["--set", item]
        # its own process: inside a Ray worker the training thread shares the GIL with Ray's own threads
        # (measured here: a trial ran at a tenth of the speed of the same run outside Ray)
        os.makedirs(out, exist_ok=True)
        with open(os.path.join(out, "train.log"), "a") as log:
            proc = subprocess.run([sys.executable, "-m", "policies.train", *argv], stdout=log, stderr=log,
                                  cwd=REPO_DIR, check=False)
        if proc.returncode != 0:
            raise RuntimeError(f"policies.train exited {proc.returncode}: see {os.path.join(out, 'train.log')}")
        done = read_json(summary_path, "the summary.json policies.train writes")
    steps, returns = read_episodes(os.path.join(out, "episodes.csv"))
    fig = learning_figures(steps, returns) if steps.size else {}
    from policies.tb_log import log_figures  # noqa: PLC0415 - stable_baselines3 (torch): only where a trial ran

    log_figures(out, {"final_return": fig.get("final_return"), "steps_to_90pct": fig.get("steps_to_90pct_final")},
                step=done.get("timesteps") or 0, prefix="sweep")  # beside the trial's own curves in tb/
    return {"method": spec["method"], "seed": spec["seed"], "setting": " ".join(spec["overrides"]),
            "timesteps": done.get("timesteps"), "final_return": fig.get("final_return"),
            "steps_to_90pct": fig.get("steps_to_90pct_final"), "wall_s": done.get("wall_s_total"),
            "run_dir": out}


def _tune_trainable(config: dict) -> None:
    from ray import tune  # noqa: PLC0415 - heavy (ray): only the sweep's trials need it

    tune.report(run_trial(config["spec"]))


def run_sweep(specs: list[dict], out: str, cpus_per_trial: float = 1.0) -> list[dict]:
    import ray  # noqa: PLC0415 - heavy: imported when a sweep starts, not when its arguments are checked
    from ray import tune  # noqa: PLC0415

    if not ray.is_initialized():
        if os.environ.get("RAY_ADDRESS"):
            ray.init(log_to_driver=False)  # the cluster at RAY_ADDRESS
        else:
            # a cluster of its own (not one another sweep on this machine started); Ray runs task workers at
            # nice 15 by default, and a trial is the job here, not background work
            os.environ.setdefault("RAY_worker_niceness", "0")
            ray.init(address="local", num_cpus=os.cpu_count() or 1, include_dashboard=False, log_to_driver=False)
    tuner = tune.Tuner(
        tune.with_resources(_tune_trainable, {"cpu": cpus_per_trial}),
        param_space={"spec": tune.grid_search(specs)},
        run_config=tune.RunConfig(name="sweep", storage_path=os.path.join(os.path.abspath(out), "ray"),
                                  verbose=1),
    )
    results = tuner.fit()
    rows = []
    for r in results:
        if r.error:
            print(f"policies.sweep: trial {r.config['spec']['run_dir']} failed: {r.error}", file=sys.stderr)
            continue
        rows.append({k: r.metrics.get(k) for k in RESULT_FIELDS})
    return rows


def summarise(rows: list[dict]) -> list[dict]:
    """Mean ± standard deviation over seeds for each (method, setting)."""
    out = []
    for (method, setting), group in itertools.groupby(sorted(rows, key=lambda r: (r["method"], r["setting"])),
                                                      key=lambda r: (r["method"], r["setting"])):
        group = list(group)
        final = np.array([g["final_return"] for g in group if g["final_return"] is not None], dtype=float)
        s90 = np.array([g["steps_to_90pct"] for g in group if g["steps_to_90pct"] is not None], dtype=float)
        out.append({"method": method, "setting": setting, "seeds": len(group),
                    "final_return_mean": round(float(final.mean()), 2) if final.size else None,
                    "final_return_std": round(float(final.std(ddof=1)), 2) if final.size > 1 else None,
                    "steps_to_90pct_mean": int(s90.mean()) if s90.size else None,
                    "steps_to_90pct_std": int(s90.std(ddof=1)) if s90.size > 1 else None})
    return out


def write_csv(path: str, rows: list[dict], fields: list[str]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        w.writerows(rows)


def parse_args(argv=None):
    p = OneLineParser(prog="python -m policies.sweep", description=__doc__.split("\n")[0],
                      formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    p.add_argument("--methods", required=True, help="comma-separated: hierarchical, end_to_end, "
                   "hierarchical_no_head_penalty")
    p.add_argument("--seeds", required=True, help="comma-separated integers, e.g. 1,2,3")
    p.add_argument("--timesteps", required=True, type=positive_int, help="environment steps per trial")
    p.add_argument("--out", required=True, help="sweep directory (results.csv, summary.csv, runs/, ray/)")
    p.add_argument("--set", action="append", default=[], dest="sets", metavar="SECTION.KEY=VALUE[|VALUE...]",
                   help="config override for every trial; V1|V2 makes a grid axis (repeatable)")
    p.add_argument("--cpus-per-trial", type=positive_float, default=1.0, help="Ray resources per trial (default 1: one "
                   "trial per core)")
    return p.parse_args(argv)


def _seed(text: str) -> int:
    try:
        return seed_int(text)
    except argparse.ArgumentTypeError:
        raise ValueError(text) from None


_seed.__name__ = "seeds (whole numbers ≥ 0)"


def check_settings(settings: list[list[str]]) -> None:
    """Every setting's overrides as policies.train will apply them, before a trial starts (else each fails)."""
    cfg = load_harness_config()
    for overrides in settings:
        try:
            with_overrides(cfg, overrides)
        except OverrideError as exc:
            raise SweepError(str(exc)) from None


def main(argv=None) -> list[dict]:
    """Run the sweep; bad arguments raise SweepError (on the command line: one line, exit code 2)."""
    args = parse_args(argv)
    methods = parse_list(args.methods, "--methods", str)
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise SweepError(f"--methods: unknown {unknown}; expected some of {sorted(METHODS)}")
    seeds = parse_list(args.seeds, "--seeds", _seed)
    for flag, items in (("--methods", methods), ("--seeds", seeds)):
        twice = sorted({v for v in items if items.count(v) > 1}, key=str)
        if twice:  # two trials would share one run directory
            raise SweepError(f"{flag}: {twice[0]} given twice")
    settings = settings_from(args.sets)
    check_settings(settings)
    cores = os.cpu_count() or 1
    if not os.environ.get("RAY_ADDRESS") and args.cpus_per_trial > cores:  # no trial would ever be scheduled
        raise SweepError(f"--cpus-per-trial: expected at most the {cores} cores of this machine (or a cluster "
                         f"in RAY_ADDRESS), got {args.cpus_per_trial:g}")
    output_dir(args.out, "--out")
    threads = max(1, round(args.cpus_per_trial))
    specs = [{"method": m, "seed": s, "timesteps": args.timesteps, "overrides": o, "threads": threads,
              "run_dir": trial_dir(args.out, m, s, o)} for m in methods for s in seeds for o in settings]
    dirs = [spec["run_dir"] for spec in specs]
    shared = next((d for d in dirs if dirs.count(d) > 1), None)
    if shared:
        raise SweepError(f"--set {' '.join(args.sets)}: two settings would share the run directory {shared}")
    os.makedirs(args.out, exist_ok=True)
    rows = run_sweep(specs, args.out, args.cpus_per_trial)
    rows.sort(key=lambda r: (r["method"], r["setting"], r["seed"]))
    write_csv(os.path.join(args.out, "results.csv"), rows, RESULT_FIELDS)
    summary = summarise(rows)
    if summary:
        write_csv(os.path.join(args.out, "summary.csv"), summary, list(summary[0]))
    for s in summary:
        print(f"{s['method']:>30} {s['setting'] or '(config)':<40} final return {s['final_return_mean']} ± "
              f"{s['final_return_std']} over {s['seeds']} seeds")
    if len(rows) < len(specs):
        print(f"policies.sweep: {len(specs) - len(rows)} of {len(specs)} trials failed", file=sys.stderr)
        raise SystemExit(1)
    return rows


@exits_on_input_error
def _cli(argv=None) -> int:
    main(argv)
    return 0


if __name__ == "__main__":
    sys.exit(_cli())

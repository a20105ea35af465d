"""Evaluate ONNX policies and the LOS baseline on a fixed suite, through the robot's own controller runtime.

    python -m policies.evaluate                       # the shipped policies + LOS, full suite → policies/reports
    python -m policies.evaluate --controller los --suite short --out /tmp/eval

The parts: the cases (policies/suite.py), the controllers a `--controller` names (policies/controller_specs.py), the
figures and tables (policies/eval_report.py), the plots (policies/eval_plots.py); this module runs them. Every
run goes through sim_harness.rollout with a firmware_py controller, exactly as the daemon calls it:
`OnnxPolicy` (onnxruntime, model card checked against the harness config) or `LineOfSight`. The figures come
from sim_harness.metrics.run_summary (the definitions in its docstring, on the true head position).

The suite (fixed seeds), each run to a target 7 m along the path (~26 s, so that there is a converged stretch
to measure):
- regular: 6 lines, sines and circles from the paper's ranges and starts (sim_harness.envs.tasks, `paper`:
  (0, 0) heading +x; circles start near their path);
- hard: per kind, a start 1.5–2 m off heading away from the path, one on the path heading backwards, and one
  1.5–2 m off heading backwards;
- paper: the paper's own experiments (section 3.2): the line y = 0 from (0, −0.9) heading +x and the circle
  x² + y² = 4 from (−0.25, 2.0) heading along it (−x).

Writes to --out: eval_runs.csv (one row per controller and run), eval_summary.csv / .json (one row per
controller), eval_tables.md, and the plots fig3_line.png, fig4_sine.png, fig5_circle.png (the first case of
each kind), exp_line.png, exp_circle.png (desired path and each controller's head trajectory, d_p below) and
suite_paths.png (every run of the suite).
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import sys

import numpy as np

from firmware_py.config import Config
from firmware_py.paths import parse_path
from policies.cli_checks import InputError, OneLineParser, exits_on_input_error, output_dir
from policies.common import POLICIES_DIR, REPORTS_DIR, RUNS_DIR, load_harness_config
from policies.controller_specs import load_controller
from policies.eval_plots import plot_all
from policies.eval_report import fmt, paired_convergence, summarise, write_outputs
from policies.suite import SUITES, Case, eval_config, suite_of
from sim_harness.envs.snake_env import SnakeEnv
from sim_harness.metrics import run_summary
from sim_harness.rollout import Trajectory, rollout

SHIPPED = ("residual_los", "hierarchical", "end_to_end", "hierarchical_no_head_penalty", "hierarchical_randomized")


def board_figures(env: SnakeEnv, traj: Trajectory) -> dict:
    """Boards in view over a run (firmware_py/localization/board_view.py, the pan's aim rule): the fraction of
    samples with a keepable board, the smallest margin, and whether the run ended with the boards lost."""
    pose = np.column_stack([np.asarray(traj.xy, dtype=float), np.asarray(traj.head_yaw_rad, dtype=float)])
    margin = env.unwrapped.batch.view(pose).margin_rad
    return {"board_visible_frac": float(np.mean(margin >= 0.0)), "board_margin_min_rad": float(np.min(margin)),
            "boards_lost": bool(traj.boards_lost)}


def run_case(controller, env: SnakeEnv, case: Case, seed: int = 0) -> tuple[dict, Trajectory]:
    traj = rollout(env, controller, seed=seed, options=case.options)
    figures = run_summary(traj.t_s, traj.xy, traj.head_cmd_rad, parse_path(case.path), case.target_distance_m,
                          reached_target=traj.success, join_band_m=env.unwrapped.cfg.task.join_band_m)
    figures.update(board_figures(env, traj))
    progress_m = figures.pop("progress_m")  # the column after duration_s, as before
    row = {"case": case.name, "kind": case.kind, "group": case.group, "path": case.path,
           "start": " ".join(f"{v:g}" for v in case.start),
           **figures, "duration_s": traj.t_s[-1], "progress_m": progress_m,
           "success": traj.success,
           "episode_return": traj.episode_return, "p_h_frac": float(np.mean(np.asarray(traj.p_h) > 0))}
    return row, traj


def evaluate(controllers: dict[str, str], cases: list[Case], cfg: Config | None = None):
    """Run every controller on every case. Returns (rows, trajectories[controller][case name])."""
    cfg = eval_config(cfg or load_harness_config())
    loaded = {name: load_controller(name, spec, cfg) for name, spec in controllers.items()}  # all, before any run
    envs = {mode: SnakeEnv(mode, config=cfg) for mode in ("hierarchical", "end_to_end")}
    rows, trajs = [], {}
    for name, (controller, mode) in loaded.items():
        trajs[name] = {}
        for case in cases:
            row, traj = run_case(controller, envs[mode], case)
            rows.append({"controller": name, **row})
            trajs[name][case.name] = traj
    return rows, trajs


def default_controllers() -> dict[str, str]:
    """The shipped policies, LOS, and (if its run directory is here) end-to-end's sampled training policy."""
    found = {m: os.path.join(POLICIES_DIR, f"{m}.onnx") for m in SHIPPED}
    out = {**{k: v for k, v in found.items() if os.path.exists(v)}, "los": "los", "los_textbook": "los_textbook"}
    e2e_run = os.path.join(RUNS_DIR, "end_to_end")
    if os.path.exists(os.path.join(e2e_run, "model.zip")):
        out["end_to_end_sampled"] = "stochastic:" + e2e_run
    return out


def main(argv=None) -> dict:
    """Evaluate and write the reports; bad input raises InputError (on the command line: one line, exit 2)."""
    p = OneLineParser(prog="python -m policies.evaluate", description=__doc__.split("\n")[0],
                      formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    p.add_argument("--controller", action="append", default=None, metavar="NAME[=FILE.onnx]",
                   help="'los', a shipped method name, NAME=FILE.onnx or NAME=stochastic:RUN_DIR (a run's "
                        "sampled SB3 policy, not the robot runtime); repeat (default: shipped + LOS)")
    p.add_argument("--suite", choices=SUITES, default="full",
                   help="full: 6 of each kind, 3 hard starts of each kind, the paper's experiments; short: 1 of each, "
                        "1 hard start of each, the experiments; tiny: 1 of each and the experiments; heldout: the "
                        "held-out set (drawn from another seed, and issue 28's starts)")
    p.add_argument("--out", default=REPORTS_DIR)
    p.add_argument("--no-plots", action="store_true")
    args = p.parse_args(argv)
    output_dir(args.out, "--out")
    if args.controller:
        controllers = {}
        for item in args.controller:
            name, _, spec = item.partition("=")
            if not name:
                raise InputError(f"--controller {item!r}: expected NAME or NAME=SPEC (SPEC: los, FILE.onnx, "
                                 f"los:LOOKAHEAD_M,KP or stochastic:RUN_DIR)")
            if name in ("los", "los_textbook") and not spec:
                spec = name
            controllers[name] = spec or os.path.join(POLICIES_DIR, f"{name}.onnx")
    else:
        controllers = default_controllers()
    cfg = load_harness_config()
    cases = suite_of(args.suite, cfg)
    rows, trajs = evaluate(controllers, cases, cfg)
    summary = summarise(rows)
    extra = {"suite": [dataclasses.asdict(c) for c in cases], "controllers": controllers}
    if "hierarchical" in controllers and "los" in controllers:
        extra["paired_convergence_hierarchical_vs_los"] = paired_convergence(rows, "hierarchical", "los")
    if "hierarchical" in controllers and "hierarchical_no_head_penalty" in controllers:
        extra["paired_hierarchical_vs_no_head_penalty"] = paired_convergence(rows, "hierarchical",
                                                                             "hierarchical_no_head_penalty")
    write_outputs(rows, summary, args.out, extra)
    if not args.no_plots:
        plot_all(trajs, cases, args.out)
    for s in summary:
        print(f"{s['controller']:>30}: cross-track {s['cross_track_mean_m']:.3f} m (line "
              f"{fmt(s['cross_track_mean_line_m'])}, sine {fmt(s['cross_track_mean_sine_m'])}, circle "
              f"{fmt(s['cross_track_mean_circle_m'])}), converged {s['converged_frac']:.0%} (hard "
              f"{fmt(s['converged_frac_hard'], 2)}), t_conv median {fmt(s['convergence_time_median_s'], 1)} s, "
              f"reached {s['success_frac']:.0%}, speed {fmt(s['speed_mean_m_s'], 3)} m/s, "
              f"head swing p95 {fmt(s['head_swing_p95_rad'])} rad")
    return {"rows": rows, "summary": summary, **extra}


if __name__ == "__main__":
    sys.exit(exits_on_input_error(lambda: main() and 0)())

"""Evaluate ONNX policies and the LOS baseline on a fixed suite, through the robot's own controller runtime.

    python -m policies.evaluate                       # the shipped policies + LOS, full suite → policies/reports
    python -m policies.evaluate --controller los --suite short --out /tmp/eval

Every run goes through sim_harness.rollout with a firmware_py controller, exactly as the daemon calls it:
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
import csv
import dataclasses
import math
import os
import pickle
import sys

import numpy as np

from firmware_py import strict_json
from firmware_py.config import Config
from firmware_py.controllers.base import ControlInput, Controller, ControlOutput
from firmware_py.controllers.onnx_policy import OnnxPolicy, PolicyLoadError
from firmware_py.daemon.factory import build_controller, policy_expectation
from firmware_py.paths import PathTracker, parse_path
from policies.cli_checks import InputError, OneLineParser, exits_on_input_error, output_dir, read_json
from policies.common import METHODS, POLICIES_DIR, REPORTS_DIR, RUNS_DIR, action_limits, load_harness_config
from sim_harness.envs.snake_env import SnakeEnv
from sim_harness.envs.tasks import sample_task
from sim_harness.metrics import run_summary
from sim_harness.rollout import Trajectory, rollout

SUITE_SEED = 2022
HELD_OUT_SEED = 4711  # the held-out set's draws: never used to tune, select or ship anything (docs/training.md)
TARGET_DISTANCE_M = 7.0
EPISODE_MAX_S = 80.0  # a hard start (2 m off, heading backwards) then 7 m of path: ~45 s with LOS
SHIPPED = ("residual_los", "hierarchical", "end_to_end", "hierarchical_no_head_penalty", "hierarchical_randomized")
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


@dataclasses.dataclass(frozen=True)
class Case:
    name: str
    kind: str  # line | sine | circle
    path: str
    start: tuple[float, float, float]
    target_distance_m: float = TARGET_DISTANCE_M
    group: str = "regular"  # regular | hard | paper | issue

    @property
    def options(self) -> dict:
        return {"path": self.path, "start": self.start, "target_distance_m": self.target_distance_m}


PAPER_EXPERIMENTS = (
    Case("paper_line", "line", "line:y=0", (0.0, -0.9, 0.0), group="paper"),
    Case("paper_circle", "circle", "circle:r=2", (-0.25, 2.0, math.pi), group="paper"),
)
ISSUE_CASES = (  # issue 28's unseen starts that went wrong: only in the held-out set
    Case("issue_circle_centre", "circle", "circle:r=1.8", (0.0, 0.0, 0.0), 8.0, group="issue"),
    Case("issue_line_below", "line", "line:y=-1.6", (0.0, 0.0, 0.4), group="issue"),
    Case("issue_line_above", "line", "line:y=1.4", (0.0, 0.0, 0.0), group="issue"),
)
HARD_STARTS = (  # (name, |offset| range m, heading off the tangent, rad: + turns away from the path)
    ("far_away", (1.5, 2.0), (math.pi / 3, math.pi / 2)),
    ("backwards", (0.0, 0.3), (math.pi, math.pi)),
    ("far_backwards", (1.5, 2.0), (math.pi, math.pi)),
)


def hard_case(rng: np.random.Generator, cfg: Config, kind: str, name: str, offset_m, away_rad) -> Case:
    """A start beside a `kind` path's point near x = 0, |offset| in offset_m on a random side, heading
    away_rad off the tangent, turned away from the path."""
    side = float(rng.choice([-1.0, 1.0]))
    offset = side * float(rng.uniform(*offset_m))
    away = float(rng.uniform(*away_rad))
    sim = dataclasses.replace(cfg.sim, start="around_path", start_offset_m=[offset, offset],
                              start_heading_rad=[side * away, side * away])  # left of the path: away = turn left
    task = sample_task(rng, sim, (kind,))
    return Case(f"{kind}_{name}", kind, task.path_spec, tuple(round(v, 4) for v in task.start), group="hard")


def make_suite(cfg: Config, per_kind: int = 6, seed: int = SUITE_SEED, hard_starts=HARD_STARTS) -> list[Case]:
    """`per_kind` lines, sines and circles from the paper's starts, the hard starts, the paper's experiments."""
    rng = np.random.default_rng(seed)
    paper_starts = dataclasses.replace(cfg.sim, start="paper")
    cases, count = [], {"line": 0, "sine": 0, "circle": 0}
    while min(count.values()) < per_kind:
        task = sample_task(rng, paper_starts)
        kind = task.path_spec.split(":")[0]
        if count[kind] >= per_kind:
            continue
        count[kind] += 1
        start = tuple(round(v, 4) for v in task.start)
        cases.append(Case(f"{kind}_{count[kind]}", kind, task.path_spec, start))
    cases.sort(key=lambda c: ("line", "sine", "circle").index(c.kind))
    cases += [hard_case(rng, cfg, kind, name, off, away) for kind in ("line", "sine", "circle")
              for name, off, away in hard_starts]
    return cases + list(PAPER_EXPERIMENTS)


def held_out_suite(cfg: Config) -> list[Case]:
    """The held-out set: the suite's recipe (6 regular cases of each kind, every hard start) drawn from
    HELD_OUT_SEED, named `ho_…`, and issue 28's three unseen starts; no paper experiments (they are fixed)."""
    drawn = [dataclasses.replace(c, name=f"ho_{c.name}") for c in make_suite(cfg, 6, HELD_OUT_SEED)
             if c.group != "paper"]
    return drawn + list(ISSUE_CASES)


SUITES = ("full", "short", "tiny", "heldout")


def suite_of(name: str, cfg: Config) -> list[Case]:
    """full (the one everything is selected on): 6 of each kind, every hard start, the paper's experiments;
    short: 1 of each, the hardest start of each kind (2 m off, backwards), the experiments; heldout: the
    held-out set (never selected on)."""
    if name == "tiny":  # 1 of each kind and the experiments (tests of the tools that run suites)
        return make_suite(cfg, 1, hard_starts=())
    if name == "heldout":
        return held_out_suite(cfg)
    return make_suite(cfg, 6, hard_starts=HARD_STARTS) if name == "full" else make_suite(cfg, 1, hard_starts=HARD_STARTS[2:])


def eval_config(cfg: Config) -> Config:
    """The harness config with room for the suite's longer runs (the target ends them, ~26 s)."""
    return cfg.replace(sim=dataclasses.replace(cfg.sim, episode_max_s=EPISODE_MAX_S))


class StochasticSB3(Controller):
    """A training run's *stochastic* policy (SB3 model + VecNormalize statistics, actions sampled, seeded).

    Not the robot's runtime: only to show what the training returns were made of (the end-to-end policy moves
    by its exploration noise; its deterministic ONNX actor hardly moves). `stochastic:RUN_DIR` on the CLI.
    """

    def __init__(self, run_dir: str, seed: int = 0):
        # heavy (train extra): only this evaluation of a training run needs them, not the suite's other controllers
        import torch  # noqa: PLC0415
        from stable_baselines3 import PPO  # noqa: PLC0415

        run = read_json(os.path.join(run_dir, "run.json"), "the run.json policies.train writes")
        if not isinstance(run, dict) or run.get("method") not in METHODS:
            raise InputError(f"{os.path.join(run_dir, 'run.json')}: method: expected one of {', '.join(METHODS)}")
        self.method = run["method"]
        self.model = PPO.load(os.path.join(run_dir, "model.zip"), device="cpu")
        with open(os.path.join(run_dir, "vecnormalize.pkl"), "rb") as f:
            self.vecnormalize = pickle.load(f)
        self.limit, _ = action_limits(self.method, load_harness_config())
        self.mode = METHODS[self.method].mode
        self.seed = seed
        torch.manual_seed(seed)

    def reset(self) -> None:
        import torch  # noqa: PLC0415 - heavy (train extra), see __init__

        torch.manual_seed(self.seed)

    def act(self, inp: ControlInput) -> ControlOutput:
        obs = self.vecnormalize.normalize_obs(inp.observation[None, :].astype(np.float32))
        a, _ = self.model.predict(obs, deterministic=False)  # sampled and clipped to [−1, 1]
        a = np.asarray(a, dtype=float).reshape(-1) * self.limit
        if self.mode == "hierarchical":
            return ControlOutput(gait_offset_rad=float(a[0]))
        return ControlOutput(joint_angles_rad=a)


TEXTBOOK_LOS = {"lookahead_m": 1.0, "kp": 0.2}  # Δ ≈ one body length: the second baseline row


def _los_gains(name: str, spec: str) -> tuple[float, float]:
    """LOOKAHEAD_M, KP of a 'los:LOOKAHEAD_M,KP' spec: two finite numbers > 0."""
    try:
        la, kp = (float(v) for v in spec[4:].split(","))
    except ValueError:
        la = kp = math.nan
    if not (math.isfinite(la) and math.isfinite(kp) and la > 0 and kp > 0):
        raise InputError(f"--controller {name}={spec}: expected los:LOOKAHEAD_M,KP (two finite numbers > 0)")
    return la, kp


def load_controller(name: str, spec: str, cfg: Config):
    """(controller, env mode) for 'los' (the config's tuned LOS), 'los_textbook' (Δ 1 m, kp 0.2),
    'los:LOOKAHEAD_M,KP', 'stochastic:RUN_DIR' or an ONNX file (card checked against the config).
    A spec that cannot be used raises InputError naming it."""
    if spec == "los":
        return build_controller(cfg, "los"), "hierarchical"
    if spec == "los_textbook" or spec.startswith("los:"):
        la, kp = ((TEXTBOOK_LOS["lookahead_m"], TEXTBOOK_LOS["kp"]) if spec == "los_textbook"
                  else _los_gains(name, spec))
        los = dataclasses.replace(cfg.controller.los, lookahead_m=la, kp=kp)
        return build_controller(cfg.replace(controller=dataclasses.replace(cfg.controller, los=los)), "los"), \
            "hierarchical"
    if spec.startswith("stochastic:"):
        run_dir = spec.split(":", 1)[1]
        for needed in ("model.zip", "vecnormalize.pkl"):
            if not os.path.isfile(os.path.join(run_dir, needed)):
                raise InputError(f"--controller {name}={spec}: {os.path.join(run_dir, needed)} missing "
                                 f"(expected a finished policies.train run directory)")
        try:
            controller = StochasticSB3(run_dir)
        except InputError:
            raise
        except Exception as exc:  # noqa: BLE001 (unpickling raises anything; the run's files are what is wrong)
            raise InputError(f"--controller {name}={spec}: the run's model.zip or vecnormalize.pkl is unreadable "
                             f"({type(exc).__name__}: {str(exc)[:160]})") from None
        return controller, controller.mode
    try:
        policy = OnnxPolicy(spec, policy_expectation(cfg))
    except PolicyLoadError as exc:
        raise InputError(f"--controller {name}={spec}: {exc}") from None
    return policy, ("hierarchical" if policy.action_kind == "gait_offset" else "end_to_end")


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


def _mean(values):
    values = [v for v in values if v is not None]
    return float(np.mean(values)) if values else None


def _median(values):
    values = [v for v in values if v is not None]
    return float(np.median(values)) if values else None


def _subset_figures(runs: list[dict], tag: str) -> dict:
    """The figures of one path kind or group of a controller's runs, each key suffixed with its tag."""
    conv = [r["convergence_time_s"] for r in runs if r["converged"]]
    return {f"converged_frac_{tag}": float(np.mean([r["converged"] for r in runs])) if runs else None,
            f"success_frac_{tag}": float(np.mean([r["success"] for r in runs])) if runs else None,
            f"cross_track_mean_{tag}_m": _mean(r["cross_track_mean_m"] for r in runs),
            f"convergence_time_median_{tag}_s": _median(conv),
            f"time_to_target_median_{tag}_s": _median(r["time_to_target_s"] for r in runs),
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
            "cross_track_mean_m": _mean(r["cross_track_mean_m"] for r in mine),
            "cross_track_mean_converged_runs_m": _mean(r["cross_track_mean_m"] for r in mine if r["converged"]),
            "cross_track_p95_m": _mean(r["cross_track_p95_m"] for r in mine),
            "convergence_time_mean_s": _mean(conv),
            "convergence_time_median_s": _median(conv),
            "head_swing_p95_rad": _mean(r["head_swing_p95_rad"] for r in mine),
            "success_frac": float(np.mean([r["success"] for r in mine])),
            "time_to_target_median_s": _median(r["time_to_target_s"] for r in mine),
            "board_visible_frac": _mean(r.get("board_visible_frac") for r in mine),
            "board_visible_frac_min": min((r["board_visible_frac"] for r in mine if "board_visible_frac" in r),
                                          default=None),
            "boards_lost_runs": sum(bool(r.get("boards_lost")) for r in mine),
            "progress_mean_m": _mean(r["progress_m"] for r in mine),
            "speed_mean_m_s": _mean(r["speed_along_path_m_s"] for r in mine),
            "episode_return_mean": _mean(r["episode_return"] for r in mine),
            "p_h_frac": _mean(r["p_h_frac"] for r in mine),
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


# --------------------------------------------------------------------------------------------------- output
def _fmt(v, digits=3):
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
                     f"{_fmt(s['converged_frac_hard'], 2)} | "
                     f"{_fmt(s['cross_track_mean_m'])} | {_fmt(s['cross_track_mean_line_m'])} | "
                     f"{_fmt(s['cross_track_mean_sine_m'])} | {_fmt(s['cross_track_mean_circle_m'])} | "
                     f"{_fmt(s['cross_track_p95_m'])} | {_fmt(s['convergence_time_median_s'], 1)} | "
                     f"{_fmt(s['head_swing_p95_rad'])} | {s['success_frac']:.0%} | "
                     f"{_fmt(s['speed_mean_m_s'], 3)} |")
    for name in dict.fromkeys(r["controller"] for r in rows):
        lines += ["", f"## {LABELS.get(name, name)}", "",
                  ("| run | path | start | converged | convergence time (s) | cross-track mean (m) | p95 (m) | "
                  "max (m) | head swing p95 (rad) | progress (m) | reached target (s) |"),
                  "|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in rows:
            if r["controller"] == name:
                lines.append(f"| {r['case']} | `{r['path']}` | {r['start']} | {_fmt(r['converged'])} | "
                             f"{_fmt(r['convergence_time_s'], 1)} | {_fmt(r['cross_track_mean_m'])} | "
                             f"{_fmt(r['cross_track_p95_m'])} | {_fmt(r['cross_track_max_m'])} | "
                             f"{_fmt(r['head_swing_p95_rad'])} | {_fmt(r['progress_m'], 2)} | "
                             f"{_fmt(r['time_to_target_s'], 1)} |")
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
              f"{_fmt(s['cross_track_mean_line_m'])}, sine {_fmt(s['cross_track_mean_sine_m'])}, circle "
              f"{_fmt(s['cross_track_mean_circle_m'])}), converged {s['converged_frac']:.0%} (hard "
              f"{_fmt(s['converged_frac_hard'], 2)}), t_conv median {_fmt(s['convergence_time_median_s'], 1)} s, "
              f"reached {s['success_frac']:.0%}, speed {_fmt(s['speed_mean_m_s'], 3)} m/s, "
              f"head swing p95 {_fmt(s['head_swing_p95_rad'])} rad")
    return {"rows": rows, "summary": summary, **extra}


if __name__ == "__main__":
    sys.exit(exits_on_input_error(lambda: main() and 0)())

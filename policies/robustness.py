"""The robustness matrix: the evaluation suite under each perturbation knob at both edges of its training range
and under a few combined settings, for the randomised policy, the nominal policy and tuned LOS (issue 15).

    python -m policies.robustness                         # full suite, every knob → policies/reports/robustness
    python -m policies.robustness --suite short --knobs mass,camera_fps --controller los --out /tmp/rob
    python -m policies.robustness --harness-subset        # also a few (setting, case) pairs through the harness

Settings: `nominal` (the evaluation's own: true head pose, nominal physics), then for every knob of
sim.randomization whose range is not a single value, `KNOB=LOW` and `KNOB=HIGH`, then the combined settings
(COMBINED: several knobs at their hard edge, HARD_EDGE). A setting with a camera knob builds the observation
from the modelled estimate the daemon would hold (sim_harness.sensing), so `camera_fps=10` is not the same as
`nominal` even when 10 fps is the config's rate.

Every run is policies.evaluate.run_case in a fresh SnakeEnv(perturb=knobs): the same suite (make_suite), the
same metrics (sim_harness.metrics), the same controllers (load_controller). A fresh environment per run keeps
each run's joint zero pattern and camera noise independent of what ran before it, so every controller meets
the same robot in the same case.

Writes to --out: robustness_runs.csv (controller × setting × case), robustness_summary.csv / .json (controller
× setting), robustness.md (the tables and the issue's targets, met or not), robustness.png (cross-track and
convergence time against each knob), and with --harness-subset harness_subset.csv (harness against
environment, same case). docs/robustness.md says how to read them.
"""
from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
import zlib
from multiprocessing import get_context

import numpy as np

from firmware_py import strict_json
from firmware_py.config import Config
from policies.cli_checks import InputError, OneLineParser, output_dir, positive_int
from policies.common import POLICIES_DIR, REPORTS_DIR, load_harness_config
from policies.common import mean_present as _mean
from policies.controller_specs import load_controller
from policies.eval_report import fmt as _fmt
from policies.evaluate import run_case
from policies.suite import EPISODE_MAX_S, Case, eval_config, suite_of
from sim_harness.envs.snake_env import SnakeEnv
from sim_harness.perturb import KNOBS, PHYSICS_KNOBS, SENSING_KNOBS

OUT_DIR = os.path.join(REPORTS_DIR, "robustness")
EXIT_INPUT = 2
CAMERA_SEED = 15  # the camera model's phase and noise per case (seed_camera)

DEFAULT_SPECS = {  # the first one present also runs the harness subset
    "residual_los": os.path.join(POLICIES_DIR, "residual_los.onnx"),
    "randomized": os.path.join(POLICIES_DIR, "hierarchical_randomized.onnx"),
    "nominal": os.path.join(POLICIES_DIR, "hierarchical.onnx"),
    "los": "los",
}

# The edge of each knob's range that makes following harder, for the combined settings: less sideways grip
# (the wheels slip instead of pushing), more drag along the body, a heavier body, slower and weaker servos
# (the gait lags its command), larger joint zero errors (a built-in turn), a later, slower, noisier camera.
HARD_EDGE = {
    "lateral_friction": "low", "axial_friction": "high", "mass": "high", "servo_speed": "low",
    "servo_torque": "low", "joint_zero_error_rad": "high", "camera_latency_s": "high", "camera_fps": "low",
    "pose_noise_m": "high",
}
assert set(HARD_EDGE) == set(KNOBS), "every knob needs a hard edge"

COMBINED = {  # name → the knobs it sets to their hard edge
    "physics_hard": PHYSICS_KNOBS + ("joint_zero_error_rad",),
    "slow_noisy_camera": SENSING_KNOBS,
    "all_hard": tuple(KNOBS),
}

# the targets (robustness report)
CROSS_TRACK_RATIO_MAX = 1.5  # × the same controller's nominal figure (issue 15, edges)
LOS_RATIO_MAX = 1.1  # × LOS's figure under the same setting (issue 28, edges and combined settings)
HARNESS_AGREEMENT_MAX = 0.20  # relative difference, harness against environment
TARGET_FIGURES = ("cross_track_mean_m", "convergence_time_s", "progress_m")


# --------------------------------------------------------------------------------------------- settings
@dataclasses.dataclass(frozen=True)
class Setting:
    name: str
    group: str  # nominal | edge | combined
    knobs: tuple[tuple[str, float], ...] = ()  # (knob, value) pairs; empty = nominal
    knob: str = ""  # the one knob an edge setting moves

    @property
    def perturb(self) -> dict[str, float]:
        return dict(self.knobs)

    @property
    def spec(self) -> str:
        """As `sim_harness run --perturb` takes it."""
        return ",".join(f"{k}={v:g}" for k, v in self.knobs)


def knob_nominal(name: str, cfg: Config) -> float:
    """The value of a knob that changes nothing (camera_fps: the config's camera rate)."""
    nominal = KNOBS[name].nominal
    return float(cfg.devices.camera.fps) if nominal is None else float(nominal)


def configured_ranges(cfg: Config, names=None) -> dict[str, tuple[float, float]]:
    """knob → (low, high) from sim.randomization, leaving out knobs whose range is a single value."""
    out = {}
    for name in names or KNOBS:
        lo, hi = (float(v) for v in getattr(cfg.sim.randomization, name))
        if lo != hi:
            out[name] = (lo, hi)
    return out


def hard_value(name: str, ranges: dict[str, tuple[float, float]]) -> float:
    lo, hi = ranges[name]
    return lo if HARD_EDGE[name] == "low" else hi


def make_settings(cfg: Config, names=None, combined: bool = True) -> list[Setting]:
    """nominal, both edges of every configured knob among `names` (default all), then the combined settings
    (each restricted to the configured knobs among `names`; one that would set nothing is left out)."""
    ranges = configured_ranges(cfg, names)
    settings = [Setting("nominal", "nominal")]
    for name, (lo, hi) in ranges.items():
        settings += [Setting(f"{name}={v:g}", "edge", ((name, v),), name) for v in (lo, hi)]
    for combo, members in (COMBINED.items() if combined else ()):
        knobs = tuple((k, hard_value(k, ranges)) for k in members if k in ranges)
        if len(knobs) > 1:  # one knob alone is already an edge setting
            settings.append(Setting(combo, "combined", knobs))
    return settings


# ------------------------------------------------------------------------------------------------ runs
def seed_camera(env: SnakeEnv, case: Case) -> None:
    """A fresh environment's camera model always draws the same first phase, and at 10 or 30 fps (commensurate
    with the 0.1 s policy step) that phase puts a fix on every step's last tick: the estimate would be the truth.
    Seeding it by case gives each case its own camera phase and noise, the same for every controller and setting.
    (SnakeEnv has no seed for its sensing model; this sets the SensedHeadPose's generator.)"""
    if env.batch.perturbable:
        env.batch.sensing.rng = np.random.default_rng([CAMERA_SEED, zlib.crc32(case.name.encode())])


def run_setting(task) -> list[dict]:
    """Every case of the suite for one (controller, setting), each in a fresh environment. A Pool task."""
    name, spec, setting, cases, cfg = task
    controller, mode = load_controller(name, spec, cfg)
    rows = []
    for case in cases:
        env = SnakeEnv(mode, config=cfg, perturb=setting.perturb)
        seed_camera(env, case)
        try:
            row, _ = run_case(controller, env, case)
        finally:
            env.close()
        rows.append({"controller": name, "setting": setting.name, "group": setting.group,
                     "knob": setting.knob, "perturb": setting.spec, **row})
    return rows


def _default_signals() -> None:
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def run_matrix(controllers: dict[str, str], settings: list[Setting], cases: list[Case], cfg: Config,
               workers: int = 2) -> list[dict]:
    """Rows in a fixed order (controller, setting, case) whatever the number of workers."""
    tasks = [(name, spec, s, cases, cfg) for name, spec in controllers.items() for s in settings]
    if workers <= 1:
        chunks = [run_setting(t) for t in tasks]
    else:
        # spawned, not forked: a forked worker inherits the parent's threads (MuJoCo's rollout pool) and signal
        # handlers; in the test process a daemon test had set SIGTERM to be ignored, so Pool.terminate() could
        # not stop the idle workers and the suite hung at the end of the matrix
        with get_context("spawn").Pool(workers, initializer=_default_signals) as pool:
            chunks = pool.map(run_setting, tasks, chunksize=1)
    return [row for chunk in chunks for row in chunk]


# --------------------------------------------------------------------------------------------- summary
def summarise_setting(rows: list[dict]) -> dict:
    """Figures of one controller under one setting. Cross-track and convergence time are over the converged
    runs (a run that never converges has no 'after convergence'); the converged fraction says how many."""
    converged = [r for r in rows if r["converged"]]
    times = [r["convergence_time_s"] for r in converged]
    return {
        "runs": len(rows),
        "converged_frac": len(converged) / len(rows),
        "cross_track_converged_m": _mean(r["cross_track_mean_m"] for r in converged),
        "convergence_time_median_s": float(np.median(times)) if times else None,
        "reached_target_frac": float(np.mean([bool(r["success"]) for r in rows])),
        "cross_track_all_runs_m": _mean(r["cross_track_mean_m"] for r in rows),
    }


def summarise(rows: list[dict], settings: list[Setting]) -> list[dict]:
    """One row per controller × setting, with the cross-track ratio to the same controller's nominal figure."""
    out = []
    for name in dict.fromkeys(r["controller"] for r in rows):
        nominal_m = None
        for s in settings:
            mine = [r for r in rows if r["controller"] == name and r["setting"] == s.name]
            if not mine:
                continue
            fig = summarise_setting(mine)
            if s.group == "nominal":
                nominal_m = fig["cross_track_converged_m"]
            ratio = (fig["cross_track_converged_m"] / nominal_m
                     if fig["cross_track_converged_m"] is not None and nominal_m else None)
            out.append({"controller": name, "setting": s.name, "group": s.group, "knob": s.knob,
                        "perturb": s.spec, **fig, "cross_track_ratio_to_nominal": ratio})
    return out


def target_checks(summary: list[dict], policy: str, baseline: str | None) -> list[dict]:
    """The targets for `policy` under every perturbed setting: converges on every run; cross-track after
    convergence ≤ 1.5 × its nominal figure (issue 15) and ≤ 1.1 × the baseline's (tuned LOS) under the same
    setting (issue 28)."""
    base = {s["setting"]: s for s in summary if s["controller"] == baseline}
    out = []
    for s in summary:
        if s["controller"] != policy or s["group"] == "nominal":
            continue
        mine, los = s["cross_track_converged_m"], base.get(s["setting"], {}).get("cross_track_converged_m")
        ratio = s["cross_track_ratio_to_nominal"]
        out.append({
            "setting": s["setting"], "group": s["group"],
            "all_converged": s["converged_frac"] == 1.0,
            "within_ratio": ratio is not None and ratio <= CROSS_TRACK_RATIO_MAX,
            # LOS converging on no run at all leaves nothing to beat: counted as met if the policy has a figure
            "within_los": mine is not None and (los is None or mine <= LOS_RATIO_MAX * los),
        })
    return out


# ---------------------------------------------------------------------------------------------- output
def _verdict(ok: bool) -> str:
    return "**met**" if ok else "**not met**"


def targets_markdown(summary: list[dict], policies: list[str], baseline: str | None) -> list[str]:
    lines = ["## The issues' targets", "",
             (f"Issue 28: at every edge and combined setting the policy converges on every run and its cross-track "
              f"after convergence is ≤ {LOS_RATIO_MAX:g} × {baseline or 'LOS'}'s under the same setting. Issue 15 "
              f"(edges only): ≤ {CROSS_TRACK_RATIO_MAX:g} × its own nominal figure."), ""]
    for name in policies:
        checks = target_checks(summary, name, baseline)
        edges = [c for c in checks if c["group"] == "edge"]
        lines += [f"### {name}", ""]
        nominal = next((s for s in summary if s["controller"] == name and s["group"] == "nominal"), None)
        if nominal:  # the yardstick of the ratio, and whether the suite is hard for it even unperturbed
            lines += [(f"Nominal: converged on {nominal['converged_frac']:.0%} of the runs, cross-track after "
                      f"convergence {_fmt(nominal['cross_track_converged_m'])} m."), ""]
        for key, what, among in (("all_converged", "converges on every run at every edge and combined setting", checks),
                                 ("within_los", (f"cross-track ≤ {LOS_RATIO_MAX:g} × {baseline}'s at every edge and "
                                                "combined setting"), checks),
                                 ("within_ratio", f"cross-track ≤ {CROSS_TRACK_RATIO_MAX:g} × nominal at every edge",
                                  edges)):
            if key == "within_los" and baseline is None:
                continue
            failing = [c["setting"] for c in among if not c[key]]
            detail = f" (fails at {len(failing)} of {len(among)}: {', '.join(failing)})" if failing else ""
            lines.append(f"- {what}: {_verdict(bool(among) and not failing)}{detail}")
        lines += ["", (f"| setting | converged on every run | ≤ {CROSS_TRACK_RATIO_MAX:g} × nominal | "
                      f"≤ {LOS_RATIO_MAX:g} × LOS |"), "|---|---|---|---|"]
        for c in checks:
            label = c["setting"] + (" (combined)" if c["group"] == "combined" else "")
            lines.append(f"| {label} | {_fmt(c['all_converged'])} | {_fmt(c['within_ratio'])} | "
                         f"{_fmt(c['within_los']) if baseline else '–'} |")
        lines.append("")
    return lines


def summary_markdown(summary: list[dict]) -> list[str]:
    lines = ["## Controller × setting", "",
             "Cross-track and convergence time over the converged runs (after convergence, as sim_harness/metrics.py defines it).", "",
             ("| controller | setting | runs | converged | cross-track (m) | × nominal | convergence time median (s) | "
             "reached target | cross-track, all runs (m) |"),
             "|---|---|---|---|---|---|---|---|---|"]
    for s in summary:
        lines.append(f"| {s['controller']} | {s['setting']} | {s['runs']} | {s['converged_frac']:.0%} | "
                     f"{_fmt(s['cross_track_converged_m'])} | {_fmt(s['cross_track_ratio_to_nominal'], 2)} | "
                     f"{_fmt(s['convergence_time_median_s'], 1)} | {s['reached_target_frac']:.0%} | "
                     f"{_fmt(s['cross_track_all_runs_m'])} |")
    return lines + [""]


def harness_markdown(pairs: list[dict]) -> list[str]:
    if not pairs:
        return []
    lines = ["## Harness against environment", "",
             ("The same (controller, setting, case) through the full harness (daemon, twins, rendered camera) and "
             f"through the environment; target: within {HARNESS_AGREEMENT_MAX:.0%}."), "",
             "| controller | setting | case | figure | harness | environment | relative difference | within |",
             "|---|---|---|---|---|---|---|---|"]
    for p in pairs:
        lines.append(f"| {p['controller']} | {p['setting']} | {p['case']} | {p['figure']} | {_fmt(p['harness'])} | "
                     f"{_fmt(p['environment'])} | {_fmt(p['relative_difference'], 2)} | {_fmt(p['within_target'])} |")
    within = [p["within_target"] for p in pairs]
    lines += ["", (f"{sum(within)} of {len(within)} figures within {HARNESS_AGREEMENT_MAX:.0%}: "
                  f"{_verdict(all(within))}."), ""]
    return lines


def write_csv(path: str, rows: list[dict]) -> None:
    if not rows:
        return
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)


def _shown(spec: str) -> str:
    """A policy file relative to the working directory (the report is read from the repository)."""
    return spec if spec == "los" or spec.startswith("stochastic:") else os.path.relpath(spec)


def _harness_cost(meta: dict) -> str:
    return f", the harness subset in {meta['harness_wall_s']:.0f} s" if "harness_wall_s" in meta else ""


def write_report(out_dir: str, rows, summary, controllers, settings, cases, harness_pairs, meta) -> None:
    os.makedirs(out_dir, exist_ok=True)
    write_csv(os.path.join(out_dir, "robustness_runs.csv"), rows)
    write_csv(os.path.join(out_dir, "robustness_summary.csv"), summary)
    if harness_pairs:
        write_csv(os.path.join(out_dir, "harness_subset.csv"), harness_pairs)
    baseline = "los" if "los" in controllers else next((n for n, spec in controllers.items() if spec == "los"), None)
    policies = [n for n, spec in controllers.items() if spec != "los" and not spec.startswith("los:")]  # yardsticks
    checks = {name: target_checks(summary, name, baseline) for name in policies}
    with open(os.path.join(out_dir, "robustness_summary.json"), "w") as f:
        strict_json.dump({"summary": summary, "targets": checks, "harness_subset": harness_pairs,
                   "controllers": controllers, "settings": [dataclasses.asdict(s) for s in settings],
                   "suite": [c.name for c in cases], **meta}, f, indent=2)
    lines = ["# Robustness matrix", "",
             (f"Suite: {len(cases)} cases ({', '.join(c.name for c in cases)}); settings: {len(settings)}; "
             f"controllers: {', '.join(f'{n} (`{_shown(s)}`)' for n, s in controllers.items())}. "
             f"Made by `python -m policies.robustness`: {meta['runs']} runs in {meta['matrix_wall_s']:.0f} s with "
             f"{meta['workers']} workers{_harness_cost(meta)}; how to read it: docs/robustness.md."), ""]
    lines += targets_markdown(summary, policies, baseline) if policies else []
    lines += harness_markdown(harness_pairs)
    lines += summary_markdown(summary)
    with open(os.path.join(out_dir, "robustness.md"), "w") as f:
        f.write("\n".join(lines))


def plot_knobs(summary: list[dict], settings: list[Setting], cfg: Config, png: str) -> None:
    """One column per knob: cross-track (top) and convergence time (bottom) at the knob's edges, one line per
    controller, and nominal at the knob's nominal value. For a physics knob nominal lies on the line; for a camera
    knob it is a hollow marker off the line: nominal observes the true pose, every camera setting the estimate."""
    import matplotlib  # noqa: PLC0415 - heavy, optional (sim extra): only the plot needs it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415 - only after the backend is chosen

    knobs = list(dict.fromkeys(s.knob for s in settings if s.group == "edge"))
    if not knobs:
        return
    fig, axes = plt.subplots(2, len(knobs), figsize=(2.4 * len(knobs) + 0.6, 4.6), squeeze=False)
    by = {(s["controller"], s["setting"]): s for s in summary}
    controllers = list(dict.fromkeys(s["controller"] for s in summary))
    for col, knob in enumerate(knobs):
        x0 = knob_nominal(knob, cfg)
        for i, name in enumerate(controllers):
            colour = f"C{i}"
            nominal = by.get((name, "nominal"))
            edges = [(dict(s.knobs)[knob], by[(name, s.name)]) for s in settings
                     if s.knob == knob and (name, s.name) in by]
            on_line = edges + ([(x0, nominal)] if nominal and knob not in SENSING_KNOBS else [])
            on_line.sort(key=lambda p: p[0])
            for row, key in enumerate(("cross_track_converged_m", "convergence_time_median_s")):
                ys = [np.nan if f[key] is None else f[key] for _, f in on_line]
                axes[row, col].plot([x for x, _ in on_line], ys, "o-", ms=3, lw=1, color=colour, label=name)
                if nominal and knob in SENSING_KNOBS and nominal[key] is not None:
                    axes[row, col].plot([x0], [nominal[key]], "o", ms=5, mfc="none", color=colour)
        axes[0, col].set_title(knob, fontsize=8)
        axes[1, col].set_xlabel(f"{knob} ({KNOBS[knob].unit})", fontsize=7)
        for ax in axes[:, col]:
            ax.axvline(x0, color="0.7", lw=0.8, ls=":")
            ax.tick_params(labelsize=6)
            ax.grid(alpha=0.3)
    axes[0, 0].set_ylabel("cross-track after\nconvergence (m)", fontsize=7)
    axes[1, 0].set_ylabel("convergence time\nmedian (s)", fontsize=7)
    axes[0, 0].legend(fontsize=6, loc="best", title="hollow: nominal, true pose", title_fontsize=5)
    fig.tight_layout()
    fig.savefig(png, dpi=80)
    plt.close(fig)


# ------------------------------------------------------------------------------------- harness subset
def harness_pairs_for(settings: list[Setting], cases: list[Case]) -> list[tuple[Setting, Case]]:
    """A handful of (setting, case) pairs: nominal, the heaviest physics and the slowest noisiest camera, on the
    paper's line and circle (whichever of them are in this matrix)."""
    by_name = {s.name: s for s in settings}
    wanted = [("nominal", "paper_line"), ("physics_hard", "paper_circle"), ("slow_noisy_camera", "paper_line"),
              ("all_hard", "paper_circle")]
    case_by = {c.name: c for c in cases}
    return [(by_name[s], case_by[c]) for s, c in wanted if s in by_name and c in case_by]


def run_harness_case(spec: str, setting: Setting, case: Case, out_dir: str) -> dict:
    """One run of `python -m sim_harness run --json` (a subprocess: the daemon, twins and rendered camera);
    its JSON summary. The run ends at the target like the environment's episode, or at EPISODE_MAX_S."""
    cmd = [sys.executable, "-m", "sim_harness", "run", "--path", case.path,
           "--start=" + ",".join(f"{v:g}" for v in case.start), "--target-distance", f"{case.target_distance_m:g}",
           "--duration", f"{EPISODE_MAX_S:g}", "--out", out_dir, "--json"]
    cmd += ["--controller", "los"] if spec == "los" else ["--controller", "policy", "--policy", os.path.abspath(spec)]
    if setting.knobs:
        cmd += ["--perturb", setting.spec]
    proc = subprocess.run(cmd, check=False, capture_output=True, text=True)  # the daemon's events go to stderr
    if proc.returncode != 0:
        raise RuntimeError(f"harness run failed ({' '.join(cmd)}): {proc.stderr.strip().splitlines()[-1:]}")
    summary = json.loads(proc.stdout)
    return shift_to_follow_start(summary, follow_start_s(summary["run_dir"]))


def follow_start_s(run_dir: str) -> float:
    """When the daemon started following (s of run time): before it, the self-check holds the body still."""
    with open(os.path.join(run_dir, "events.jsonl")) as f:
        for line in f:
            event = json.loads(line)
            if event.get("event") == "state" and event.get("new") == "follow":
                return float(event["t_s"])
    return 0.0


def shift_to_follow_start(summary: dict, t0_s: float) -> dict:
    """The harness's times counted from the start of following, as the environment's are from its reset."""
    out = dict(summary, harness_follow_start_s=t0_s)
    for key in ("convergence_time_s", "duration_s"):
        if out.get(key) is not None:
            out[key] = out[key] - t0_s
    return out


def relative_difference(harness: float | None, env: float | None) -> float | None:
    if harness is None or env is None:
        return None
    return abs(harness - env) / max(abs(env), 1e-9)


def compare_harness(name: str, spec: str, pairs, rows: list[dict]) -> list[dict]:
    """Harness figures next to the environment's for the same controller, setting and case."""
    env_rows = {(r["controller"], r["setting"], r["case"]): r for r in rows}
    out = []
    for setting, case in pairs:
        with tempfile.TemporaryDirectory(prefix="robustness-harness-") as run_root:  # MCAP telemetry: MBs a run
            h = run_harness_case(spec, setting, case, run_root)
        e = env_rows[(name, setting.name, case.name)]
        for figure in TARGET_FIGURES:
            rel = relative_difference(h.get(figure), e.get(figure))
            out.append({"controller": name, "setting": setting.name, "case": case.name, "figure": figure,
                        "harness": h.get(figure), "environment": e.get(figure), "relative_difference": rel,
                        "within_target": rel is not None and rel <= HARNESS_AGREEMENT_MAX,
                        "harness_converged": h.get("converged"), "environment_converged": e.get("converged")})
    return out


# ------------------------------------------------------------------------------------------------- CLI
def parse_controllers(items: list[str] | None) -> dict[str, str]:
    """NAME=SPEC (SPEC 'los', 'los:LOOKAHEAD_M,KP', FILE.onnx or stochastic:RUN_DIR), or NAME alone: randomized, nominal, los, or a
    shipped method (policies/NAME.onnx). Default: the residual on LOS and the randomised policy if they are here,
    the nominal one, LOS."""
    if not items:
        return {n: s for n, s in DEFAULT_SPECS.items() if s == "los" or os.path.exists(s)}
    out = {}
    for item in items:
        name, sep, spec = item.partition("=")
        if not name:
            raise InputError(f"--controller: expected NAME[=SPEC], got {item!r}")
        spec = spec if sep else DEFAULT_SPECS.get(name, os.path.join(POLICIES_DIR, f"{name}.onnx"))
        if spec != "los" and not spec.startswith(("stochastic:", "los:")) and not os.path.exists(spec):
            raise InputError(f"--controller {item}: no such policy file {spec}")
        out[name] = spec
    return out


def parse_knob_names(text: str | None) -> list[str] | None:
    if not text:
        return None
    names = [n.strip() for n in text.split(",") if n.strip()]
    unknown = [n for n in names if n not in KNOBS]
    if unknown:
        raise InputError(f"--knobs: unknown knob {unknown[0]!r} (expected one of {', '.join(KNOBS)})")
    return names


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="python -m policies.robustness", description=__doc__.split("\n")[0],
                      formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    p.add_argument("--controller", action="append", metavar="NAME[=SPEC]",
                   help="NAME=FILE.onnx, NAME=los, or randomized | nominal | los | a shipped method; repeat "
                        "(default: randomized if policies/hierarchical_randomized.onnx exists, nominal, los)")
    p.add_argument("--suite", choices=["full", "short", "tiny"], default="full",
                   help="full: the evaluation suite (policies.evaluate); short: 1 of each kind + the paper's runs")
    p.add_argument("--knobs", metavar="K[,K...]", help="only these knobs (default: every knob sim.randomization "
                                                        "gives a range)")
    p.add_argument("--no-combined", action="store_true", help="leave out the combined settings")
    p.add_argument("--workers", type=positive_int, default=2, help="processes running settings in parallel (default 2)")
    p.add_argument("--harness-subset", action="store_true",
                   help="also run a few (setting, case) pairs through the full harness (~1 min of wall time each)")
    p.add_argument("--out", default=OUT_DIR, help=f"report directory (default {os.path.relpath(OUT_DIR)})")
    p.add_argument("--no-plots", action="store_true")
    return p


def main(argv=None) -> dict:
    p = build_parser()
    args = p.parse_args(argv)
    cfg = eval_config(load_harness_config())
    try:
        controllers = parse_controllers(args.controller)
        names = parse_knob_names(args.knobs)
        for name, spec in controllers.items():  # a corrupt policy fails here, not inside a worker minutes later
            load_controller(name, spec, cfg)
        output_dir(args.out, "--out")
    except InputError as e:
        p.exit(EXIT_INPUT, f"{p.prog}: error: {' '.join(str(e).split())}\n")
    cases = suite_of(args.suite, cfg)
    settings = make_settings(cfg, names, combined=not args.no_combined)
    wall0 = time.perf_counter()
    rows = run_matrix(controllers, settings, cases, cfg, args.workers)
    summary = summarise(rows, settings)
    meta = {"matrix_wall_s": time.perf_counter() - wall0, "workers": args.workers, "runs": len(rows)}
    harness_pairs = []
    if args.harness_subset:
        wall0 = time.perf_counter()
        name, spec = next(iter(controllers.items()))  # the first controller: the randomised policy by default
        harness_pairs = compare_harness(name, spec, harness_pairs_for(settings, cases), rows)
        meta["harness_wall_s"] = time.perf_counter() - wall0
    write_report(args.out, rows, summary, controllers, settings, cases, harness_pairs, meta)
    if not args.no_plots:
        plot_knobs(summary, settings, cfg, os.path.join(args.out, "robustness.png"))
    print(f"{len(rows)} runs ({len(controllers)} controllers × {len(settings)} settings × {len(cases)} cases) in "
          f"{meta['matrix_wall_s']:.0f} s → {args.out}/robustness.md")
    return {"rows": rows, "summary": summary, "harness_subset": harness_pairs, **meta}


if __name__ == "__main__":
    main()

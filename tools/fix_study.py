"""The fix and prediction figures of harness runs (docs/localization.md, "Keeping the boards"): the unchanged
daemon in the harness, watched tick by tick against the harness's truth.

    .venv/bin/python tools/fix_study.py circle8 --controller los --out build/study/circle8_los.json
    .venv/bin/python tools/fix_study.py hard --controller policy          # the evaluation suite's hard starts
    .venv/bin/python tools/fix_study.py gaps --controller los             # 2 s blackouts, ages up to 2 s
    .venv/bin/python tools/fix_study.py freeze --controller los           # camera freezes, the pan on the board
    .venv/bin/python tools/fix_study.py soak --controller los             # 10 minutes at real time

Figures of each run (the harness's truth; a "fix" is a pose the daemon accepted):
- fix_fresh_frac: the fraction of FOLLOW time with a fix no older than localization.fix_slow_after_s;
- stops, stops_with_board_in_reach, stops_per_100m: FOLLOW → ACQUIRE (no fix for fix_stop_after_s), and how
  many came while a board was within the pan's reach of the true head (PanAim's rule), per 100 m driven;
- fixes, fixes_off_10cm / 20cm, fix_err_p50/p95/max_m: the accepted fixes against the true head at the frame's
  exposure; refused (held back by the gate) when the daemon reports them;
- predict_err: the daemon's head estimate against the truth on ticks without a new fix, by the age of the
  last fix (0.25, 0.5, 1, 2 s ± one tick): position median / p95 (m), yaw median / p95 (rad), samples;
- freeze runs: for each blackout, how long the followed board stayed in the true camera's view, and how long
  any board did.
Not run by the tests (minutes per run); its figures are in docs/localization.md.

    .venv/bin/python tools/fix_study.py table A.json B.json --plot docs/img/fix_study_predict.png

prints the doc's table rows of the given outputs (one row per run) and plots the prediction error by age.
"""
from __future__ import annotations

import argparse
import bisect
import json
import math
import os
import sys

import numpy as np

from firmware_py.angles import wrap_angle
from firmware_py.config import load_config, with_changes
from firmware_py.devices.maestro import joint_bus as maestro_bus
from sim_harness.harness import DEFAULT_CONFIG, Harness, with_overrides

AGES_S = (0.25, 0.5, 1.0, 2.0)
AGE_BIN_S = 0.021  # ± one tick (and a little) around each age
CIRCLE = {"path": "circle:r=2", "start": [-0.25, 2.0, 3.1416]}
LAP_S = 55.0  # one lap of the r = 2 circle at ~0.23 m/s, 8 laps: the 440 s


def estimate(daemon, t: float):
    """(xy, yaw, age of the last fix) the daemon holds at t; xy None before the first fix."""
    head = daemon.head
    pose = head.pose_at(t)
    if pose is None:
        return None, None, math.inf
    return np.array([pose.x_m, pose.y_m]), pose.yaw_rad, head.age_s(t)


def refused_count(daemon) -> int | None:
    return daemon.loc.gate.held_back


class Watch:
    """Per tick: truth, estimate, fix age; per fix: its error; boards in reach and in the true view."""

    def __init__(self, harness: Harness):
        d = harness.daemon
        self.pan = d.loc.pan
        self.slow_s = harness.cfg.localization.fix_slow_after_s
        k = getattr(d.loc, "localizer", d.loc).intrinsics  # the worker holds the localiser (issue 24)
        self.half_fov = math.atan2(k.width / 2.0, k.fx)
        self.centres, self.beta = self.pan.boards.centre_xy_m, self.pan.boards.beta_rad
        self.ids = [int(i) for i in self.pan.boards.ids]
        self.rows: list[tuple] = []  # t, x, y, yaw, est x, est y, est yaw, age, state, reach, in_view, followed_in_view
        self.truth_t: list[float] = []
        self.truth_pose: list[tuple[float, float, float]] = []
        self.fix_err: list[tuple[float, float, int]] = []  # (t, |error| m, tags used)

    def in_view(self, xy, cam_yaw: float) -> np.ndarray:
        """[M] bool: the board's centre within the true camera's view, facing it, within 5 m."""
        delta = self.centres - xy
        rng = np.hypot(delta[:, 0], delta[:, 1])
        bearing = np.arctan2(delta[:, 1], delta[:, 0])
        rel = np.abs(np.vectorize(wrap_angle)(bearing - cam_yaw))
        facing = np.abs(np.vectorize(wrap_angle)(bearing - self.beta)) < math.radians(75.0)
        return (rel <= self.half_fov - 0.12 / np.maximum(rng, 0.1)) & facing & (rng <= self.pan.max_range_m)

    def reachable(self, xy, yaw: float) -> bool:
        """A board keepable from the true head pose (PanAim's rule: board_view's, less the switch margin)."""
        return bool(self.pan.keepable(xy, yaw).any())

    def truth_at(self, t: float):
        i = bisect.bisect_left(self.truth_t, t - 1e-9)
        i = min(max(i, 0), len(self.truth_t) - 1)
        return self.truth_pose[i]

    def __call__(self, h: Harness) -> None:
        tr, d = h.truth, h.daemon
        t, (x, y), yaw, pan = tr.t_s[-2], tr.xy[-2], tr.yaw[-2], tr.pan_rad[-2]
        self.truth_t.append(t)
        self.truth_pose.append((x, y, yaw))
        xy = np.array([x, y])
        est, est_yaw, age = estimate(d, t)
        view = self.in_view(xy, yaw + pan)
        followed = d.loc.pan.followed_id
        fv = bool(followed is not None and view[self.ids.index(followed)]) if followed in self.ids else False
        self.rows.append((t, x, y, yaw, *(est if est is not None else (np.nan, np.nan)),
                          np.nan if est_yaw is None else est_yaw, age, d.sm.state.value,
                          self.reachable(xy, yaw), bool(view.any()), fv))
        if d.new_fix and d.fix is not None:
            tx, ty, _ = self.truth_at(d.fix.stamp_s)
            self.fix_err.append((t, math.hypot(d.fix.x_m - tx, d.fix.y_m - ty), len(d.fix.marker_ids)))


def pct(values, q):
    return None if len(values) == 0 else float(np.percentile(values, q))


def predict_figures(rows) -> dict:
    out = {}
    age = np.array([r[7] for r in rows])
    pos = np.array([math.hypot(r[1] - r[4], r[2] - r[5]) for r in rows])
    yaw = np.array([abs(wrap_angle(r[3] - r[6])) if not math.isnan(r[6]) else np.nan for r in rows])
    for a in AGES_S:
        sel = (np.abs(age - a) <= AGE_BIN_S) & np.isfinite(pos)
        out[f"{a:g}s"] = {"n": int(sel.sum()), "pos_p50_m": pct(pos[sel], 50), "pos_p95_m": pct(pos[sel], 95),
                          "yaw_p50_rad": pct(yaw[sel], 50), "yaw_p95_rad": pct(yaw[sel], 95)}
    between = (age > 0.0) & (age <= 2.0) & np.isfinite(yaw)
    out["between_fixes"] = {"n": int(between.sum()), "yaw_mean_rad": float(np.mean(yaw[between])) if between.any() else None,
                            "yaw_p95_rad": pct(yaw[between], 95), "pos_mean_m": float(np.mean(pos[between]))
                            if between.any() else None}
    return out


def stop_figures(daemon, rows) -> dict:
    t = np.array([r[0] for r in rows])
    stops = [tr for tr in daemon.sm.history if tr.old.value == "follow" and tr.new.value == "acquire"]
    in_reach = 0
    for s in stops:
        i = min(int(np.searchsorted(t, s.t_s)), len(rows) - 1)
        in_reach += bool(rows[i][9])
    xy = np.array([(r[1], r[2]) for r in rows])[::50]
    dist = float(np.sum(np.hypot(*np.diff(xy, axis=0).T))) if len(xy) > 1 else 0.0
    return {"distance_m": dist, "stops": len(stops), "stops_with_board_in_reach": in_reach,
            "stops_per_100m": 100.0 * len(stops) / dist if dist > 0 else None,
            "stop_times_s": [round(s.t_s, 2) for s in stops]}


def fix_figures(watch: Watch, daemon) -> dict:
    err = np.array([e for _, e, _ in watch.fix_err])
    off = [(round(t, 2), round(e, 3), n) for t, e, n in watch.fix_err if e > 0.10]
    return {"fixes": len(err), "fixes_off_10cm": int((err > 0.10).sum()), "fixes_off_20cm": int((err > 0.20).sum()),
            "fix_err_p50_m": pct(err, 50), "fix_err_p95_m": pct(err, 95),
            "fix_err_max_m": float(err.max()) if len(err) else None, "off_10cm": off[:40],
            "held_back": refused_count(daemon)}


def freeze_figures(rows, windows) -> list[dict]:
    t = np.array([r[0] for r in rows])
    out = []
    for t0, t1 in windows:
        sel = (t >= t0) & (t < t1)
        picked = [r for r, keep in zip(rows, sel) if keep]
        ts, followed, anyv = t[sel], [r[11] for r in picked], [r[10] for r in picked]
        lost_f = next((ts[i] - t0 for i, v in enumerate(followed) if not v), t1 - t0)
        lost_a = next((ts[i] - t0 for i, v in enumerate(anyv) if not v), t1 - t0)
        out.append({"t_s": t0, "followed_in_view_s": round(float(lost_f), 3), "any_in_view_s": round(float(lost_a), 3)})
    return out


def patient_links(cfg):
    """Lock-step: the twins answer in simulated time, but a loaded machine can hold a pty write or reply past
    the drivers' wall-clock timeouts (seen here at a load average of 18 on 2 cores: the joint bus "lost" for
    0.1 s, RECOVER, 2 s of straightening); the study raises them, so it measures the localisation, not the
    load. Real-time runs (the soak) keep the robot's."""
    if not getattr(maestro_bus.MaestroJointBus.__init__, "patient", False):
        _init = maestro_bus.MaestroJointBus.__init__

        def init(self, *args, **kwargs):
            kwargs.setdefault("write_timeout_s", 2.0)
            _init(self, *args, **kwargs)
        init.patient = True
        maestro_bus.MaestroJointBus.__init__ = init
    return with_changes(cfg, {"devices.pan.timeout_s": 2.0, "devices.joints.timeout_s": 2.0}, "fix_study")


def run_one(cfg, realtime: bool = False, windows=()) -> dict:
    if not realtime:
        cfg = patient_links(cfg)
    h = Harness(cfg, DEFAULT_CONFIG, None, False, sys.stderr, realtime=realtime)
    watch = Watch(h)
    run = h.run(on_tick=watch)
    fresh = [r for r in watch.rows if r[8] == "follow"]
    s = run.summary
    out = {"path": cfg.task.path, "start": list(cfg.harness.start), "controller": cfg.controller.kind,
           "duration_s": s["duration_s"], "final_state": s["final_state"], "converged": s["converged"],
           "convergence_time_s": s["convergence_time_s"],
           "cross_track_mean_m": s["cross_track_mean_m"], "cross_track_p95_m": s["cross_track_p95_m"],
           "localization_error_mean_m": s["localization_error_mean_m"],
           "marker_visible_frac": s["marker_visible_frac"], "reached_target": s.get("reached_target"),
           "time_to_target_s": s.get("time_to_target_s"), "wall_s": run.wall_s,
           "recoveries": s["daemon"]["recoveries"], "gyro": getattr(run.daemon.head, "has_gyro", False),
           "fix_fresh_frac": float(np.mean([r[7] <= watch.slow_s for r in fresh])) if fresh else None,
           **stop_figures(run.daemon, watch.rows), **fix_figures(watch, run.daemon),
           "predict_err": predict_figures(watch.rows)}
    if windows:
        out["freezes"] = freeze_figures(watch.rows, windows)
    return out


def base_config(args, **overrides):
    cfg = with_overrides(load_config(DEFAULT_CONFIG), controller=args.controller, perturb=args.perturb or None,
                         **overrides)
    changes = dict(kv.split("=", 1) for kv in args.set)
    changes = {k: yaml_value(v) for k, v in changes.items()}
    if args.gyro_hz is not None:
        changes["devices.camera.gyro_hz"] = args.gyro_hz
    return with_changes(cfg, changes, "fix_study --set") if changes else cfg


def yaml_value(text: str):
    import yaml  # noqa: PLC0415 - only for --set

    value = yaml.safe_load(text)
    # YAML 1.1 reads off/on/yes/no as booleans: `localization.gyro_filter=off` means the word
    return text if isinstance(value, bool) and text.strip().lower() not in ("true", "false") else value


def blackout_spec(kind: str, t0: float, every_s: float, length_s: float, n: int) -> tuple[str, list]:
    windows = [(t0 + i * every_s, t0 + i * every_s + length_s) for i in range(n)]
    return ";".join(f"{kind}:t={a:g}-{b:g}" for a, b in windows), windows


def run_set(args) -> list[dict]:
    if args.runset == "circle8":
        return [run_one(base_config(args, **CIRCLE, duration=8 * LAP_S, target_distance=1e5))]
    if args.runset == "sim":
        return [run_one(base_config(args, **CIRCLE, duration=70, target_distance=12.2))]
    if args.runset == "soak":
        return [run_one(base_config(args, **CIRCLE, duration=600, target_distance=1e5), realtime=True)]
    if args.runset == "hard":
        return [run_one(base_config(args, path=c.path, start=list(c.start), duration=80.0,
                                    target_distance=c.target_distance_m))
                for i, c in enumerate(hard_cases()) if not args.cases or i in args.cases]
    if args.runset == "gaps":  # every marker hidden for 2 s every 12 s; the stop rule moved past 2 s to see 2 s
        spec, _ = blackout_spec("marker_occlusion", 12.0, 12.0, 2.05, 9)
        cfg = base_config(args, **CIRCLE, duration=120.0, target_distance=1e5, faults=spec)
        return [run_one(with_changes(cfg, {"localization.fix_stop_after_s": 2.5}, "fix_study gaps"))]
    if args.runset == "freeze":  # the camera frozen for 6 s every 20 s; the stop rule moved to 8 s
        spec, windows = blackout_spec("camera_freeze", 12.0, 20.0, 6.0, 5)
        cfg = base_config(args, **CIRCLE, duration=112.0, target_distance=1e5, faults=spec)
        cfg = with_changes(cfg, {"localization.fix_stop_after_s": 8.0}, "fix_study freeze")
        return [run_one(cfg, windows=windows)]
    raise SystemExit(f"fix_study: unknown run set {args.runset!r}")


def hard_cases():
    from policies.suite import make_suite  # noqa: PLC0415 - the suite's cases (policies sits above)

    return [c for c in make_suite(load_config(DEFAULT_CONFIG)) if c.group == "hard"]


def _runs(name: str) -> list[dict]:
    with open(name) as fh:
        return json.load(fh)


def _f(v, scale: float = 1.0, digits: int = 1) -> str:
    return "—" if v is None else f"{v * scale:.{digits}f}"


def _age_cell(err: dict) -> str:
    if not err["n"]:
        return "—"
    return f"{_f(err['pos_p50_m'], 100)} cm / {_f(err['yaw_p50_rad'], 180 / math.pi, 2)}° (n {err['n']})"


def table_rows(files: list[str]) -> list[str]:
    """One markdown row per run of the given outputs: fix fraction, stops, fixes off, prediction error by age."""
    head = ("| run | gyro | fix fresh | stops (in reach) / 100 m | fixes > 10 cm / all | "
            + " | ".join(f"pos p50 / yaw p50 at {a:g} s" for a in AGES_S) + " |")
    out = [head, "|" + "---|" * (5 + len(AGES_S))]
    for name in files:
        for r in _runs(name):
            pe = r["predict_err"]
            ages = " | ".join(_age_cell(pe[f"{a:g}s"]) for a in AGES_S)
            out.append(f"| {os.path.basename(name)} {r['path']} | {'on' if r['gyro'] else 'off'} | "
                       f"{_f(r['fix_fresh_frac'], 100)} % | {r['stops']} ({r['stops_with_board_in_reach']}) / "
                       f"{_f(r['stops_per_100m'], 1, 2)} | {r['fixes_off_10cm']} / {r['fixes']} "
                       f"(max {_f(r['fix_err_max_m'], 100)} cm) | {ages} |")
    return out


def plot_predict(files: list[str], png: str) -> None:
    import matplotlib  # noqa: PLC0415 - only for the plot

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    fig, (ax_pos, ax_yaw) = plt.subplots(1, 2, figsize=(9, 3.5))
    for name in files:
        for r in _runs(name):
            pe = r["predict_err"]
            ok = [a for a in AGES_S if pe[f"{a:g}s"]["n"]]
            label = f"{os.path.splitext(os.path.basename(name))[0]}"
            ax_pos.plot(ok, [100 * pe[f"{a:g}s"]["pos_p50_m"] for a in ok], "o-", label=label)
            ax_yaw.plot(ok, [math.degrees(pe[f"{a:g}s"]["yaw_p50_rad"]) for a in ok], "o-", label=label)
    ax_pos.set(xlabel="time since the last fix (s)", ylabel="head position error, median (cm)")
    ax_yaw.set(xlabel="time since the last fix (s)", ylabel="head yaw error, median (°)")
    ax_pos.axhline(5.0, color="grey", lw=0.8, ls="--")
    ax_pos.legend(fontsize=7)
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(png)), exist_ok=True)
    fig.savefig(png, dpi=110)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["table"]:
        t = argparse.ArgumentParser(prog="fix_study.py table", description="the doc's table of study outputs")
        t.add_argument("files", nargs="+")
        t.add_argument("--plot", help="PNG of the prediction error by age")
        targs = t.parse_args(argv[1:])
        print("\n".join(table_rows(targs.files)))
        if targs.plot:
            plot_predict(targs.files, targs.plot)
        return 0
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("runset", choices=["circle8", "sim", "soak", "hard", "gaps", "freeze", "table"],
                   help="a run set, or `table FILE...` (see the module docstring)")
    p.add_argument("--controller", choices=["los", "policy"], default="los")
    p.add_argument("--perturb", default="", help="sim_harness run --perturb")
    p.add_argument("--gyro-hz", type=int, choices=[0, 200, 400], help="devices.camera.gyro_hz")
    p.add_argument("--cases", type=lambda v: [int(i) for i in v.split(",")], default=[],
                   help="hard: only these of the suite's hard starts (indices, e.g. 2,5,8)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="a config change")
    p.add_argument("--out", help="JSON file (default: stdout)")
    args = p.parse_args(argv)
    rows = run_set(args)
    text = json.dumps(rows, indent=1)
    if args.out:
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        with open(args.out, "w") as fh:
            fh.write(text)
    else:
        print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())

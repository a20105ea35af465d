"""Every controller in the plane (time to target, cross-track after convergence), on the suite and the held-out set.

    python -m policies.pareto --learned residual_los=policies/runs/sweep28/residual \\
        --learned hierarchical=policies/runs/sweep28/shipped        # → policies/reports/pareto/

Controllers: every LOS setting of docs/baselines.md's grid (one point each), and every seed of each learned
method (`--learned LABEL=DIR[@FILE]`: that method's runs with a policy.onnx, or FILE, in a sweep or a folder
of run directories, LABEL = METHOD or METHOD+TAG, e.g. `residual_los+selected=DIR@selected.onnx` for the
checkpoints policies.select chose; shown as mean ± sd
over the seeds). Suites: `full` (the evaluation suite, the one everything is tuned and selected on) and
`heldout` (drawn from policies.suite.HELD_OUT_SEED, never selected on, plus issue 28's starts), reported
apart. Per suite, per path kind and over the hard starts: median time to target and mean cross-track after
convergence. The tuned LOS is the grid's setting with the best cross-track on the suite (mean of the three
kinds' means) among those converging and reaching the target on every run; the issue's targets are checked
against it (docs/training.md, the residual).

Writes --out: pareto_runs.csv and pareto_rows.json (one row per suite × controller × case; `--reuse` keeps them
and runs only what is missing), pareto.json (summaries, the per-method spread, the tuned LOS, the targets),
pareto.md and pareto.png. `--harness NAME=SPEC` also runs the hard starts through the full harness.
"""
from __future__ import annotations

import csv
import os
import sys
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from firmware_py import strict_json
from policies.cli_checks import (
    InputError,
    OneLineParser,
    exits_on_input_error,
    output_dir,
    positive_int,
    read_json,
)
from policies.common import REPORTS_DIR, load_harness_config
from policies.curves import find_runs
from policies.eval_report import COLOURS, LABELS, summarise
from policies.eval_report import fmt as _fmt
from policies.evaluate import evaluate
from policies.suite import suite_of

# docs/baselines.md's grid (Δ m, k_p); (1.0, 0.2) is the textbook law
LOS_GRID = ((0.15, 0.25), (0.2, 0.25), (0.2, 0.2), (0.2, 0.3), (0.25, 0.25), (0.3, 0.2), (0.3, 0.25),
            (0.3, 0.35), (0.4, 0.25), (0.5, 0.25), (0.5, 0.35), (1.0, 0.2))
TAGS = ("line", "sine", "circle", "hard")
SUITE_NAMES = {"full": "suite (selected on)", "heldout": "held-out set", "short": "short suite", "tiny": "tiny suite"}
SPREAD_KEYS = ("converged_frac", "success_frac", "cross_track_mean_m", "convergence_time_median_s",
               "time_to_target_median_s", "board_visible_frac", "board_visible_frac_min", "head_swing_p95_rad",
               "speed_mean_m_s") + tuple(f"cross_track_mean_{t}_m" for t in TAGS) \
    + tuple(f"time_to_target_median_{t}_s" for t in TAGS)


def los_name(lookahead_m: float, kp: float) -> str:
    return f"los_d{lookahead_m:g}_kp{kp:g}"


def _shipped_file(item: str, label: str, onnx: str) -> dict[str, tuple[str, int, str]]:
    """`LABEL=FILE.onnx`: one exported policy (a shipped one whose run directories are gone), its seed and
    method from the card beside it."""
    card = read_json(os.path.splitext(onnx)[0] + ".json", "the model card policies.export writes beside the ONNX")
    if card.get("method") != label.split("+")[0] or not isinstance(card.get("training", {}).get("seed"), int):
        raise InputError(f"--learned {item!r}: expected a model card of method {label.split('+')[0]} with "
                         f"training.seed, got method {card.get('method')!r}")
    return {f"{label}#s{card['training']['seed']}": (label, card["training"]["seed"], onnx)}


def learned_controllers(items: list[str]) -> dict[str, tuple[str, int, str]]:
    """{controller name: (label, seed, onnx)} from `LABEL=DIR[@FILE]` items: DIR's runs of the method LABEL
    names (LABEL is METHOD or METHOD+TAG, e.g. residual_los+selected), each run's FILE (default policy.onnx);
    or `LABEL=FILE.onnx`, one exported policy with its card (e.g. the shipped policies/hierarchical.onnx)."""
    out = {}
    for item in items:
        label, sep, where = item.partition("=")
        directory, _, file_name = where.partition("@")
        method = label.split("+")[0]
        if sep and directory.endswith(".onnx") and os.path.isfile(directory):
            out |= _shipped_file(item, label, directory)
            continue
        if not sep or not os.path.isdir(directory):
            raise InputError(f"--learned {item!r}: expected LABEL=DIR[@FILE] with DIR a sweep or a folder of runs")
        runs = [r for r in find_runs(directory)
                if r["method"] == method and os.path.exists(os.path.join(r["dir"], file_name or "policy.onnx"))]
        if not runs:
            raise InputError(f"--learned {item!r}: no run of {method} with a {file_name or 'policy.onnx'} under "
                             f"{directory}")
        for r in runs:
            out[f"{label}#s{r['seed']}"] = (label, int(r["seed"]), os.path.join(r["dir"], file_name or "policy.onnx"))
    return out


def _evaluate_one(job: tuple[str, str, str]) -> list[dict]:
    """(suite, controller name, spec) → its rows (a worker process)."""
    suite, name, spec = job
    cfg = load_harness_config()
    rows, _ = evaluate({name: spec}, suite_of(suite, cfg), cfg)
    return [{"suite": suite, **r} for r in rows]


def reused_rows(out: str, specs: dict[str, str], suites: list[str]) -> list[dict]:
    """The rows of an earlier run (pareto_rows.json in --out) of the controllers and suites asked for now."""
    path = os.path.join(out, "pareto_rows.json")
    if not os.path.exists(path):
        return []
    rows = read_json(path, "the pareto_rows.json policies.pareto writes")
    if not isinstance(rows, list):
        raise InputError(f"{path}: expected a list of runs (the pareto_rows.json policies.pareto writes)")
    return [r for r in rows if r.get("suite") in suites and r.get("controller") in specs]


def reused_harness(out: str) -> list[dict]:
    """The harness rows of an earlier run (pareto.json in --out)."""
    path = os.path.join(out, "pareto.json")
    return (read_json(path, "the pareto.json policies.pareto writes").get("harness") or []) if os.path.exists(path) else []


def run_all(specs: dict[str, str], suites: list[str], workers: int, skip=frozenset()) -> list[dict]:
    jobs = [(suite, name, spec) for suite in suites for name, spec in specs.items() if (suite, name) not in skip]
    if workers <= 1:
        parts = [_evaluate_one(j) for j in jobs]
    else:
        with ProcessPoolExecutor(workers) as pool:
            parts = list(pool.map(_evaluate_one, jobs))
    return [row for part in parts for row in part]


def spread(per_seed: list[dict]) -> dict:
    """Mean and sample standard deviation over seeds of each summary figure."""
    out = {}
    for k in SPREAD_KEYS:
        v = np.array([s[k] for s in per_seed if s.get(k) is not None], dtype=float)
        if v.size:
            out[k] = {"mean": float(v.mean()), "std": float(v.std(ddof=1)) if v.size > 1 else 0.0, "n": int(v.size)}
    return out


def tuned_los(summaries: dict[str, dict]) -> str | None:
    """The grid setting with the best cross-track on the suite among those that converge and reach everywhere."""
    grid = [los_name(*g) for g in LOS_GRID]
    ok = [n for n in grid if n in summaries and summaries[n]["converged_frac"] >= 1.0 and summaries[n]["success_frac"] >= 1.0]
    kinds = lambda s: np.mean([s[f"cross_track_mean_{k}_m"] for k in ("line", "sine", "circle")])
    return min(ok, key=lambda n: kinds(summaries[n])) if ok else None


# ------------------------------------------------------------------------------------------------- targets
def _by_case(rows: list[dict], suite: str, controller: str) -> dict[str, dict]:
    return {r["case"]: r for r in rows if r["suite"] == suite and r["controller"] == controller}


def _target(name: str, measured: str, ok: bool) -> dict:
    return {"target": name, "measured": measured, "met": bool(ok)}


def method_targets(method: str, suite: str, rows: list[dict], seeds: list[dict], los: dict, los_name_: str) -> list[dict]:
    """Issue 28's targets for one learned method (every seed's summary) against the tuned LOS on one suite."""
    sp = spread(seeds)
    mean = lambda k: sp[k]["mean"] if k in sp else None
    out = [_target("converges and reaches the target on 100 % of runs (every seed)",
                   ", ".join(f"s{s['seed']}: {s['converged_frac']:.0%} / {s['success_frac']:.0%}" for s in seeds),
                   all(s["converged_frac"] >= 1.0 and s["success_frac"] >= 1.0 for s in seeds))]
    base = _by_case(rows, suite, los_name_)
    worst = min((r["board_visible_frac"] - base[c]["board_visible_frac"], c, s["controller"])
                for s in seeds for c, r in _by_case(rows, suite, s["controller"]).items())
    out.append(_target("boards in view ≥ tuned LOS's − 0.05 on every case (every seed)",
                       f"worst {worst[0]:+.3f} ({worst[2]}, {worst[1]}); mean {_fmt(mean('board_visible_frac'))} vs "
                       f"{_fmt(los['board_visible_frac'])}", worst[0] >= -0.05))
    ratios = {k: (mean(f"cross_track_mean_{k}_m") or np.inf) / los[f"cross_track_mean_{k}_m"] for k in TAGS[:3]}
    out.append(_target("cross-track after convergence ≤ 1.05 × tuned LOS's on every path kind (seed mean)",
                       ", ".join(f"{k} {_fmt(mean(f'cross_track_mean_{k}_m'))} vs {_fmt(los[f'cross_track_mean_{k}_m'])} m "
                                 f"({ratios[k]:.2f})" for k in TAGS[:3]), all(v <= 1.05 for v in ratios.values())))
    t, lt = mean("time_to_target_median_s"), los["time_to_target_median_s"]
    out.append(_target("time to target ≤ 0.9 × tuned LOS's (median)",
                       f"{_fmt(t, 1)} vs {_fmt(lt, 1)} s ({_fmt(t / lt if t and lt else None, 2)})",
                       t is not None and lt is not None and t <= 0.9 * lt))
    c, lc = mean("convergence_time_median_s"), los["convergence_time_median_s"]
    out.append(_target("convergence time ≤ tuned LOS's (median)", f"{_fmt(c, 1)} vs {_fmt(lc, 1)} s",
                       c is not None and lc is not None and c <= lc))
    return [{"method": method, "suite": suite, **t} for t in out]


def assemble(rows: list[dict], learned: dict[str, tuple[str, int, str]], suites: list[str]) -> dict:
    """Summaries per suite and controller, the learned methods' spread over seeds, the tuned LOS, the targets."""
    summaries = {suite: {s["controller"]: s for s in summarise([r for r in rows if r["suite"] == suite])}
                 for suite in suites}
    base = summaries.get("full") or summaries[suites[0]]
    tuned = tuned_los(base)
    methods = sorted({m for m, _, _ in learned.values()})
    per_method, targets = {}, []
    for suite in suites:
        for method in methods:
            seeds = [{"seed": seed, **summaries[suite][name]} for name, (m, seed, _) in learned.items()
                     if m == method and name in summaries[suite]]
            per_method.setdefault(method, {})[suite] = {"seeds": seeds, "spread": spread(seeds)}
            if tuned and seeds:
                targets += method_targets(method, suite, rows, seeds, summaries[suite][tuned], tuned)
    return {"summaries": summaries, "methods": per_method, "tuned_los": tuned, "targets": targets,
            "los_grid": [{"name": los_name(*g), "lookahead_m": g[0], "kp": g[1]} for g in LOS_GRID]}


# -------------------------------------------------------------------------------------------------- output
def _cm(v) -> str:
    return "–" if v is None else f"{100 * v:.1f}"


def _pm(sp: dict, key: str, scale: float = 1.0, digits: int = 1) -> str:
    if key not in sp:
        return "–"
    return f"{scale * sp[key]['mean']:.{digits}f} ± {scale * sp[key]['std']:.{digits}f}"


def _grid_row(name: str, s: dict, tuned: str | None) -> str:
    label = f"**{name} (tuned)**" if name == tuned else name
    return (f"| {label} | 1 | {s['converged_frac']:.0%} | {s['success_frac']:.0%} | "
            + " / ".join(_fmt(s.get(f"time_to_target_median_{t}_s"), 1) for t in TAGS) + " | "
            + " / ".join(_cm(s.get(f"cross_track_mean_{t}_m")) for t in TAGS) + " | "
            + f"{_fmt(s['convergence_time_median_s'], 1)} | {_fmt(s['board_visible_frac'], 3)} "
            f"(min {_fmt(s['board_visible_frac_min'], 3)}) |")


def _method_row(method: str, entry: dict) -> str:
    sp, n = entry["spread"], len(entry["seeds"])
    return (f"| {LABELS.get(method, method)} | {n} | {_pm(sp, 'converged_frac', 100, 0)} % | "
            f"{_pm(sp, 'success_frac', 100, 0)} % | "
            + " / ".join(_pm(sp, f"time_to_target_median_{t}_s") for t in TAGS) + " | "
            + " / ".join(_pm(sp, f"cross_track_mean_{t}_m", 100) for t in TAGS) + " | "
            + f"{_pm(sp, 'convergence_time_median_s')} | {_pm(sp, 'board_visible_frac', 1, 3)} "
            f"(min {_pm(sp, 'board_visible_frac_min', 1, 3)}) |")


def _new_runs(meta: dict) -> str:
    reused = meta.get("reused_runs", 0)
    return f"{meta['runs'] - reused} of them run now, {reused} kept from earlier (--reuse)," if reused else "all"


def markdown(result: dict, meta: dict) -> str:
    tuned = result["tuned_los"]
    lines = ["# Every controller in the plane: time to target and cross-track after convergence", "",
             (f"Generated by `python -m policies.pareto` ({meta['runs']} runs; {_new_runs(meta)} in "
             f"{meta['wall_s'] / 60:.0f} min on {meta['workers']} workers; the machine's load: {meta['load']}). "
             "Learned methods: mean ± sd over seeds; "
             "every LOS setting of docs/baselines.md's grid is a row. Cross-track in cm, times in s; columns "
             "line / sine / circle / hard starts. Boards in view: the fraction of a run's samples with a board "
             "the pan can keep (firmware_py/localization/board_view.py), mean over runs (and the worst run)."), "",
             (f"Tuned LOS (best cross-track on the suite among the settings converging and reaching everywhere): "
             f"**{tuned}**."), "", "![pareto](pareto.png)", "", "## Targets (issue 28)", "",
             "| method | suite | target | measured | met |", "|---|---|---|---|---|"]
    for t in result["targets"]:
        lines.append(f"| {LABELS.get(t['method'], t['method'])} | {SUITE_NAMES.get(t['suite'], t['suite'])} | "
                     f"{t['target']} | {t['measured']} | {'yes' if t['met'] else '**no**'} |")
    for suite, summ in result["summaries"].items():
        lines += ["", f"## {SUITE_NAMES.get(suite, suite)}: {next(iter(summ.values()))['runs']} runs per controller",
                  "", ("| controller | seeds | converged | reached | time to target median | cross-track after "
                       "convergence (cm) | convergence median | boards in view |"), "|---|---|---|---|---|---|---|---|"]
        for method, entry in result["methods"].items():
            if entry.get(suite, {}).get("seeds"):
                lines.append(_method_row(method, entry[suite]))
        lines += [_grid_row(g["name"], summ[g["name"]], tuned) for g in result["los_grid"] if g["name"] in summ]
    return "\n".join(lines) + "\n"


def plot(result: dict, png: str) -> None:
    """One row per suite, one panel per path kind and the hard starts: LOS's grid as grey points (the tuned
    one a green star), each learned method's seeds as mean ± sd in both directions."""
    import matplotlib  # noqa: PLC0415 - heavy, optional (sim extra): only the plot needs it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415 - only after the backend is chosen

    suites = list(result["summaries"])
    fig, axes = plt.subplots(len(suites), len(TAGS), figsize=(3.6 * len(TAGS), 3.3 * len(suites)), squeeze=False)
    for row, suite in enumerate(suites):
        summ = result["summaries"][suite]
        for col, tag in enumerate(TAGS):
            ax, tx, cx = axes[row, col], f"time_to_target_median_{tag}_s", f"cross_track_mean_{tag}_m"
            for g in result["los_grid"]:
                s = summ.get(g["name"])
                if s is None or s.get(tx) is None or s.get(cx) is None:
                    continue
                tuned = g["name"] == result["tuned_los"]
                ax.plot(s[tx], 100 * s[cx], "*" if tuned else "o", color="tab:green" if tuned else "0.6",
                        ms=11 if tuned else 4, zorder=3 if tuned else 2)
                ax.annotate(f"{g['lookahead_m']:g}/{g['kp']:g}", (s[tx], 100 * s[cx]), fontsize=5, color="0.4")
            for method, entry in result["methods"].items():
                sp = entry.get(suite, {}).get("spread", {})
                if tx in sp and cx in sp:
                    ax.errorbar(sp[tx]["mean"], 100 * sp[cx]["mean"], xerr=sp[tx]["std"], yerr=100 * sp[cx]["std"],
                                fmt="s", color=COLOURS.get(method, "k"), ms=5, capsize=2,
                                label=f"{LABELS.get(method, method)} ({sp[tx]['n']} seeds)")
            ax.set_title(f"{SUITE_NAMES.get(suite, suite)}: {tag}", fontsize=8)
            ax.set_xlabel("time to target, median (s)", fontsize=7)
            ax.set_ylabel("cross-track after convergence (cm)", fontsize=7)
            ax.set_yscale("log")
            ax.tick_params(labelsize=6)
            ax.grid(alpha=0.3, which="both")
    axes[0, 0].plot([], [], "o", color="0.6", ms=4, label="LOS grid (Δ m / k_p)")
    axes[0, 0].plot([], [], "*", color="tab:green", ms=10, label="tuned LOS")
    axes[0, 0].legend(fontsize=6, loc="best")
    fig.tight_layout()
    fig.savefig(png, dpi=90)
    plt.close(fig)


# ------------------------------------------------------------------------------------------ harness subset
HARNESS_FIGURES = ("marker_visible_frac", "reached_target", "converged", "cross_track_mean_m", "time_to_target_s",
                   "final_state", "deadline_misses")  # deadline misses: a loaded machine stalls the twins' ptys


def harness_hard_starts(controllers: dict[str, str], suites: list[str], kept: list[dict] = ()) -> list[dict]:
    """The hard starts (and the held-out set's issue cases) of each suite through the full harness (the daemon,
    the wire-level twins, the rendered camera and the real localiser): what the camera really kept in view.
    `kept`: earlier rows (--reuse); their (suite, controller) pairs are not run again."""
    import tempfile  # noqa: PLC0415

    from policies.robustness import Setting, run_harness_case  # noqa: PLC0415 - its subprocess runner

    cfg = load_harness_config()
    out = [r for r in kept if r["controller"] in controllers and r["suite"] in suites]
    done = {(r["suite"], r["controller"]) for r in out}
    for suite in suites:
        cases = [c for c in suite_of(suite, cfg) if c.group in ("hard", "issue")]
        for name, spec in controllers.items():
            if (suite, name) in done:
                continue
            for case in cases:
                with tempfile.TemporaryDirectory(prefix="pareto-harness-") as root:  # MCAP telemetry: MBs a run
                    h = run_harness_case(spec, Setting("nominal", "nominal"), case, root)
                out.append({"suite": suite, "controller": name, "case": case.name, "path": case.path,
                            **{k: h.get(k) for k in HARNESS_FIGURES},
                            "recoveries": sum(((h.get("daemon") or {}).get("recoveries") or {}).values())})
                print(f"harness {suite} {name} {case.name}: vis {h.get('marker_visible_frac')}, "
                      f"{h.get('final_state')}", file=sys.stderr, flush=True)
    return out


def harness_markdown(rows: list[dict]) -> list[str]:
    lines = ["", "## Through the harness: the hard starts (marker_visible_frac: frames with a marker detected)", "",
             "| suite | case | path | " + " | ".join(dict.fromkeys(r["controller"] for r in rows)) + " |",
             "|---|---|---|" + "---|" * len(dict.fromkeys(r["controller"] for r in rows))]
    by = {}
    for r in rows:
        by.setdefault((r["suite"], r["case"], r["path"]), []).append(
            f"vis {_fmt(r['marker_visible_frac'], 2)}, {r['final_state']}, {_cm(r['cross_track_mean_m'])} cm, "
            f"{_fmt(r['time_to_target_s'], 1)} s" + (f", {r['recoveries']} device recoveries" if r.get("recoveries") else ""))
    for (suite, case, path), cells in by.items():
        lines.append(f"| {SUITE_NAMES.get(suite, suite)} | {case} | `{path}` | " + " | ".join(cells) + " |")
    return lines


def main(argv=None) -> dict:
    import time  # noqa: PLC0415

    p = OneLineParser(prog="python -m policies.pareto", description=__doc__.split("\n")[0])
    p.add_argument("--learned", action="append", default=[], metavar="LABEL=DIR[@FILE]",
                   help="a learned method's seeds: its runs with FILE (default policy.onnx) in a sweep or a folder of "
                        "run directories, or one FILE.onnx with its card; LABEL is the method or METHOD+TAG "
                        "(repeatable)")
    p.add_argument("--suites", default="full,heldout",
                   help="comma-separated: full (selected on), heldout (never selected on); short, tiny (tests)")
    p.add_argument("--no-grid", action="store_true", help="only the config's LOS, not docs/baselines.md's grid")
    p.add_argument("--workers", type=positive_int, default=2)
    p.add_argument("--harness", action="append", default=[], metavar="NAME=SPEC",
                   help="also run the hard starts through the full harness for this controller (SPEC: los or an "
                        ".onnx file; repeatable; ~1 min of wall time a run)")
    p.add_argument("--out", default=os.path.join(REPORTS_DIR, "pareto"))
    p.add_argument("--reuse", action="store_true",
                   help="keep the runs of --out's pareto_rows.json and run only the (suite, controller) pairs it lacks")
    args = p.parse_args(argv)
    output_dir(args.out, "--out")
    suites = [s for s in args.suites.split(",") if s]
    if not suites or any(s not in SUITE_NAMES for s in suites):
        raise InputError(f"--suites {args.suites!r}: expected a comma-separated list of {', '.join(SUITE_NAMES)}")
    learned = learned_controllers(args.learned)
    grid = LOS_GRID[1:2] if args.no_grid else LOS_GRID
    specs = {los_name(*g): f"los:{g[0]:g},{g[1]:g}" for g in grid} | {n: onnx for n, (_, _, onnx) in learned.items()}
    t0 = time.perf_counter()
    kept = reused_rows(args.out, specs, suites) if args.reuse else []
    done = {(r["suite"], r["controller"]) for r in kept}
    new_rows = run_all(specs, suites, args.workers, skip=done)
    rows, n_new = kept + new_rows, len(new_rows)
    result = assemble(rows, learned, suites)
    harness = {k: v for k, _, v in (h.partition("=") for h in args.harness)}
    kept = reused_harness(args.out) if args.reuse else []
    # without --harness, --reuse keeps the earlier harness rows as they are
    result["harness"] = harness_hard_starts(harness, suites, kept) if harness else kept
    meta = {"runs": len(rows), "reused_runs": len(rows) - n_new, "wall_s": time.perf_counter() - t0, "workers": args.workers,
            "load": " ".join(f"{v:.1f}" for v in os.getloadavg()) + " (1/5/15-min load average at the end, 2 cores)"}
    write_outputs(args.out, rows, result, meta)
    for t in result["targets"]:
        print(f"[{'met' if t['met'] else 'NOT met'}] {t['method']} on {t['suite']}: {t['target']}: {t['measured']}")
    return {"rows": rows, **result, "meta": meta}


def write_outputs(out: str, rows: list[dict], result: dict, meta: dict) -> None:
    os.makedirs(out, exist_ok=True)
    fields = list(dict.fromkeys(k for r in rows for k in r))
    with open(os.path.join(out, "pareto_runs.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields)
        w.writeheader()
        w.writerows(rows)
    with open(os.path.join(out, "pareto_rows.json"), "w") as f:
        strict_json.dump(rows, f)
    with open(os.path.join(out, "pareto.json"), "w") as f:
        strict_json.dump({**result, "meta": meta}, f, indent=2)
    with open(os.path.join(out, "pareto.md"), "w") as f:
        f.write(markdown(result, meta) + ("\n".join(harness_markdown(result["harness"])) + "\n"
                                          if result.get("harness") else ""))
    plot(result, os.path.join(out, "pareto.png"))


if __name__ == "__main__":
    sys.exit(exits_on_input_error(lambda: main() and 0)())

"""The report: training speed, learning curves, the evaluation tables and the issue's targets, in one page.

    python -m policies.report          # reads policies/reports/*.json and policies/runs/*/summary.json

Writes policies/reports/README.md (with `findings.md`, the round's reading of the figures, written by hand, after
issue 28's targets) and puts each shipped policy's evaluation figures (and the measured training speed) into its
model card (ONNX metadata and the JSON beside it).
"""
from __future__ import annotations

import os
import sys

from policies.cli_checks import OneLineParser, existing_dir, exits_on_input_error, read_json
from policies.common import METHODS, POLICIES_DIR, REPO_DIR, REPORTS_DIR
from policies.eval_report import LABELS
from policies.eval_report import fmt as _fmt
from policies.model_card import read_card, write_card


def _load(path):
    """A report's JSON, or None when it has not been made yet."""
    return read_json(path, "a report policies.curves / policies.evaluate writes") if os.path.exists(path) else None


TARGET_WALL_1M_S = 5 * 60  # issue 13: 1 M hierarchical steps on the batched env


def _kinds(s: dict, key: str) -> dict:
    return {k: s.get(f"{key}_{k}_m") for k in ("line", "sine", "circle")}


def targets(learning: dict, evaluation: dict, bench: dict | None = None) -> list[tuple[str, str, bool | None]]:
    """(target, what we measured, met?) for each of the issues' targets; None = not measured. The training
    speed comes from `make bench` (one run on the whole machine) when build/bench.json is there; the sweep's
    trials share the cores, so their own wall time is not the figure."""
    out = _training_targets(learning.get("hierarchical"), learning.get("end_to_end"), bench)
    summ = {s["controller"]: s for s in (evaluation or {}).get("summary", [])}
    hs, ls = summ.get("hierarchical"), summ.get("los")
    if hs:
        out += _suite_targets(hs)
    if hs and ls:
        out += _los_targets(hs, ls)
    if hs and "hierarchical_no_head_penalty" in summ:
        out.append(_head_penalty_target(hs, summ["hierarchical_no_head_penalty"]))
    return out


def _training_targets(h: dict | None, e: dict | None,
                      bench: dict | None) -> list[tuple[str, str, bool | None]]:
    """Training speed, and end-to-end's final return against the hierarchical one (the learning curves)."""
    out = []
    if bench and bench.get("train_1M_steps_min"):
        out.append(("1 M hierarchical training steps take at most 5 min (batched env)",
                    (f"{bench['train_1M_steps_min']:.1f} min per 1 M ({bench['train_steps_per_s']:.0f} steps/s, "
                     f"make bench); the sweep's trials: {_fmt(h.get('steps_per_s') if h else None, 0)} steps/s "
                     "each, two at a time on the two cores"), bench["train_1M_steps_min"] <= TARGET_WALL_1M_S / 60))
    elif h and h.get("wall_1M_s"):
        out.append(("1 M hierarchical training steps take at most 5 min (batched env)",
                    (f"{h['wall_1M_s'] / 60:.1f} min per 1 M ({_fmt(h.get('steps_per_s'), 0)} steps/s, mean of "
                     f"{len(h.get('seeds', []))} seeds; 2 cores shared by the seeds' trials)"),
                    h["wall_1M_s"] <= TARGET_WALL_1M_S))
    if h and e:
        ratio = e["final_return"] / h["final_return"] if h["final_return"] else None
        out.append(("under the shipped reward, end-to-end's final return is below a third of the hierarchical one",
                    (f"{e['final_return']:.1f} ± {e.get('final_return_std', 0):.1f} vs {h['final_return']:.1f} ± "
                     f"{h.get('final_return_std', 0):.1f} (ratio {_fmt(ratio, 2)}; seeds {e.get('seeds')} / "
                     f"{h.get('seeds')})"), ratio is not None and ratio < 1 / 3))
    return out


def _suite_targets(hs: dict) -> list[tuple[str, str, bool | None]]:
    """The hierarchical policy's own figures on the evaluation suite."""
    return [("the hierarchical policy converges on 100 % of the suite, hard starts included",
             f"{hs['converged_frac']:.0%} (hard starts {_fmt(hs.get('converged_frac_hard'), 2)})",
             hs["converged_frac"] >= 1.0),
            ("… and reaches every target", f"{hs['success_frac']:.0%}", hs["success_frac"] >= 1.0)]


def _los_targets(hs: dict, ls: dict) -> list[tuple[str, str, bool | None]]:
    """The hierarchical policy against the tuned LOS controller on the same suite."""
    out = []
    hk, lk = _kinds(hs, "cross_track_mean"), _kinds(ls, "cross_track_mean")
    ok = all(hk[k] is not None and lk[k] and hk[k] <= 1.1 * lk[k] for k in hk)
    out.append(("cross-track mean after convergence ≤ 1.1 × tuned LOS's on every path kind",
                ", ".join(f"{k} {_fmt(hk[k])} vs {_fmt(lk[k])} m" for k in hk), ok))
    hc, lc = hs.get("convergence_time_median_s"), ls.get("convergence_time_median_s")
    out.append(("median convergence time ≤ tuned LOS's", f"{_fmt(hc, 1)} s vs LOS {_fmt(lc, 1)} s",
                hc is not None and lc is not None and hc <= lc))
    hv, lv = hs.get("speed_mean_m_s"), ls.get("speed_mean_m_s")
    out.append(("speed along the path ≥ 90 % of LOS's",
                f"{_fmt(hv)} vs LOS {_fmt(lv)} m/s ({_fmt(hv / lv if hv and lv else None, 2)})",
                hv is not None and lv is not None and hv >= 0.9 * lv))
    return out


def _head_penalty_target(hs: dict, ns: dict) -> tuple[str, str, bool | None]:
    """The ablation: the head's swing with the head penalty p_h against the policy trained without it."""
    drop = 1 - hs["head_swing_p95_rad"] / ns["head_swing_p95_rad"]
    return ("with p_h, head_swing_p95_rad is at least 30 % lower than without it",
            (f"{hs['head_swing_p95_rad']:.3f} vs {ns['head_swing_p95_rad']:.3f} rad without p_h "
             f"({drop:+.0%} lower); tracking: cross-track {hs['cross_track_mean_m']:.3f} vs "
             f"{ns['cross_track_mean_m']:.3f} m, convergence median "
             f"{_fmt(hs.get('convergence_time_median_s'), 1)} vs "
             f"{_fmt(ns.get('convergence_time_median_s'), 1)} s"), drop >= 0.30)


def update_cards(learning: dict, evaluation: dict) -> None:
    summ = {s["controller"]: s for s in (evaluation or {}).get("summary", [])}
    for method in METHODS:
        path = os.path.join(POLICIES_DIR, f"{method}.onnx")
        if not os.path.exists(path):
            continue
        card = read_card(path)
        if method in summ:
            card["evaluation"] = {"suite": "policies/evaluate.py (full)", **summ[method],
                                  "los": summ.get("los")}
        if method in learning:
            card["training"].update({k: learning[method].get(k) for k in ("final_return", "steps_to_90pct_final")})
        write_card(path, card)


def pareto_lines(pareto: dict | None) -> list[str]:
    """Issue 28's targets (policies.pareto: every learned method over its seeds against the tuned LOS, on the
    suite and the held-out set) and the link to the plane."""
    if not pareto:
        return []
    lines = ["", "## Issue 28: every controller in the (time to target, cross-track) plane", "",
             (f"Tuned LOS: **{pareto.get('tuned_los')}** (the grid's best cross-track on the suite). Plot, tables and "
             "the harness's hard starts: [pareto/pareto.md](pareto/pareto.md)."), "", "![pareto](pareto/pareto.png)",
             "", "| method | suite | target | measured | met |", "|---|---|---|---|---|"]
    for t in pareto.get("targets", []):
        lines.append(f"| {LABELS.get(t['method'], t['method'])} | {t['suite']} | {t['target']} | {t['measured']} | "
                     f"{'yes' if t['met'] else '**no**'} |")
    return lines


def render(learning: dict, evaluation: dict, tables_md: str | None, bench: dict | None = None,
           pareto: dict | None = None) -> str:
    lines = ["# Policies: training, evaluation and the paper's comparison", "",
             "Generated by `python -m policies.report` from `learning_summary.json`, `eval_summary.json` and",
             "`pareto/pareto.json`; see docs/training.md for how to reproduce and what the figures mean.", "",
             "## Issues 13–18's targets (from eval_summary.json: `policies.evaluate`'s last run)", "",
             "| target | measured | met |", "|---|---|---|"]
    for name, measured, ok in targets(learning, evaluation or {}, bench):
        lines.append(f"| {name} | {measured} | {'–' if ok is None else ('yes' if ok else '**no**')} |")
    lines += pareto_lines(pareto)
    findings = os.path.join(REPORTS_DIR, "findings.md")
    if os.path.exists(findings):  # the round's reading of the figures, written by hand beside the generated tables
        with open(findings) as f:
            lines += ["", f.read().strip()]
    lines += ["", "## Training", "", "![learning curves](learning_curves.png)", "",
              ("| method | seeds | timesteps | final return (mean ± sd over seeds) | min … max | steps to 90 % of it | "
               "training steps/s | wall time per run |"), "|---|---|---|---|---|---|---|---|"]
    for method, s in learning.items():
        wall = f"{s['wall_s'] / 60:.1f} min" if s.get("wall_s") else "–"
        lines.append(f"| {LABELS.get(method, method)} | {len(s.get('seeds', [])) or 1} | {s['timesteps']} | "
                     f"{s['final_return']:.1f} ± {s.get('final_return_std', 0.0):.1f} | "
                     f"{_fmt(s.get('final_return_min'), 1)} … {_fmt(s.get('final_return_max'), 1)} | "
                     f"{_fmt(s.get('steps_to_90pct_final'))} | {_fmt(s.get('steps_per_s'), 0)} | {wall} |")
    seeds_md = os.path.join(REPORTS_DIR, "seeds.md")
    if os.path.exists(seeds_md):  # the learned result as a distribution (policies.ship)
        with open(seeds_md) as f:
            lines += ["", f.read().replace("# Every seed on the suite", "## Every seed on the suite").strip()]
    if os.path.exists(os.path.join(REPORTS_DIR, "robustness", "robustness.md")):
        lines += ["", "Robustness under perturbed physics and sensing: [robustness/robustness.md](robustness/robustness.md)."]
    lines += ["", "## Paths (paper Figures 3-5, and the paper's experiments)", ""]
    for png in ("fig3_line.png", "fig4_sine.png", "fig5_circle.png", "exp_line.png", "exp_circle.png",
                "suite_paths.png"):
        if os.path.exists(os.path.join(REPORTS_DIR, png)):
            lines.append(f"![{png}]({png})")
    if tables_md:
        lines += ["", tables_md.replace("# Evaluation on the fixed suite", "## Evaluation on the fixed suite")
                  .replace("\n## ", "\n### ")]
    return "\n".join(lines) + "\n"


def main(argv=None):
    p = OneLineParser(prog="python -m policies.report", description=__doc__.split("\n")[0])
    p.add_argument("--reports", default=REPORTS_DIR, type=existing_dir, help="folder of the reports (policies/reports)")
    p.add_argument("--no-cards", action="store_true", help="do not touch the shipped model cards")
    args = p.parse_args(argv)
    learning = _load(os.path.join(args.reports, "learning_summary.json")) or {}
    evaluation = _load(os.path.join(args.reports, "eval_summary.json")) or {}
    tables = None
    if os.path.exists(os.path.join(args.reports, "eval_tables.md")):
        with open(os.path.join(args.reports, "eval_tables.md")) as f:
            tables = f.read()
    bench = _load(os.path.join(REPO_DIR, "build", "bench.json"))
    pareto = _load(os.path.join(args.reports, "pareto", "pareto.json"))
    with open(os.path.join(args.reports, "README.md"), "w") as f:
        f.write(render(learning, evaluation, tables, bench, pareto))
    if not args.no_cards:
        update_cards(learning, evaluation)
    for name, measured, ok in targets(learning, evaluation, bench):
        print(f"[{'met' if ok else 'NOT met'}] {name}: {measured}")


if __name__ == "__main__":
    sys.exit(exits_on_input_error(lambda: main() and 0)())

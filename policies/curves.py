"""Learning curves like the paper's Figure 2: mean episode return against timesteps, one line per method.

    python -m policies.curves                   # policies/runs/<method>/episodes.csv → policies/reports/
    python -m policies.curves --runs policies/runs/sweep --runs "policies/runs/paper=paper reward"

The curve of a run is the mean return of the training episodes that ended in each window of `WINDOW` steps
(stochastic policy, the paper's "mean reward of an episode"). Writes learning_curves.csv (columns
method,timesteps,mean_episode_return,seed), learning_curves.png (mean over seeds, min…max band) and
learning_summary.json: per method the final return (mean over the last 10 % of the steps) as mean ± standard
deviation over seeds, the first step at which the curve, smoothed over `SMOOTH` windows, reaches 90 % of it,
and the training speed from the runs' summary.json.
"""
from __future__ import annotations

import csv
import glob
import itertools
import os
import sys

import numpy as np

from firmware_py import strict_json
from policies.cli_checks import (
    InputError,
    OneLineParser,
    exits_on_input_error,
    positive_int,
    read_csv_columns,
    read_json,
)
from policies.common import REPORTS_DIR, RUNS_DIR, mean_present
from policies.eval_report import COLOURS, LABELS

WINDOW = 20_000
SMOOTH = 3  # windows in the trailing mean that decides "reached 90 %"
FINAL_FRACTION = 0.10


def read_episodes(path: str) -> tuple[np.ndarray, np.ndarray]:
    rows = read_csv_columns(path, {"timesteps": int, "return": float}, "the episodes.csv policies.train writes")
    returns = np.array([r["return"] for r in rows], dtype=float)
    if not np.all(np.isfinite(returns)):
        raise InputError(f"{path}: return: expected finite numbers (a NaN return would poison every mean)")
    return np.array([r["timesteps"] for r in rows], dtype=int), returns


def curve(steps: np.ndarray, returns: np.ndarray, window: int = WINDOW) -> tuple[np.ndarray, np.ndarray]:
    """(window end, mean return of the episodes that ended in the window), empty windows skipped."""
    if steps.size == 0:
        return np.array([]), np.array([])
    edges = np.arange(0, steps.max() + window, window)
    x, y = [], []
    for lo, hi in itertools.pairwise(edges):
        sel = (steps > lo) & (steps <= hi)
        if sel.any() and steps.max() - lo >= window / 2:  # a last window of a few episodes is noise
            x.append(int(hi))
            y.append(float(returns[sel].mean()))
    return np.array(x), np.array(y)


def learning_figures(steps: np.ndarray, returns: np.ndarray, window: int = WINDOW) -> dict:
    """Final return and the step at which the smoothed curve first reaches 90 % of it."""
    total = int(steps.max())
    final = float(returns[steps > total * (1 - FINAL_FRACTION)].mean())
    x, y = curve(steps, returns, window)
    smooth = np.array([y[max(0, i - SMOOTH + 1):i + 1].mean() for i in range(len(y))])
    hit = np.nonzero(smooth >= 0.9 * final)[0] if final > 0 and y.size else np.array([], int)
    return {"timesteps": total, "episodes": int(steps.size), "final_return": final,
            "steps_to_90pct_final": int(x[hit[0]]) if hit.size else None,
            "max_window_return": float(y.max()) if y.size else None}  # a run shorter than half a window


def find_runs(directory: str, tag: str = "") -> list[dict]:
    """Every run directory under `directory` (itself, its children, or a sweep's runs/): method, seed, label."""
    found = []
    for cand in [directory, *sorted(glob.glob(os.path.join(directory, "*"))),
                 *sorted(glob.glob(os.path.join(directory, "runs", "*")))]:
        run_json = os.path.join(cand, "run.json")
        if os.path.isdir(cand) and os.path.exists(run_json) and os.path.exists(os.path.join(cand, "episodes.csv")):
            run = read_json(run_json, "the run.json policies.train writes")
            if not isinstance(run, dict) or not isinstance(run.get("method"), str):
                raise InputError(f"{run_json}: method: expected the run.json policies.train writes (an object "
                                 f"with the method's name)")
            label = run["method"] + (f" ({tag})" if tag else "")
            found.append({"dir": cand, "method": run["method"], "label": label, "seed": run.get("seed")})
    return found


def method_summary(per_seed: list[dict]) -> dict:
    """Mean and spread (sample standard deviation, min, max) over seeds of each run's figures."""
    final = np.array([r["final_return"] for r in per_seed], dtype=float)
    s90 = np.array([r["steps_to_90pct_final"] for r in per_seed if r["steps_to_90pct_final"] is not None], float)
    wall = [r["wall_s"] * 1e6 / r["timesteps"] for r in per_seed if r.get("wall_s")]
    return {"seeds": [r["seed"] for r in per_seed], "timesteps": int(np.mean([r["timesteps"] for r in per_seed])),
            "final_return": float(final.mean()), "final_return_std": float(final.std(ddof=1)) if final.size > 1 else 0.0,
            "final_return_min": float(final.min()), "final_return_max": float(final.max()),
            "steps_to_90pct_final": int(s90.mean()) if s90.size == final.size else None,
            "steps_to_90pct_final_std": float(s90.std(ddof=1)) if s90.size > 1 else None,
            "steps_per_s": mean_present([r.get("steps_per_s") for r in per_seed]),
            "wall_s": mean_present([r.get("wall_s") for r in per_seed]),
            "wall_1M_s": mean_present(wall), "per_seed": per_seed}


def earlier_curves(out: str, items: list[str]) -> tuple[list[tuple], dict[str, dict]]:
    """`LABEL=NEW LABEL` items: method LABEL's curve rows and summary from --out's learning_curves.csv and
    learning_summary.json (an earlier round's, whose run directories are gone), renamed NEW LABEL so the figure
    says which round they come from (another reward: their returns are not this round's)."""
    if not items:
        return [], {}
    csv_path, json_path = (os.path.join(out, n) for n in ("learning_curves.csv", "learning_summary.json"))
    rows = read_csv_columns(csv_path, {"method": str, "timesteps": int, "mean_episode_return": float, "seed": int},
                            "the learning_curves.csv policies.curves writes")
    summary = read_json(json_path, "the learning_summary.json policies.curves writes")
    kept_rows, kept = [], {}
    for item in items:
        label, sep, new = item.partition("=")
        if not sep or not new or label not in summary:
            raise InputError(f"--earlier {item!r}: expected LABEL=NEW LABEL with LABEL a method of {json_path} "
                             f"({', '.join(summary)})")
        kept_rows += [(new, r["timesteps"], r["mean_episode_return"], r["seed"]) for r in rows if r["method"] == label]
        kept[new] = summary[label]
    return kept_rows, kept


def main(argv=None) -> dict:
    p = OneLineParser(prog="python -m policies.curves", description=__doc__.split("\n")[0])
    p.add_argument("--runs", action="append", default=None, metavar="DIR[=TAG]",
                   help="a run directory, a directory of them or a sweep (policies.sweep --out); repeatable. "
                        "TAG is added to the methods' names, e.g. policies/runs/paper=paper reward "
                        f"(default {RUNS_DIR})")
    p.add_argument("--out", default=REPORTS_DIR)
    p.add_argument("--window", type=positive_int, default=WINDOW, help="timesteps per curve point")
    p.add_argument("--earlier", action="append", default=[], metavar="LABEL=NEW LABEL",
                   help="keep method LABEL of --out's current curves and summary (an earlier round's), renamed "
                        "NEW LABEL, e.g. 'hierarchical=hierarchical (round 2)' (repeatable)")
    args = p.parse_args(argv)
    kept_rows, kept = earlier_curves(args.out, args.earlier)
    runs = []
    for item in args.runs or [RUNS_DIR]:
        directory, _, tag = item.partition("=")
        if not os.path.isdir(directory):  # (existing_dir is an argparse type: its error is argparse's to print)
            p.error(f"argument --runs: expected an existing directory, got {directory!r}")
        runs += find_runs(directory, tag)
    if not runs:
        raise InputError(f"--runs {args.runs or [RUNS_DIR]}: no run directories (run.json + episodes.csv) found")
    os.makedirs(args.out, exist_ok=True)
    rows, per_label = [], {}
    for run in runs:
        steps, returns = read_episodes(os.path.join(run["dir"], "episodes.csv"))
        if steps.size == 0:
            continue
        x, y = curve(steps, returns, args.window)
        rows += [(run["label"], int(a), round(float(b), 3), run["seed"]) for a, b in zip(x, y)]
        fig = {"seed": run["seed"], "run_dir": run["dir"], **learning_figures(steps, returns, args.window)}
        run_summary = os.path.join(run["dir"], "summary.json")
        if os.path.exists(run_summary):
            s = read_json(run_summary, "the summary.json policies.train writes")
            fig.update(steps_per_s=s.get("steps_per_s"), wall_s=s.get("wall_s_total"))
        per_label.setdefault(run["label"], []).append(fig)
    rows += kept_rows
    summary = {label: method_summary(figs) for label, figs in per_label.items()} | kept
    with open(os.path.join(args.out, "learning_curves.csv"), "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["method", "timesteps", "mean_episode_return", "seed"])
        w.writerows(rows)
    with open(os.path.join(args.out, "learning_summary.json"), "w") as f:
        strict_json.dump(summary, f, indent=2)
    plot(rows, os.path.join(args.out, "learning_curves.png"))
    for m, s in summary.items():
        print(f"{m:>45}: final return {s['final_return']:.1f} ± {s['final_return_std']:.1f} over seeds "
              f"{s['seeds']} after {s['timesteps']} steps, 90 % of it at {s['steps_to_90pct_final']}")
    return summary


def plot(rows, png: str) -> None:
    """Figure 2: per method the mean over seeds of the curve, the band between the seeds' min and max; the runs
    under the paper's reward in a panel of their own (their returns are another reward's)."""
    import matplotlib  # noqa: PLC0415 - heavy, optional (sim extra): only the plot needs it, Agg is chosen first

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415 - only after the backend is chosen

    methods = list(dict.fromkeys(r[0] for r in rows))
    panels = [("the shipped reward", [m for m in methods if "paper reward" not in m]),
              ("the paper's reward", [m for m in methods if "paper reward" in m])]
    panels = [p for p in panels if p[1]]
    fig, axes = plt.subplots(1, len(panels), figsize=(6.2 * len(panels), 4.2), squeeze=False)
    for ax, (title, mine) in zip(axes[0], panels, strict=True):
        for method in mine:
            _plot_method(ax, method, [r for r in rows if r[0] == method], methods.index(method))
        ax.set_xlabel("timesteps (millions)")
        ax.set_ylabel("mean episode return")
        ax.set_title(f"Training under {title} (mean over seeds, band = min…max)", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(png, dpi=90)
    plt.close(fig)


def _plot_method(ax, method: str, mine: list[tuple], index: int) -> None:
    xs = sorted({r[1] for r in mine})
    by_seed = {}
    for r in mine:
        by_seed.setdefault(r[3], {})[r[1]] = r[2]
    ys = np.array([[c.get(x, np.nan) for x in xs] for c in by_seed.values()])
    base, _, tag = method.partition(" (")  # "hierarchical (round 2)": the method's colour, dashed
    colour = COLOURS.get("hierarchical_randomized" if "randomised" in tag else base, f"C{index}")
    variant = tag and not any(t in tag for t in ("paper reward", "randomised", "round"))
    style = "--" if "round" in tag else ("-." if variant else "-")  # an earlier round; another weight
    ax.plot(np.array(xs) / 1e6, np.nanmean(ys, axis=0), color=colour, lw=1.4, ls=style,
            label=f"{LABELS.get(base, base)}{' (' + tag if tag else ''} ({len(by_seed)} seeds)")
    if len(by_seed) > 1:
        ax.fill_between(np.array(xs) / 1e6, np.nanmin(ys, axis=0), np.nanmax(ys, axis=0), color=colour, alpha=0.2)


if __name__ == "__main__":
    sys.exit(exits_on_input_error(lambda: main() and 0)())

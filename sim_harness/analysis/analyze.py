"""One run (from the robot or the harness) into plots and a summary JSON.

    python -m sim_harness.analysis.analyze RUN_DIR [--out DIR] [--path SPEC] [--target-distance M] [--no-plots]

RUN_DIR is a run directory (<UTC stamp>-<hex>/ with telemetry.mcap, config.yaml, ...), its telemetry.mcap,
or a directory of runs (logs/, runs/): then the run `latest` names, else the newest. Output (default
RUN_DIR/analysis/):

  trajectory.png  desired path with start and target, estimated (/tick head_pose) and, from the harness,
                  true (/truth) head trajectories
  timeseries.png  cross-track error (true, estimated), head joint φ¹ and φ_o, pan (command, measured,
                  true), marker detections and fix age; state transitions (/event) marked
  timing.png      tick compute time over time and its histogram, deadline misses
  lost_fix_frames.png  (when the run recorded camera frames around a lost fix) a contact sheet of them,
                  one row per loss, the tags outlined
  summary.json    the harness summary's figures (sim_harness.metrics.run_summary), timing
                  p50/p99/max, frames, fixes, state transitions

The figures come from the true head positions (/truth) when the run has them (harness), else from the
daemon's estimate (robot), as `cross_track_source` says; the estimate's figures are also under `estimated`.
A run whose writer was killed (truncated MCAP, no summary.json) is analysed up to its last complete chunk.
The run's config.yaml is read with the project's config loader; --path and --target-distance override its
task. Loading is sim_harness.analysis.load, the summary .summary (sim_harness.metrics.run_summary, as the
harness computes it), the plots .plots.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from firmware_py import strict_json
from firmware_py.cli_args import OneLineParser, path_spec, positive_float
from firmware_py.config import ConfigError
from sim_harness.analysis.contact_sheet import write_contact_sheet
from sim_harness.analysis.load import MissingFieldError, NotARunError, load_run, number
from sim_harness.analysis.plots import FIGURES, pyplot, write_plots
from sim_harness.analysis.summary import summarize

__all__ = ["FIGURES", "analyze", "main"]


def analyze(run_dir: str | os.PathLike, out_dir: str | os.PathLike | None = None, path_spec: str | None = None,
            target_distance_m: float | None = None, plots: bool = True) -> dict:
    """Analyse one run; write the PNGs and summary.json into out_dir (default RUN_DIR/analysis). Returns
    the summary."""
    run = load_run(run_dir)
    res, analysis = summarize(run, path_spec, target_distance_m)
    out = Path(out_dir) if out_dir is not None else run.path / "analysis"
    out.mkdir(parents=True, exist_ok=True)
    written = write_plots(res, analysis, run.config, out) if plots else []
    if plots:  # the camera frames around each lost fix, when the run recorded any
        sheet, res["lost_fix_episodes"] = write_contact_sheet(run, out, pyplot())
        written += [sheet] if sheet is not None else []
    res["figures"] = [p.name for p in written]
    (out / "summary.json").write_text(strict_json.dumps(res, indent=2, default=str) + "\n")
    res["out_dir"] = str(out)
    return res


TABLE_KEYS = ["source", "path", "controller", "duration_s", "telemetry_complete", "final_state", "cross_track_source",
              "converged", "convergence_time_s", "cross_track_mean_m", "cross_track_p95_m", "cross_track_max_m",
              "progress_m", "head_swing_p95_rad", "pan_abs_max_rad", "marker_visible_frac",
              "localization_error_mean_m", "localization_error_p95_m", "ticks", "frames", "fixes",
              "tick_p50_ms", "tick_p99_ms", "tick_max_ms", "deadline_misses"]


def main(argv=None) -> int:
    ap = OneLineParser(prog="python -m sim_harness.analysis.analyze", description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run_dir", metavar="RUN_DIR", help="run directory, its telemetry.mcap, or a directory of runs")
    ap.add_argument("--out", help="output directory (default: RUN_DIR/analysis)")
    ap.add_argument("--path", type=path_spec, help="desired path spec instead of config.yaml's task.path (line:y=Y | sine:... | circle:r=R)")
    ap.add_argument("--target-distance", type=positive_float, help="arc length from the start to the target, m")
    ap.add_argument("--no-plots", action="store_true", help="summary.json only")
    args = ap.parse_args(argv)
    try:
        res = analyze(args.run_dir, args.out, args.path, args.target_distance, plots=not args.no_plots)
    except (FileNotFoundError, NotADirectoryError, NotARunError, MissingFieldError, ConfigError) as exc:
        print(f"analyze: error: {exc}", file=sys.stderr)
        return 2
    width = max(map(len, TABLE_KEYS))
    print(f"run {res['run_dir']}")
    for k in TABLE_KEYS:
        v = res.get(k)
        print(f"  {k:<{width}}  {f'{v:.3f}' if isinstance(v, float) else v}")
    for tr in res["transitions"]:
        print(f"  {number(tr['t_s']):8.2f} s  {tr['from']} → {tr['to']}: {tr['reason']}")
    print(f"wrote {res['out_dir']}/: {', '.join(res['figures'] + ['summary.json'])}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

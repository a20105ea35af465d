"""`make soak`: the daemon in the harness at real time for a long run (default 10 min).

Figures: deadline misses (ticks whose compute exceeded the period), tick-start jitter (how late each tick
starts against its fixed 50 Hz schedule, paced by the daemon's own TickPacer; p50/p99/max), and the growth
of the process's resident memory after the first minute. Frames are rendered in a worker process
(AsyncRenderedCamera), so they arrive with latency, as a real camera's do, and localised on the daemon's own
worker thread beside the tick. The robot follows the paper's circle lap after lap (LOS unless a policy is
given). `--compute-scale K` (`make soak SOAK_SCALE=K`): every stage of the tick and the worker stretched K×.

The harness's own ground-truth lists are trimmed as it goes (the soak measures the daemon's memory, not
theirs); the tracking figures come afterwards from the whole run as recorded in its run directory (/truth
and /tick, sim_harness.analysis: what `make analyze` reports), and the daemon's own progress beside them.
"""
from __future__ import annotations

import dataclasses
import os
import sys
import tempfile

from firmware_py import strict_json
from firmware_py.cli_args import OneLineParser, float_in
from firmware_py.config import load_config
from sim_harness.analysis.load import load_run
from sim_harness.analysis.summary import summarize
from sim_harness.config import HarnessCfg
from sim_harness.harness import DEFAULT_CONFIG, Harness, with_overrides

PAGE_MB = os.sysconf("SC_PAGE_SIZE") / 1e6


def rss_mb() -> float:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * PAGE_MB


def cpu_ticks() -> tuple[list[int], int]:
    """(the machine's /proc/stat cpu line: user nice system idle iowait irq softirq steal, this process's
    utime + stime), in clock ticks."""
    with open("/proc/stat") as fh:
        machine = [int(v) for v in fh.readline().split()[1:9]]
    with open("/proc/self/stat") as fh:
        own = fh.read().rsplit(")", 1)[1].split()
    return machine, int(own[11]) + int(own[12])


def machine_load(before: tuple[list[int], int], after: tuple[list[int], int]) -> dict:
    """What the machine did during the run, as shares of all its cores' time: busy, taken by the hypervisor
    (steal), this process (the loop and its worker), the others (the render worker among them); and the load
    average at the end. A miss while the others hold the cores is the machine's, not the daemon's."""
    d = [b - a for a, b in zip(before[0], after[0])]
    total = max(1, sum(d))
    busy = total - d[3] - d[4]
    own = after[1] - before[1]
    return {"soak_machine_busy_frac": busy / total, "soak_machine_steal_frac": d[7] / total,
            "soak_own_process_frac": own / total, "soak_other_processes_frac": max(0, busy - own - d[7]) / total,
            "soak_load_average_end": os.getloadavg()[0], "soak_cores": os.cpu_count()}


TARGET_DISTANCE_M = 1e5  # a target it never reaches: lap after lap (within the loader's range)


def soak(duration_s: float, controller: str = "los", policy: str | None = None, out_dir: str | None = None,
         warmup_s: float = 60.0, compute_scale: float = 1.0) -> dict:
    cfg = with_overrides(load_config(DEFAULT_CONFIG), controller=controller, policy=policy, path="circle:r=2",
                         start=[-0.25, 2.0, 3.1416], duration=duration_s, target_distance=TARGET_DISTANCE_M,
                         compute_scale=compute_scale)
    cfg = cfg.replace(rates=dataclasses.replace(cfg.rates, lock_memory=True))  # as on the robot
    out_dir = out_dir or tempfile.mkdtemp(prefix="soak-")
    h = Harness(cfg, DEFAULT_CONFIG, out_dir, True, sys.stderr, realtime=True)
    every = round(10.0 / h.tick_s)
    rss: list[tuple[float, float]] = []

    def on_tick(harness) -> None:
        for lst in vars(harness.truth).values():  # the harness's own bookkeeping stays bounded: the soak
            if len(lst) > 1000:                   # measures the daemon, not it
                del lst[:-500]
        if harness.daemon.tick_index % every == 1:
            rss.append((harness.clock.now(), rss_mb()))

    ticks_before = cpu_ticks()
    run = h.run(on_tick=on_tick)
    load = machine_load(ticks_before, cpu_ticks())
    summary = run.summary
    base = next((m for t, m in rss if t >= warmup_s), rss[0][1])
    return {
        "soak_duration_s": duration_s,
        "soak_compute_scale": compute_scale,
        "soak_ticks": summary["daemon"]["ticks"],
        "soak_deadline_misses": summary["deadline_misses"],
        "soak_tick_p99_ms": summary["tick_p99_ms"],
        "soak_tick_max_ms": summary["daemon"].get("tick_max_ms"),
        "soak_tick_cpu_p99_ms": summary["daemon"]["tick_cpu_p99_ms"],  # its own CPU: the tick without the load
        "soak_jitter_p50_ms": h.pacer.lateness.percentile(50),
        "soak_jitter_p99_ms": h.pacer.lateness.percentile(99),
        "soak_jitter_max_ms": h.pacer.lateness.max_ms,
        "soak_slots_skipped": h.pacer.skipped,
        "soak_frames_rendered": h.camera.frames_rendered,
        "soak_frames_dropped_render_busy": h.camera.frames_dropped_busy,
        "soak_rss_start_mb": base,
        "soak_rss_end_mb": rss[-1][1],
        "soak_rss_growth_mb": rss[-1][1] - base,
        "soak_final_state": summary["final_state"],
        "soak_pose_age_p50_ms": summary["pose_age_p50_ms"],
        "soak_pose_age_p99_ms": summary["pose_age_p99_ms"],
        "soak_frames_dropped_stale": summary["daemon"]["localisation"]["frames_dropped_stale"],
        "soak_daemon_progress_m": summary["daemon"]["progress_m"],  # what the daemon counted, from its estimate
        **whole_run_figures(run.run_dir),
        **load,
        "soak_run_dir": run.run_dir,
    }


def whole_run_figures(run_dir: str | None) -> dict:
    """Tracking figures of the whole run, from its run directory (what `make analyze` reports)."""
    if run_dir is None:
        return {}
    s, _ = summarize(load_run(run_dir))
    keys = ("progress_m", "converged", "convergence_time_s", "cross_track_mean_m", "cross_track_p95_m",
            "localization_error_mean_m", "marker_visible_frac")
    return {f"soak_{k}": s.get(k) for k in keys}


def _scale_range() -> tuple[float, float]:
    meta = next(f.metadata for f in dataclasses.fields(HarnessCfg) if f.name == "compute_scale")
    return meta["lo"], meta["hi"]


scale_arg = float_in(*_scale_range())  # the config key's own range (harness.compute_scale)


def main(argv=None) -> int:
    p = OneLineParser(prog="python -m sim_harness.soak", description=__doc__.split("\n")[0])
    p.add_argument("--duration", type=float, default=600.0, help="real seconds (default 600)")
    p.add_argument("--controller", default="los", choices=["los", "policy", "gait"])
    p.add_argument("--policy", help="ONNX policy for --controller policy")
    p.add_argument("--out", help="run root directory")
    p.add_argument("--json", default="build/soak.json", help="where to write the figures")
    p.add_argument("--compute-scale", type=scale_arg, default=1.0, metavar="K",
                   help="every stage's compute stretched to K× (a slower robot computer; docs/performance.md)")
    args = p.parse_args(argv)
    figures = soak(args.duration, args.controller, args.policy, args.out, warmup_s=min(60.0, args.duration / 4),
                   compute_scale=args.compute_scale)
    os.makedirs(os.path.dirname(args.json) or ".", exist_ok=True)
    with open(args.json, "w") as fh:
        strict_json.dump(figures, fh, indent=2)
    for k, v in figures.items():
        print(f"  {k:<28} {v}")
    ok = (figures["soak_deadline_misses"] == 0 and figures["soak_jitter_p99_ms"] <= 1.0
          and figures["soak_rss_growth_mb"] <= 5.0)
    print("soak targets met" if ok else "soak targets NOT met (no deadline miss, jitter p99 ≤ 1 ms, RSS growth ≤ 5 MB)")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())

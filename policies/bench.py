"""`make bench`: every stage of the loop, the simulator and training, each against its baseline in this process.

Writes build/bench.json (one flat object, names with units) and prints a table, then the targets with their
verdicts (exit 1 if one is missed). `--compute-scale K`: the loop's and the localisation's stages stretched K×
(firmware_py/compute_scale.py, a K× slower computer); the millisecond targets of the loop scale with K. The stages below training are timed by sim_harness.stage_timing (see its
docstring); this driver sits in policies/ because its last section is a short real PPO run of policies.train,
against the two cores' worth of environment steps.
"""
from __future__ import annotations

import math
import os
import sys
import tempfile
import time
from collections.abc import Callable

from firmware_py import strict_json
from firmware_py.cli_args import OneLineParser
from policies.train import main as train
from sim_harness import stage_timing
from sim_harness.hil.proxy_latency import proxy_latency
from sim_harness.soak import scale_arg

# targets: (figure, comparison, bound, what the issue asks); the loop's millisecond bounds are for K = 1
TARGETS = [
    ("loc_ours_p50_ms", "<=", 1.0, "localisation p50 at 640×480, one core (issue 24)"),
    ("loc_corner_diff_max_px", "<=", 0.5, "corners agree with the full-frame result"),
    ("tick_p99_ms", "<=", 2.0, "a whole tick's compute, p99, detection beside it (issue 24)"),
    ("tick_count", ">=", 2000, "ticks in the harness run"),
    ("sim_env_vs_raw_ratio", ">=", 0.8, "environment steps against raw mj_step"),
    ("hil_proxy_added_p99_ms", "<=", 0.5, "what the HIL proxy adds to an AX-12A transaction, p99"),
    ("batched_env_vs_raw_ratio", ">=", 0.85, "batched env steps against raw mujoco.rollout of the same controls"),
    ("train_1M_steps_min", "<=", 5.0, "1 M hierarchical PPO steps on the batched env (≥ 3,300 steps/s)"),
    ("randomised_vs_nominal_env_speed", ">=", 0.8, "domain randomisation keeps the env within 20 % of nominal"),
]


def bench_training(timesteps: int = 32_768, env_steps_per_s: float | None = None) -> dict:
    """A short real PPO run (policies/train.py as shipped: the batched env of 16 snakes on all cores), against
    what the raw physics of the same batch gives (`raw_rollout_steps_per_s`)."""
    with tempfile.TemporaryDirectory() as tmp:
        summary = train(["--timesteps", str(timesteps), "--out", tmp, "--no-export", "--checkpoint-every",
                         str(10 * timesteps)])
    sps = float(summary["steps_per_s"])
    out = {"train_steps_per_s": sps, "train_1M_steps_min": 1e6 / sps / 60.0}
    if env_steps_per_s:
        out["train_vs_raw_rollout"] = sps / env_steps_per_s
    return out


SCALED_BY_K = ("loc_ours_p50_ms", "tick_p99_ms")  # compute the loop does: K× slower under --compute-scale K


def check_targets(figures: dict, compute_scale: float = 1.0) -> list[tuple[str, str, float, float, bool, str]]:
    rows = []
    for key, op, bound, what in TARGETS:
        bound = bound * compute_scale if key in SCALED_BY_K else bound
        v = figures.get(key, math.nan)
        ok = (v <= bound) if op == "<=" else (v >= bound)
        rows.append((key, op, bound, v, bool(ok), what))
    return rows


def sections(quick: bool, figures: dict, compute_scale: float = 1.0) -> list[tuple[str, Callable[[], dict]]]:
    """(name, thunk) in run order; `--quick` shortens each (a smoke test, not figures to report). Training
    reads the raw rollout speed the batched-env section put into `figures` before it."""
    st = stage_timing
    return [
        ("harness run + localisation replay",
         lambda: st.bench_harness_and_localisation(8.0 if quick else 60.0, compute_scale)),
        ("real time, 30 fps: the worker beside the tick, and inline", lambda: st.bench_realtime(4.0 if quick else 20.0)),
        ("localisation, noisy synthetic frames", st.bench_synthetic_detection),
        ("policy inference", lambda: st.bench_policy(300 if quick else 3000)),
        ("gait, servo frame, write", lambda: st.bench_tick_rest(300 if quick else 3000)),
        ("HIL proxy", lambda: proxy_latency(300 if quick else 2000)),
        ("simulator", lambda: st.bench_simulator(5.0 if quick else 30.0, 1 if quick else 3)),
        ("batched env", lambda: st.bench_batched_env(40 if quick else 400, 1 if quick else 3)),
        ("batched env, randomised", lambda: st.bench_randomised_env(30 if quick else 300, 1 if quick else 3)),
        ("training", lambda: bench_training(4096 if quick else 32_768, figures.get("raw_rollout_steps_per_s"))),
    ]


def _print_report(figures: dict, targets: list, out_path: str) -> None:
    width = max(map(len, figures))
    for k, v in figures.items():
        print(f"  {k:<{width}}  {v:12.4f}" if isinstance(v, float) else f"  {k:<{width}}  {v!s:>12}")
    print("\ntargets:")
    for key, op, bound, v, ok, what in targets:
        print(f"  {'met    ' if ok else 'NOT MET'}  {key} = {v:.3f} (target {op} {bound}): {what}")
    print(f"written {out_path}")


def main(argv=None) -> int:
    parser = OneLineParser(prog="python -m policies.bench", description=__doc__.split("\n")[0])
    parser.add_argument("--out", default="build/bench.json")
    parser.add_argument("--quick", action="store_true", help="shorter runs (a smoke test, not figures to report)")
    parser.add_argument("--compute-scale", type=scale_arg, default=1.0, metavar="K",
                        help="the loop's and the localisation's stages stretched K× (a slower robot computer)")
    args = parser.parse_args(argv)
    figures: dict = {"compute_scale": args.compute_scale}
    for name, fn in sections(args.quick, figures, args.compute_scale):
        print(f"[bench] {name} …", file=sys.stderr, flush=True)
        t0 = time.perf_counter()
        figures.update(fn())
        print(f"[bench] {name}: {time.perf_counter() - t0:.0f} s", file=sys.stderr, flush=True)
    targets = check_targets(figures, args.compute_scale)
    figures["targets_met"] = all(r[4] for r in targets)
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    with open(args.out, "w") as fh:
        strict_json.dump(figures, fh, indent=2, sort_keys=True)
    _print_report(figures, targets, args.out)
    return 0 if figures["targets_met"] or args.quick else 1


if __name__ == "__main__":
    raise SystemExit(main())

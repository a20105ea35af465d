"""The GIL's effect on the tick, measured: the daemon at real time at 30 fps with its localisation worker thread,
at several GIL switch intervals (`rates.gil_switch_ms`), against detection inline in the tick, and with the
other threads a run may have (the live view, the camera-frame log) beside it. Run after run in one process,
interleaved `--repeat` times, so the machine's slow spells fall on every mode alike.

    python -m sim_harness.gil_probe --duration 20 --repeat 2 --json build/gil_probe.json

Per mode (the worst of its runs by tick p99): the tick's compute p50/p99/max and deadline misses, tick-start
lateness p99, the pose age at use p50 and the worker's compute per frame p50 (docs/performance.md, "The GIL").
"""
from __future__ import annotations

import math
import os
import sys
import tempfile
from dataclasses import dataclass

from firmware_py import strict_json
from firmware_py.cli_args import OneLineParser, positive_float, positive_int
from firmware_py.config import load_config, with_changes
from sim_harness.harness import Harness, with_overrides

CONFIG_30FPS = os.path.join(os.path.dirname(__file__), "configs", "harness_30fps.yaml")


@dataclass(frozen=True)
class Mode:
    name: str
    worker: str  # localization.worker
    switch_ms: float  # rates.gil_switch_ms
    others: bool = False  # the live view (no client) and every 3rd camera frame to the log, beside the loop


MODES = (Mode("inline, 5 ms", "inline", 5.0), Mode("worker, 5 ms", "thread", 5.0), Mode("worker, 1 ms", "thread", 1.0),
         Mode("worker, 0.5 ms", "thread", 0.5), Mode("worker, 1 ms, live + camera log", "thread", 1.0, others=True))


def run_mode(mode: Mode, duration_s: float) -> dict:
    cfg = with_overrides(load_config(CONFIG_30FPS), controller="los", path="circle:r=2", start=[-0.25, 2.0, math.pi],
                         duration=duration_s, target_distance=1e5, camera_frames=3 if mode.others else None)
    cfg = with_changes(cfg, {"localization.worker": mode.worker, "rates.gil_switch_ms": mode.switch_ms}, "the probe")
    with tempfile.TemporaryDirectory() as tmp:
        h = Harness(cfg, CONFIG_30FPS, tmp, record=True, log_stream=open(os.devnull, "w"), realtime=True,  # noqa: SIM115
                    live="127.0.0.1:0" if mode.others else None)
        s = h.run().summary
    d = s["daemon"]
    return {"tick_p50_ms": d["tick_p50_ms"], "tick_p99_ms": d["tick_p99_ms"], "tick_max_ms": d["tick_max_ms"],
            "deadline_misses": d["deadline_misses"], "tick_start_late_p99_ms": s.get("tick_start_late_p99_ms"),
            "pose_age_p50_ms": d["pose_age_p50_ms"], "localisation_p50_ms": d["localisation"]["compute_p50_ms"]}


def probe(duration_s: float, repeats: int, modes=MODES) -> dict[str, dict]:
    worst: dict[str, dict] = {}
    total = repeats * len(modes)
    for i in range(total):
        mode = modes[i % len(modes)]
        print(f"[{i + 1}/{total}] {mode.name}", file=sys.stderr, flush=True)
        figures = run_mode(mode, duration_s)
        if mode.name not in worst or figures["tick_p99_ms"] > worst[mode.name]["tick_p99_ms"]:
            worst[mode.name] = figures
    sys.setswitchinterval(0.005)  # the interpreter's default again (each run set its own)
    return worst


def main(argv=None) -> int:
    p = OneLineParser(prog="python -m sim_harness.gil_probe", description=__doc__.split("\n")[0])
    p.add_argument("--duration", type=positive_float, default=20.0, help="real seconds per run (default 20)")
    p.add_argument("--repeat", type=positive_int, default=2, help="interleaved runs of every mode (default 2)")
    p.add_argument("--json", help="write the figures here")
    args = p.parse_args(argv)
    load = os.getloadavg()[0]
    result = {"load_average_at_start": load, "modes": probe(args.duration, args.repeat)}
    if args.json:
        os.makedirs(os.path.dirname(args.json) or ".", exist_ok=True)
        with open(args.json, "w") as fh:
            strict_json.dump(result, fh, indent=2)
    for name, f in result["modes"].items():
        print(f"  {name:<34} " + "  ".join(f"{k} {v:.2f}" if isinstance(v, float) else f"{k} {v}" for k, v in f.items()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

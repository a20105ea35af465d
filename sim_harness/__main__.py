"""python -m sim_harness run: the unchanged daemon in the MuJoCo harness (lock-step on the simulated clock)."""
from __future__ import annotations

import dataclasses
import sys

from firmware_py import strict_json
from firmware_py.cli import _input_errors
from firmware_py.cli_args import (
    CAMERA_FRAMES_HELP,
    LIVE_HELP,
    OneLineParser,
    bad_input,
    float_in,
    float_list,
    live_address,
    non_negative_int,
    path_spec,
)
from firmware_py.config import TaskCfg, load_config
from firmware_py.daemon.signals import install_stop_handlers
from firmware_py.paths import PathSpecError
from firmware_py.sdnotify import Notifier
from firmware_py.telemetry.live import LiveUnavailable
from sim_harness.config import HarnessCfg
from sim_harness.faults import FaultSpecError
from sim_harness.harness import DEFAULT_CONFIG, Harness, with_overrides
from sim_harness.hil import HilSpecError, parse_hil_spec

_start = float_list(3, "X,Y,YAW (metres, metres, radians)")


def _in_config_range(section, key: str):
    """An argparse type for a flag that overrides a config key: the key's own range (one source of truth)."""
    meta = next(f.metadata for f in dataclasses.fields(section) if f.name == key)
    return float_in(meta["lo"], meta["hi"])


def print_table(summary: dict, run_dir: str | None, wall_s: float) -> None:
    keys = ["path", "controller", "duration_s", "final_state", "converged", "convergence_time_s",
            "cross_track_mean_m", "cross_track_p95_m", "cross_track_max_m", "progress_m", "head_swing_p95_rad",
            "pan_abs_max_rad", "marker_visible_frac", "localization_error_mean_m", "localization_error_p95_m",
            "tick_p99_ms", "deadline_misses", "pose_age_p99_ms", "compute_scale", "reached_target", "time_to_target_s", "speed_along_path_m_s"]
    width = max(map(len, keys))
    for k in keys:
        v = summary.get(k)
        text = f"{v:.3f}" if isinstance(v, float) else str(v)
        print(f"  {k:<{width}}  {text}")
    print(f"  {'simulated in':<{width}}  {wall_s:.1f} s wall clock")
    print(f"run log: {run_dir}" if run_dir else "run log: none (run directory unavailable)")


def cmd_run(args) -> int:
    config_path = args.config or DEFAULT_CONFIG
    try:
        hil = parse_hil_spec(args.hil) if args.hil else None
    except HilSpecError as exc:
        return bad_input(str(exc))
    try:
        cfg = load_config(config_path)
        if cfg.harness is None:  # e.g. robot.yaml: its devices are real ports, and it has no start or duration
            return bad_input(f"{config_path}: harness: missing (expected a harness config with `harness` and `sim` "
                             f"sections, such as sim_harness/configs/harness.yaml)")
        cfg = with_overrides(cfg, controller=args.controller, policy=args.policy,
                             path=args.path, start=args.start, duration=args.duration, faults=args.faults,
                             target_distance=args.target_distance, perturb=args.perturb, camera=args.camera,
                             camera_frames=args.camera_frames, compute_scale=args.compute_scale)
        harness = Harness(cfg, config_path, args.out, True, sys.stderr, realtime=args.realtime, hil=hil,
                          live=args.live)
    except (PathSpecError, FaultSpecError, LiveUnavailable, *_input_errors()) as exc:
        return bad_input(str(exc))
    except (ValueError, OSError) as exc:  # --hil: a port that cannot be opened, a fault on a real device
        if hil is None:
            raise
        return bad_input(str(exc))
    harness.daemon.notifier = Notifier.from_env()  # the same sd_notify protocol as on the robot
    install_stop_handlers(harness.daemon)
    run = harness.run()
    harness.daemon.notifier.stopping()
    summary = {k: v for k, v in run.summary.items() if k != "daemon"}
    if args.json:
        print(strict_json.dumps({**summary, "run_dir": run.run_dir}, indent=2))
    else:
        print_table(summary, run.run_dir, run.wall_s)
    return 0


def main(argv=None) -> int:
    parser = OneLineParser(prog="python -m sim_harness", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run the daemon against the simulated robot and print its tracking figures")
    run.add_argument("--config", help="harness config (default: sim_harness/configs/harness.yaml)")
    run.add_argument("--controller", choices=["policy", "los", "gait"], help="override controller.kind")
    run.add_argument("--policy", help="ONNX policy file (with --controller policy)")
    run.add_argument("--path", type=path_spec, help="line:y=Y | sine:a=A,w=W,phi=PHI | circle:r=R")
    run.add_argument("--start", type=_start, help="head start pose X,Y,YAW (m, m, rad); write --start=-1,0,0 "
                     "when X is negative")
    run.add_argument("--target-distance", type=_in_config_range(TaskCfg, "target_distance_m"), help="arc length from the start to the target point, m")
    run.add_argument("--duration", type=_in_config_range(HarnessCfg, "duration_s"), help="simulated seconds")
    run.add_argument("--faults", help="fault spec, e.g. camera_drop:rate=0.3;marker_occlusion:t=10-13")
    run.add_argument("--perturb", help="perturbation knobs KEY=VALUE[,KEY=VALUE...], e.g. mass=1.2,camera_fps=15 "
                     "(lateral_friction, axial_friction, mass, servo_speed, servo_torque: scales; "
                     "joint_zero_error_rad, camera_latency_s, camera_fps, pose_noise_m; the camera twin's exposure_ms; "
                     "docs/harness.md)")
    run.add_argument("--camera", choices=["harness", "realsense"],
                     help="the camera the daemon reads: the rendering twin (harness, the default) or the same frames "
                          "and a simulated gyro through librealsense's software device into the realsense driver")
    run.add_argument("--compute-scale", type=_in_config_range(HarnessCfg, "compute_scale"), metavar="K",
                     help="every stage's compute stretched to K× (busy-waited), the tick's and the localisation "
                          "worker's, to stand for a slower robot computer; in lock-step the worker's results come "
                          "K × a fixed modelled cost after their frame (docs/performance.md)")
    run.add_argument("--out", help="run root directory (default: logging.run_root_dir of the config)")
    run.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    run.add_argument("--realtime", action="store_true", help="pace the loop at real time (soak runs)")
    run.add_argument("--hil", help="hardware in the loop: pan=PORT[,joints=PORT], the real device on PORT behind "
                     "a pass-through proxy (implies --realtime)")
    run.add_argument("--live", type=live_address, metavar="HOST:PORT", help=LIVE_HELP)
    run.add_argument("--camera-frames", type=non_negative_int, metavar="N", help=CAMERA_FRAMES_HELP)
    run.set_defaults(func=cmd_run)
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())

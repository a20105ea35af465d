"""`python -m firmware_py run|check|detect`: the daemon, the device self-test and the marker detector.

Bad input (config, policy, intrinsics, marker map) is one line on stderr and exit code 2, never a traceback.
Exit codes of `run`: 0 goal reached or stopped on request, 1 fault (safe state reached), 2 bad input,
3 stopped safely without ever localising (no marker found).
"""
from __future__ import annotations

import argparse
import math
import sys

from firmware_py import strict_json
from firmware_py.cli_args import (
    CAMERA_FRAMES_HELP,
    LIVE_HELP,
    OneLineParser,
    bad_input,
    live_address,
    non_negative_int,
    positive_float,
)
from firmware_py.config import ConfigError, load_config
from firmware_py.controllers.onnx_policy import PolicyLoadError
from firmware_py.daemon.clock import MonotonicClock
from firmware_py.daemon.daemon import Daemon
from firmware_py.daemon.factory import build_controller, build_devices, build_localisation
from firmware_py.daemon.links import Devices
from firmware_py.daemon.session import Session, open_session, start_live, with_logging_overrides
from firmware_py.daemon.signals import install_stop_handlers
from firmware_py.devices.base import DeviceError
from firmware_py.input_file import InputFileError
from firmware_py.localization.detect_cli import main as detect_main
from firmware_py.preflight import ExerciseSettings, as_json, format_table, run_preflight
from firmware_py.sdnotify import Notifier
from firmware_py.telemetry.live import LiveUnavailable

_bad_input = bad_input  # the name sim_harness and older callers use


# The exception types that mean 'the user gave us something unusable' (exit 2, one line).
INPUT_ERRORS: tuple[type[Exception], ...] = (ConfigError, PolicyLoadError, InputFileError)
_RUN_INPUT_ERRORS: tuple[type[Exception], ...] = (*INPUT_ERRORS, LiveUnavailable)


def _input_errors() -> tuple[type[Exception], ...]:
    """INPUT_ERRORS (the name sim_harness uses)."""
    return INPUT_ERRORS


def cmd_run(args: argparse.Namespace) -> int:
    try:
        cfg = with_logging_overrides(load_config(args.config), args.live, args.camera_frames)
        controller = build_controller(cfg)
        clock = MonotonicClock()
        localizer = build_localisation(cfg, clock.now)
        live = start_live(cfg)
    except _RUN_INPUT_ERRORS as exc:
        return _bad_input(str(exc))
    session = open_session(cfg, args.config, getattr(controller, "card", None), run_root=args.run_root, live=live)
    notifier = Notifier.from_env()
    try:
        devices = build_devices(cfg, clock.now)
    except (DeviceError, ValueError) as exc:
        session.log.error("devices_unavailable", error=str(exc))
        session.finish({"final_state": "safe", "exit_code": 1, "error": str(exc)})
        return 1
    daemon = Daemon(cfg, devices, controller, localizer, clock, session.recorder, session.log, notifier)
    install_stop_handlers(daemon)
    code = 1
    try:
        daemon.open()
        code = daemon.run(args.duration)
    except DeviceError as exc:
        session.log.error("startup_failed", error=f"{type(exc).__name__}: {exc}")
        daemon.go_safe(f"startup failed: {exc}", code=1)
        code = 1
    except BaseException as exc:  # a bug outside the tick, or KeyboardInterrupt: the safe pose before the exit
        code = daemon.fail(exc)
        if not isinstance(exc, Exception):
            raise
    finally:
        _finish_run(daemon, session, notifier, devices, code)
    return code


def _finish_run(daemon: Daemon, session: Session, notifier: Notifier, devices: Devices, code: int) -> None:
    """Summary, telemetry closed, ports closed: each step on its own, so a failing one cannot keep the ports
    open (the servos would hold whatever they were last sent)."""
    try:
        notifier.stopping()
        summary = daemon.summary()
        session.log.info("run_finished", final_state=summary["final_state"], exit_code=code)
        session.finish(summary)
    finally:
        devices.close_all()
        daemon.loc.close()  # the localisation worker's thread stopped before its detector is freed


def cmd_check(args: argparse.Namespace) -> int:
    """The pre-flight (firmware_py/preflight.py): every file and device `run` would use; exit 1 on a failed
    check, 2 when the config itself cannot be read."""
    try:
        cfg = load_config(args.config)
    except ConfigError as exc:
        return _bad_input(str(exc))
    exercise = ExerciseSettings(joint_stroke_rad=math.radians(args.stroke_deg)) if args.exercise else None
    rows = run_preflight(cfg, exercise, clock=MonotonicClock().now)
    print(strict_json.dumps(as_json(rows), indent=2) if args.json else format_table(rows))
    return 0 if all(r.ok for r in rows) else 1


def main(argv: list[str] | None = None) -> int:
    parser = OneLineParser(prog="python -m firmware_py", description=__doc__.split("\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run the daemon (the robot's control loop)")
    run.add_argument("--config", required=True, help="YAML config (firmware_py/configs/robot.yaml)")
    run.add_argument("--duration", type=positive_float, default=None, help="stop safely after this many seconds")
    run.add_argument("--run-root", default=None, help="override logging.run_root_dir")
    run.add_argument("--live", type=live_address, metavar="HOST:PORT", help=LIVE_HELP)
    run.add_argument("--camera-frames", type=non_negative_int, metavar="N", help=CAMERA_FRAMES_HELP)
    run.set_defaults(func=cmd_run)
    check = sub.add_parser("check", help="pre-flight: load the policy, intrinsics and marker map, open each device")
    check.add_argument("--config", required=True)
    check.add_argument("--exercise", action="store_true",
                       help="also move: the pan through ±30°, each joint a few degrees, one at a time, slowly")
    check.add_argument("--stroke-deg", type=float, default=5.0, help="joint stroke of --exercise, degrees")
    check.add_argument("--json", action="store_true", help="print the report as one JSON object")
    check.set_defaults(func=cmd_check)
    detect = sub.add_parser("detect", help="detect AprilTags in an image", add_help=False)
    detect.set_defaults(func=None)
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["detect"]:
        return detect_main(argv[1:])
    args = parser.parse_args(argv)
    return args.func(args)

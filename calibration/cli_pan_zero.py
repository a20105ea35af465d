"""`python -m calibration pan-zero`: find devices.pan.zero_ticks with the head held square to a marker,
and with --write store it in the config."""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass

from calibration import cli_common as common
from calibration import cli_session as session
from calibration.cli_common import CalibrationRefused, InputError
from calibration.config_edit import PAN_ZERO_KEY
from calibration.pan_zero import (
    DEFAULT_POSITIONS_DEG,
    MAX_RESIDUAL_DEG,
    METHODS,
    PanZero,
    PanZeroError,
    check,
    measure_pan_zero,
)
from firmware_py.config import Config
from firmware_py.input_file import InputFileError
from firmware_py.localization.detector import TagDetector
from firmware_py.localization.intrinsics import CameraIntrinsics, load_intrinsics
from firmware_py.localization.marker_map import MarkerMap, load_marker_map

NAME = "pan-zero"


def add_parser(sub) -> None:
    z = sub.add_parser(
        NAME,
        help="AX-12A position at which the camera looks straight along the head",
        description="With the head held square to a marker (on its centre line, facing it), turn the pan "
        "through a few positions, measure the marker, and find devices.pan.zero_ticks. Prints the result; "
        "--write stores it in the config (that one value, comments kept). Stop the controller first.",
    )
    z.add_argument("--config", type=common.existing_file, required=True, metavar="FILE.yaml", help="robot config")
    z.add_argument("--write", action="store_true", help="write devices.pan.zero_ticks into the config")
    z.add_argument("--marker-id", type=int, metavar="ID", help="the marker to use (default: the one in view)")
    z.add_argument(
        "--method", choices=METHODS, default="theta",
        help="theta: the tag's rotation θ_ac (head square to the board); bearing: the tag centre's position "
        "(head also on the tag's centre line, ~100x less noise) (theta)",
    )
    z.add_argument(
        "--positions", type=common.degrees_list, default=DEFAULT_POSITIONS_DEG, metavar="DEG,...",
        help="pan positions, driver degrees (" + ",".join(f"{v:g}" for v in DEFAULT_POSITIONS_DEG) + ")",
    )
    z.add_argument("--frames", type=common.positive_int, default=5, metavar="N", help="frames per position (5)")
    z.add_argument(
        "--max-residual-deg", type=common.positive_float, metavar="DEG",
        help="refuse above this RMS residual (theta {theta:g}, bearing {bearing:g})".format(**MAX_RESIDUAL_DEG),
    )
    z.add_argument("--yes", action="store_true", help="do not wait for Enter before moving")


@dataclass(frozen=True)
class _Inputs:
    cfg: Config
    intrinsics: CameraIntrinsics
    marker_map: MarkerMap


def run(args: argparse.Namespace, inject: dict) -> int:
    io = session.TechnicianIO.from_inject(inject)
    inputs = _load_inputs(args)
    session.confirm(io, _instructions(args, inputs.marker_map), args.yes)
    result = _measure(args, inputs, io, inject)
    _report(result, io)
    try:
        residual = math.radians(args.max_residual_deg) if args.max_residual_deg else None
        check(result, inputs.cfg.pan.limit_rad, residual)
    except PanZeroError as e:
        raise CalibrationRefused(f"{e}; '{args.config}' not written") from None
    new = result.zero_ticks_int
    changes = {} if new == inputs.cfg.devices.pan.zero_ticks else {PAN_ZERO_KEY: new}
    session.write_back(io, args.config, changes, args.write)
    return 0


def _load_inputs(args: argparse.Namespace) -> _Inputs:
    """The config, its intrinsics and marker map, checked against each other and --marker-id."""
    cfg = common.load_robot_config(args.config)
    loc = cfg.localization
    try:
        intr = load_intrinsics(loc.intrinsics_file)
        mm = load_marker_map(loc.marker_map_file)
    except InputFileError as e:
        raise InputError(f"--config: {e}") from None
    cam_cfg = cfg.devices.camera
    if (intr.width, intr.height) != (cam_cfg.width, cam_cfg.height):
        raise InputError(f"--config: the intrinsics are for {intr.width}x{intr.height}, the camera streams "
                         f"{cam_cfg.width}x{cam_cfg.height}: calibrate the camera at the stream's size first")
    if args.marker_id is not None and args.marker_id not in mm:
        raise InputError(f"--marker-id: {args.marker_id} is not in the marker map {loc.marker_map_file}")
    return _Inputs(cfg, intr, mm)


def _instructions(args: argparse.Namespace, mm: MarkerMap) -> list[str]:
    span = max(abs(v) for v in args.positions)
    which = f"marker {args.marker_id}" if args.marker_id is not None else "one marker of the map"
    return [
        "Pan zero: the AX-12A position at which the camera looks straight along the head.",
        "  1. Stop the controller (sudo systemctl stop snake-controller): it holds the ports and the camera.",
        f"  2. Put the head module in the jig in front of {which} ({mm.tag_family}, {mm.tag_size_m * 1000:.0f} mm):",
        "     the head's long axis perpendicular to the board and through the tag's centre (the centre ticks on",
        "     the sheet), the camera 0.5-1.5 m from the tag, the tag centre near camera height, nothing else",
        "     tagged in view. Hold the head still (the jig or a hand on the module behind it).",
        f"  3. The camera will turn to ±{span:g}° and back to its configured zero.",
    ]


def _measure(args: argparse.Namespace, inputs: _Inputs, io: session.TechnicianIO, inject: dict) -> PanZero:
    """Turn the pan through --positions and fit its zero; the devices are closed whatever happens."""
    cfg, mm = inputs.cfg, inputs.marker_map
    pan, camera = session.pan_and_camera(cfg, inject, io.clock)
    detector = TagDetector(mm.tag_family, quad_decimate=1.0)
    try:
        with session.device_errors():
            try:
                camera.open()
                pan.open()
                pan.torque(True)
                return measure_pan_zero(
                    pan, camera, detector, inputs.intrinsics, mm.tag_size_m,
                    camera_ahead_m=cfg.robot.camera_ahead_of_pan_axis_m, method=args.method,
                    marker_id=args.marker_id, positions_deg=args.positions, frames=args.frames,
                    sleep=io.sleep, clock=io.clock, say=io.say)
            finally:
                detector.close()
                session.close_quietly(pan, camera)
    except PanZeroError as e:
        raise CalibrationRefused(f"{e}; '{args.config}' not written") from None


def _report(result: PanZero, io: session.TechnicianIO) -> None:
    other = "bearing" if result.method == "theta" else "theta"
    io.say(f"pan zero ({result.method}): the camera looks straight along the head at driver angle "
           f"{math.degrees(result.offset_rad):+.2f}° -> zero_ticks {result.zero_ticks:.1f} (was "
           f"{result.old_zero_ticks:g}); residual {math.degrees(result.residual_rad):.2f}° over "
           f"{len(result.samples)} positions, slope {result.slope:.3f}; by {other}: "
           f"{math.degrees(result.other_offset_rad):+.2f}°")
    if result.missed_deg:
        io.say("  marker not seen at " + ", ".join(f"{v:g}°" for v in result.missed_deg))

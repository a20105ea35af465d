"""`python -m calibration intrinsics`: camera intrinsics from board views (a folder of images or a live
camera), written as OpenCV FileStorage YAML and as a ROS camera_info beside it."""

from __future__ import annotations

import argparse
import datetime as dt
import os
import sys

import cv2

from calibration import cli_common as common
from calibration.boards import BOARD_FORMS, Board
from calibration.capture import (
    MIN_MOVE_FRAC,
    Display,
    ViewCollector,
    collect_live,
    frames_from_camera,
    list_images,
)
from calibration.cli_common import InputError
from calibration.cli_intrinsics_device import run_from_device
from calibration.intrinsics import REJECT_FACTOR, CalibrationFailed, Solution, View, calibrate, check_rms
from calibration.progress import Progress
from firmware_py.localization.intrinsics import (
    CameraIntrinsics,
    camera_info_path,
    write_camera_info,
    write_intrinsics,
)

NAME = "intrinsics"
DISTORTION_NAMES = ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6")  # OpenCV's order


def add_parser(sub) -> None:
    i = sub.add_parser(
        NAME,
        help="camera intrinsics from chessboard/charuco views",
        description="Calibrate the camera from board views (a folder of images or a live camera) and "
        "write an OpenCV FileStorage YAML. Exit 2 on bad input, 3 when the result is not good enough "
        "(the output file is then left untouched).",
    )
    src = i.add_mutually_exclusive_group(required=True)
    src.add_argument("--images", type=common.directory, metavar="DIR", help="folder of board images (png, jpg, ...)")
    src.add_argument("--camera", metavar="DEVICE", help="live capture: V4L2 index (0) or device path/URL")
    src.add_argument("--from-device", nargs="?", const="", metavar="SERIAL",
                     help="a RealSense's factory intrinsics (no board; SERIAL: which camera, default the first)")
    i.add_argument("--board", type=common.board, metavar="SPEC", help=BOARD_FORMS + " (not with --from-device)")
    dst = i.add_mutually_exclusive_group(required=True)
    dst.add_argument("--out", metavar="FILE.yaml", help="intrinsics file to write")
    dst.add_argument(
        "--config", type=common.existing_file, metavar="ROBOT.yaml",
        help="write the config's localization.intrinsics_file instead, and check the image size against its "
        "devices.camera (live: capture at that size)",
    )
    i.add_argument("--min-views", type=common.positive_int, default=10, metavar="N", help="usable views needed (10)")
    i.add_argument("--max-rms", type=common.positive_float, default=1.0, metavar="PX", help="RMS limit, pixels (1.0)")
    i.add_argument(
        "--reject-factor", type=common.positive_float, default=REJECT_FACTOR, metavar="K",
        help=f"drop views whose RMS exceeds K × the median view's ({REJECT_FACTOR:g})",
    )
    i.add_argument("--fix-k3", action="store_true", help="fix k3 = 0 (narrow lenses, few views: avoids overfit)")
    i.add_argument("--camera-size", type=common.image_size, metavar="WxH", help="live: request this capture resolution")
    i.add_argument(
        "--min-move", type=common.positive_float, default=MIN_MOVE_FRAC, metavar="FRAC",
        help=f"live: a new view must move by FRAC of the image diagonal ({MIN_MOVE_FRAC:g})",
    )
    i.add_argument("--save-views", metavar="DIR", help="live: save the captured views here (reuse with --images)")


def run(args: argparse.Namespace, inject: dict) -> int:
    stream_size = _output_from_config(args) if args.config else None
    if os.path.isdir(args.out):  # found out before a capture session, not after it
        raise InputError(f"--out: '{args.out}' is a directory; expected a file name such as intrinsics.yaml")
    if args.from_device is not None:
        return run_from_device(args, stream_size, inject)
    if args.board is None:
        raise InputError("--board: required with --images or --camera (e.g. chessboard:9x6:0.025)")
    if args.images:
        views, size, missed = _views_from_images(args.images, args.board)
    else:
        views, size, missed = _views_from_camera(args)
    try:
        sol = calibrate(views, size, args.min_views, args.reject_factor, args.fix_k3)
        print_summary(sol, missed)
        check_rms(sol, args.max_rms)
    except CalibrationFailed as e:
        print(f"calibration failed: {e}; '{args.out}' not written", file=sys.stderr)
        return common.EXIT_QUALITY
    if stream_size is not None and tuple(size) != stream_size:
        raise InputError(f"the views are {size[0]}x{size[1]} but {args.config} streams "
                         f"{stream_size[0]}x{stream_size[1]}: calibrate at the stream's size; '{args.out}' not written")
    _write(args.out, sol, size, args.board)
    return 0


def _output_from_config(args: argparse.Namespace) -> tuple[int, int]:
    """--config: write the intrinsics file the daemon loads; capture at (and check against) its stream size.

    The files the config names need not exist yet: this step writes the intrinsics one."""
    cfg = common.load_robot_config(args.config, require_files=False)
    args.out = cfg.localization.intrinsics_file  # resolved against the config's folder by the loader
    stream_size = (cfg.devices.camera.width, cfg.devices.camera.height)
    args.camera_size = args.camera_size or stream_size
    return stream_size


def _views_from_images(folder: str, board: Board) -> tuple[list[View], tuple[int, int] | None, list[str]]:
    """The board's detections in each image of `folder`, the image size, and the images without a board."""
    paths = list_images(folder)
    if not paths:
        raise InputError(f"--images: no images (png, jpg, bmp, tif) in '{folder}'")
    detect = board.detector()
    views, size, missed = [], None, []
    bar = Progress(len(paths), "detecting")
    for n, path in enumerate(paths, 1):
        name = os.path.basename(path)
        bar.update(n - 1, name)
        gray = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
        if gray is None:
            raise InputError(f"--images: '{path}' is not a readable image")
        this_size = (gray.shape[1], gray.shape[0])
        if size is not None and this_size != size:
            raise InputError(f"--images: '{name}' is {this_size[0]}x{this_size[1]}, the first image "
                             f"{size[0]}x{size[1]}; one calibration per resolution")
        size = this_size
        det = detect(gray)
        if det is None:
            missed.append(name)
        else:
            views.append(View(name, det))
    bar.done(f"board found in {len(views)} of {len(paths)}")
    return views, size, missed


def _views_from_camera(args: argparse.Namespace) -> tuple[list[View], tuple[int, int], list[str]]:
    """Views collected live until --min-views distinct ones are in (or the technician stops)."""
    cap = _open_camera(args.camera, args.camera_size)
    display = Display()
    try:
        col = collect_live(frames_from_camera(cap), ViewCollector(args.board, args.min_move), args.min_views,
                           display.show)
    except ValueError as e:  # the resolution changed mid-session
        raise InputError(f"--camera: {e}") from None
    finally:
        display.close()
        cap.release()
    if args.save_views:
        os.makedirs(args.save_views, exist_ok=True)
        for v, frame in zip(col.views, col.frames):
            cv2.imwrite(os.path.join(args.save_views, f"view_{v.name}.png"), frame)
    if col.image_size is None:
        raise InputError(f"--camera: no frames from '{args.camera}'")
    return col.views, col.image_size, []


def _open_camera(camera: str, size: tuple[int, int] | None) -> cv2.VideoCapture:
    device = int(camera) if camera.isdigit() else camera
    # OpenCV logs a WARN per backend it tries; the one-line error below says it better.
    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)
    cap = cv2.VideoCapture(device)
    cv2.utils.logging.setLogLevel(level)
    if not cap.isOpened():
        raise InputError(f"--camera: cannot open '{camera}' (a V4L2 index such as 0, or a device path)")
    if size:
        cap.set(cv2.CAP_PROP_FRAME_WIDTH, size[0])
        cap.set(cv2.CAP_PROP_FRAME_HEIGHT, size[1])
    return cap


def _write(out: str, sol: Solution, size: tuple[int, int], board: Board) -> None:
    """The OpenCV intrinsics file and the ROS camera_info beside it."""
    date = dt.datetime.now().astimezone().isoformat(timespec="seconds")
    k = sol.camera_matrix
    intr = CameraIntrinsics(k[0, 0], k[1, 1], k[0, 2], k[1, 2], tuple(sol.distortion), size[0], size[1],
                            sol.rms, date)
    ros_out = camera_info_path(out)
    try:
        write_intrinsics(out, intr, {"board": board.spec, "views_used": len(sol.used)})
        write_camera_info(ros_out, intr)  # the same calibration for ROS tools (camera_calibration_parsers)
    except OSError as e:
        raise InputError(f"--out: cannot write '{e.filename or out}' ({e.strerror})") from None
    print(f"wrote {out} (OpenCV) and {ros_out} (ROS camera_info)")


def print_summary(sol: Solution, missed: list[str]) -> None:
    k, d = sol.camera_matrix, sol.distortion
    rej = ", ".join(f"{n} {e:.2f} px" for n, e in sol.rejected)
    print(
        f"views: {len(sol.used)} used, {len(sol.rejected)} rejected"
        + (f" ({rej})" if rej else "")
        + (f", board not found in {len(missed)}: {', '.join(missed)}" if missed else "")
    )
    worst = max(sol.view_errors.items(), key=lambda kv: kv[1])
    print(
        f"RMS {sol.rms:.3f} px (worst view {worst[0]} {worst[1]:.3f} px), image coverage "
        f"{100 * sol.coverage:.0f}%, image {sol.image_size[0]}x{sol.image_size[1]}"
    )
    print(f"fx {k[0, 0]:.2f}  fy {k[1, 1]:.2f}  cx {k[0, 2]:.2f}  cy {k[1, 2]:.2f} (px)")
    print("distortion " + "  ".join(f"{n} {v:.5g}" for n, v in zip(DISTORTION_NAMES, d)))
    if sol.coverage < 0.5:
        print("note: the views cover under half of the image; add views with the board near the edges and corners")

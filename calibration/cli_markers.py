"""`python -m calibration markers`: one print-ready AprilTag sheet per marker of the map (PNG and PDF)."""

from __future__ import annotations

import argparse

from calibration import cli_common as common
from calibration.cli_common import InputError
from calibration.markers import check_printable, write_sheets
from firmware_py.localization.marker_map import MarkerMapError, load_marker_map

NAME = "markers"


def add_parser(sub) -> None:
    m = sub.add_parser(
        NAME,
        help="print-ready AprilTag sheets from a marker map",
        description="Write one print-ready sheet per marker of the map: the tag at true size at --dpi, white "
        "quiet zone, id/family/size text, cut and placement marks. PNG (with its DPI recorded) and PDF.",
    )
    src = m.add_mutually_exclusive_group(required=True)
    src.add_argument("--map", type=common.existing_file, metavar="MARKERS.yaml", help="marker map")
    src.add_argument("--config", type=common.existing_file, metavar="ROBOT.yaml",
                     help="the config's localization.marker_map_file")
    m.add_argument("--out", required=True, metavar="DIR", help="output folder (created)")
    m.add_argument("--dpi", type=common.positive_int, default=300, help="printer resolution, dots per inch (300)")
    m.add_argument("--no-pdf", action="store_true", help="PNG only")


def run(args: argparse.Namespace, inject: dict) -> int:
    if args.config:  # the sheets may be printed before the camera is calibrated: its file need not exist yet
        args.map = common.load_robot_config(args.config, require_files=False).localization.marker_map_file
    try:
        mm = load_marker_map(args.map)
        check_printable(mm, args.map)
    except MarkerMapError as e:
        raise InputError(str(e)) from None
    for path in write_sheets(mm, args.out, args.dpi, pdf=not args.no_pdf):
        print(f"wrote {path}")
    return 0

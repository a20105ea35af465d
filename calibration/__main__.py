"""python -m calibration {intrinsics,markers,pan-zero,servo-trim} ... (see --help).

One module per subcommand (cli_intrinsics, cli_markers, cli_pan_zero, cli_servo_trim: its flags and its
run); this one builds the parser and maps the errors to exit codes (calibration/cli_common.py lists them).
"""

from __future__ import annotations

import argparse
import sys

from calibration import cli_intrinsics, cli_markers, cli_pan_zero, cli_servo_trim
from calibration.cli_common import (
    EXIT_DEVICE,
    EXIT_INPUT,
    EXIT_QUALITY,
    Abandoned,
    CalibrationRefused,
    DeviceFailed,
    InputError,
    OneLineParser,
)

SUBCOMMANDS = {m.NAME: m for m in (cli_intrinsics, cli_markers, cli_pan_zero, cli_servo_trim)}


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="python -m calibration", description="Calibration tools of the snake robot.")
    sub = p.add_subparsers(dest="command", required=True, metavar="{" + ",".join(SUBCOMMANDS) + "}")
    for module in SUBCOMMANDS.values():
        module.add_parser(sub)
    return p


def main(argv=None, **inject) -> int:
    """`inject` (tests, the harness): pan, camera, bus (unopened device objects) and ask, say, sleep, clock;
    realsense_devices (where `intrinsics --from-device` finds cameras: a software device)."""
    args = build_parser().parse_args(argv)
    try:
        return SUBCOMMANDS[args.command].run(args, inject)
    except InputError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_INPUT
    except CalibrationRefused as e:
        print(f"calibration failed: {e}", file=sys.stderr)
        return EXIT_QUALITY
    except Abandoned as e:
        print(f"stopped: {e}", file=sys.stderr)
        return EXIT_QUALITY
    except DeviceFailed as e:
        print(f"device error: {e}", file=sys.stderr)
        return EXIT_DEVICE


if __name__ == "__main__":
    sys.exit(main())

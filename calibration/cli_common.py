"""What the `python -m calibration` subcommands share: exit codes, the errors that map to them, the parser
that fails in one line, the argument types, and reading the robot config.

Exit codes: 0 done; 2 bad input (option, file, board spec, marker map, config); 3 calibration not good
enough (too few usable views, RMS over the limit, pan-zero fit refused) or abandoned by the technician - the
output file is then left as it was; 4 a device failed (not found, timeout, ...).
"""

from __future__ import annotations

import argparse
import math
import os

from calibration.boards import BoardSpecError, parse_board
from firmware_py.config import Config, ConfigError, load_config

EXIT_INPUT = 2
EXIT_QUALITY = 3
EXIT_DEVICE = 4


class InputError(Exception):
    """Bad input: an option, a file, a board spec, a marker map or the config (exit 2)."""


class CalibrationRefused(Exception):
    """The measurement is not good enough to store (exit 3)."""


class Abandoned(Exception):
    """The technician stopped the routine (exit 3)."""


class DeviceFailed(Exception):
    """A device was not found, timed out, ... (exit 4)."""


class OneLineParser(argparse.ArgumentParser):
    """argparse prints the whole usage block on an error; one line naming the problem is easier to act on."""

    def error(self, message):
        self.exit(EXIT_INPUT, f"{self.prog}: error: {message} (see --help)\n")


def load_robot_config(path: str, require_files: bool = True) -> Config:
    """The robot config through the project's loader; its one-line error (file and key) as an InputError.

    require_files=False: the files the config names need not exist yet (the intrinsics step writes one)."""
    try:
        return load_config(path, require_files=require_files)
    except ConfigError as e:
        raise InputError(f"--config: {e}") from None


def board(text: str):
    try:
        return parse_board(text)
    except BoardSpecError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def directory(text: str) -> str:
    if not os.path.isdir(text):
        raise argparse.ArgumentTypeError(f"directory '{text}' does not exist")
    return text


def existing_file(text: str) -> str:
    if not os.path.isfile(text):
        raise argparse.ArgumentTypeError(f"file '{text}' does not exist")
    return text


def image_size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
        if w > 0 and h > 0:
            return w, h
    except ValueError:
        pass
    raise argparse.ArgumentTypeError(f"'{text}' is not WIDTHxHEIGHT in pixels, e.g. 1280x720")


def positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        v = -1.0
    if not (v > 0 and math.isfinite(v)):  # inf would pass every RMS limit; nan, no comparison at all
        raise argparse.ArgumentTypeError(f"'{text}' is not a finite positive number")
    return v


def positive_int(text: str) -> int:
    if not text.isdigit() or int(text) < 1:
        raise argparse.ArgumentTypeError(f"'{text}' is not a positive integer")
    return int(text)


def degrees_list(text: str) -> tuple[float, ...]:
    try:
        vals = tuple(float(v) for v in text.split(","))
    except ValueError:
        vals = ()
    if len(vals) < 3 or not all(abs(v) <= 60 for v in vals):
        raise argparse.ArgumentTypeError(f"'{text}' is not a list of at least 3 angles within ±60°, e.g. -15,0,15")
    return vals


def joint_list(text: str) -> tuple[int, ...]:
    try:
        vals = tuple(int(v) for v in text.split(","))
    except ValueError:
        vals = ()
    if not vals or not all(1 <= v <= 8 for v in vals):
        raise argparse.ArgumentTypeError(f"'{text}' is not a list of joint numbers 1..8, e.g. 1,4")
    return vals

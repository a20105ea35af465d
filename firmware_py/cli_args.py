"""Command-line argument checks shared by every entry point (firmware_py, sim_harness, calibration, policies).

A number flag that takes `nan`, `inf` or a negative duration would run on nonsense and exit 0, so each numeric
flag names its range here; and argparse's usual answer to a bad flag (the whole usage block) becomes one line,
exit code 2, like every other bad input.
"""
from __future__ import annotations

import argparse
import math
import sys
import typing
from collections.abc import Callable

from firmware_py.paths import PathSpecError, parse_path
from firmware_py.telemetry.live import parse_live_address

EXIT_BAD_INPUT = 2


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line on stderr and exit code 2 (its subparsers inherit it)."""

    def error(self, message: str) -> typing.NoReturn:
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message} (see --help)\n")


def bad_input(message: str) -> int:
    """Print the one-line error and return the bad-input exit code."""
    print(f"error: {message}", file=sys.stderr)
    return EXIT_BAD_INPUT


def _number(text: str, what: str) -> float:
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
    return value


def finite_float(text: str) -> float:
    """Any finite number (not nan, not inf)."""
    return _number(text, "a finite number")


def positive_float(text: str) -> float:
    """A finite number > 0."""
    value = _number(text, "a finite number > 0")
    if value <= 0:
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {text!r}")
    return value


def non_negative_float(text: str) -> float:
    """A finite number ≥ 0."""
    value = _number(text, "a finite number ≥ 0")
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a finite number ≥ 0, got {text!r}")
    return value


def float_in(lo: float, hi: float) -> Callable[[str], float]:
    """An argparse type: a finite number in [lo, hi]."""
    what = f"a number in [{lo:g}, {hi:g}]"

    def parse(text: str) -> float:
        value = _number(text, what)
        if not lo <= value <= hi:
            raise argparse.ArgumentTypeError(f"expected {what}, got {text!r}")
        return value

    parse.__name__ = f"number in [{lo:g}, {hi:g}]"
    return parse


def positive_int(text: str) -> int:
    """A whole number ≥ 1 (written as digits: 1e3 and 2.0 are refused, so a typo is not rounded away)."""
    stripped = str(text).strip()
    if not stripped.isdigit() or int(stripped) < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number ≥ 1, got {text!r}")
    return int(stripped)


def non_negative_int(text: str) -> int:
    stripped = str(text).strip()
    if not stripped.isdigit():
        raise argparse.ArgumentTypeError(f"expected a whole number ≥ 0, got {text!r}")
    return int(stripped)


def float_list(count: int, what: str) -> Callable[[str], list[float]]:
    """An argparse type: exactly `count` finite numbers separated by commas, e.g. X,Y,YAW."""

    def parse(text: str) -> list[float]:
        parts = str(text).split(",")
        try:
            values = [float(p) for p in parts]
        except ValueError:
            values = []
        if len(values) != count or not all(math.isfinite(v) for v in values):
            raise argparse.ArgumentTypeError(f"expected {what} ({count} finite numbers), got {text!r}")
        return values

    parse.__name__ = what
    return parse


def live_address(text: str) -> str:
    """--live: HOST:PORT, :PORT or PORT (loopback), checked here so a typo is refused before anything opens."""
    try:
        parse_live_address(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text


LIVE_HELP = ("serve the run's channels live over the Foxglove WebSocket protocol at HOST:PORT (:PORT = loopback; "
             "another address lets anyone on that network watch: docs/operations.md); overrides logging.live")
CAMERA_FRAMES_HELP = ("record every N-th camera frame as JPEG on /camera, with the tags on /camera/annotations "
                      "(0 = off; frames around a lost fix are recorded anyway); overrides logging.camera_every_n")


def path_spec(text: str) -> str:
    """--path SPEC: checked by the one path parser (firmware_py.paths.parse_path), so '' or a typo is refused,
    never silently the config's path."""
    try:
        parse_path(text)
    except PathSpecError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    return text

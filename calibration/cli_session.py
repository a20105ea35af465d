"""What the two routines that move the robot (pan-zero, servo-trim) share: the technician's terminal, the
devices (injected by tests and the harness, else built from the config as the daemon builds them), and
writing the result back into the config."""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass

from calibration.cli_common import Abandoned, DeviceFailed, InputError
from calibration.config_edit import ConfigEditError, Key, describe, dotted, write_config_values
from firmware_py.config import Config, ConfigError
from firmware_py.daemon.factory import build_camera, build_joints, build_pan
from firmware_py.devices.base import DeviceError


@dataclass(frozen=True)
class TechnicianIO:
    ask: Callable[[str], str]
    say: Callable[[str], None]
    sleep: Callable[[float], None]
    clock: Callable[[], float]

    @classmethod
    def from_inject(cls, inject: Mapping) -> TechnicianIO:
        """The terminal and the time, or what a test puts in their place."""
        return cls(ask=inject.get("ask", input), say=inject.get("say", print),
                   sleep=inject.get("sleep", time.sleep), clock=inject.get("clock", time.monotonic))


def confirm(io: TechnicianIO, lines: list[str], yes: bool) -> None:
    """Show the set-up instructions; wait for Enter unless --yes."""
    for line in lines:
        io.say(line)
    if not yes and io.ask("Enter to start, q to quit: ").strip().lower() in ("q", "quit"):
        raise Abandoned("quit before starting: nothing moved, nothing written")


def pan_and_camera(cfg: Config, inject: Mapping, clock):
    """Unopened pan axis and camera: the injected ones, else the config's real devices."""
    return inject.get("pan") or build_pan(cfg), inject.get("camera") or build_camera(cfg, clock)


def joint_bus(cfg: Config, inject: Mapping):
    """The unopened joint bus: the injected one, else the config's Maestro."""
    return inject.get("bus") or build_joints(cfg)


@contextlib.contextmanager
def device_errors() -> Iterator[None]:
    """A device's own error becomes DeviceFailed (exit 4)."""
    try:
        yield
    except DeviceError as e:
        raise DeviceFailed(str(e)) from None


def close_quietly(*devices) -> None:
    for dev in devices:
        with contextlib.suppress(Exception):  # closing must not hide what went wrong
            dev.close()


def write_back(io: TechnicianIO, config_path: str, changes: dict[Key, float], write: bool) -> None:
    """Store `changes` in the config (comments kept), or with write=False say what would be stored."""
    if not changes:
        io.say(f"nothing to change in {config_path}")
        return
    if not write:
        for k, v in changes.items():
            io.say(f"dry run: {dotted(k)} = {v} (rerun with --write to store it in {config_path})")
        return
    try:
        report = write_config_values(config_path, changes)
    except (ConfigEditError, ConfigError) as e:
        raise InputError(f"--config: not written: {e}") from None
    for line in describe(report):
        io.say(f"wrote {line} in {config_path}")

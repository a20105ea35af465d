"""`python -m calibration servo-trim`: the guided per-joint neutral pulse and direction, stored in the
config with --write."""

from __future__ import annotations

import argparse

from calibration import cli_common as common
from calibration import cli_session as session
from calibration.cli_common import Abandoned, InputError
from calibration.config_edit import Key, channel_key
from calibration.servo_trim import JointTrim, TrimAborted, trim_joints

NAME = "servo-trim"
INSTRUCTIONS = [
    "Servo trims: each joint's neutral pulse (modules in line) and direction, one joint at a time.",
    "  1. Stop the controller (sudo systemctl stop snake-controller): it holds the Maestro's port.",
    "  2. Lay the snake out straight on a flat floor (or on blocks, wheels free), head away from you,",
    "     so that the robot's left is your left; keep hands clear of the joints.",
    "  3. Each joint swings ±11° twice: say whether the head side went LEFT first, then nudge it straight.",
]


def add_parser(sub) -> None:
    t = sub.add_parser(
        NAME,
        help="guided neutral pulse and direction of each joint servo",
        description="Swing one joint at a time, ask whether it turned the right way, let the technician nudge "
        "its neutral pulse until the module is straight; --write stores devices.joints.channels[i].neutral_us "
        "and .direction in the config (those values only, comments kept). Stop the controller first.",
    )
    t.add_argument("--config", type=common.existing_file, required=True, metavar="FILE.yaml", help="robot config")
    t.add_argument("--write", action="store_true", help="write the trims into the config")
    t.add_argument(
        "--joints", type=common.joint_list, metavar="N,...",
        help="only these joints (1 = nearest the head; default all)",
    )
    t.add_argument("--step-us", type=common.positive_float, default=5.0, metavar="US", help="pulse per '+'/'-' (5)")
    t.add_argument("--yes", action="store_true", help="do not wait for Enter before moving")


def run(args: argparse.Namespace, inject: dict) -> int:
    io = session.TechnicianIO.from_inject(inject)
    cfg = common.load_robot_config(args.config)
    joints = None if not args.joints else [j - 1 for j in args.joints]  # 0-based, as the bus counts them
    n = cfg.robot.n_joints
    if joints is not None and max(joints) >= n:
        raise InputError(f"--joints: the robot has {n} joints")
    session.confirm(io, INSTRUCTIONS, args.yes)
    bus = session.joint_bus(cfg, inject)
    try:
        with session.device_errors():
            try:
                bus.open()
                trims = trim_joints(bus, joints=joints, ask=io.ask, say=io.say, sleep=io.sleep, step_us=args.step_us)
            finally:
                session.close_quietly(bus)
    except TrimAborted as e:
        raise Abandoned(str(e)) from None
    _print_table(trims, io)
    session.write_back(io, args.config, _changes(trims), args.write)
    return 0


def _print_table(trims: list[JointTrim], io: session.TechnicianIO) -> None:
    io.say("\njoint  channel  neutral_us  direction")
    for t in trims:
        mark = "skipped" if t.skipped else ("changed" if t.changed else "")
        io.say(f"{t.index + 1:>5}  {t.channel:>7}  {t.neutral_us:>10g}  {t.direction:>+9d}  {mark}")


def _changes(trims: list[JointTrim]) -> dict[Key, float]:
    """The config values that differ from the config's (a skipped joint keeps its values)."""
    changes = {}
    for t in trims:
        if t.skipped:
            continue
        if t.neutral_us != t.old_neutral_us:
            changes[channel_key(t.index, "neutral_us")] = t.neutral_us
        if t.direction != t.old_direction:
            changes[channel_key(t.index, "direction")] = t.direction
    return changes

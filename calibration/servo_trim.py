"""Servo trims: per joint, the neutral pulse (joint straight) and the direction (which way a longer pulse turns).

A guided routine for a technician, one joint at a time, through the robot's own Maestro driver:

1. all joints go to their configured neutral pulse (the snake straight, as far as the config knows);
2. the joint under test swings by ±`swing_rad` around its neutral (positive first: the head side should turn
   to the robot's LEFT, counter-clockwise seen from above, docs/conventions.md), twice, and the technician
   says whether it did (y), did the opposite (n: the direction is flipped), or wants to see it again (r);
3. the technician nudges the neutral pulse until the two modules are in line ('+' turns the head side left,
   '-' right, by `step_us` each; '+++' = three steps; '+20' / '-15' = that many µs), Enter accepts;
4. the next joint. 's' skips a joint (kept as configured), 'q' abandons the routine (nothing is written).

Every pulse goes through MaestroJointBus.send_angles with the configured calibration (a wanted pulse P is
sent as the angle that calibration maps to P), so the driver's range checks apply as in the daemon.
Input and output are injected (`ask` = input, `say` = print, `sleep` = time.sleep) so the tests script the
technician and run against the Maestro twin.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from firmware_py.devices.maestro.channels import JointCalibration

NOMINAL_US = 1500.0
STEP_US = 5.0
SWING_RAD = 0.2  # ≈ 11°, 145 µs: easy to see, far from the ±1.2 rad where modules collide
MAX_TRIM_US = 150.0  # ≈ 11°; beyond, the horn is a spline tooth off: re-seat it rather than trim
SWING_HOLD_S = 0.6
SWING_REPEATS = 2

_NUDGE = re.compile(r"^([+-]+|[+-]\d+(\.\d+)?)$")


class TrimAborted(Exception):
    """The technician quit; nothing is to be written."""


@dataclass(frozen=True)
class JointTrim:
    index: int  # 0-based: joint index + 1 is the joint's number, 1 nearest the head
    channel: int
    neutral_us: float
    direction: int
    old_neutral_us: float
    old_direction: int
    skipped: bool = False

    @property
    def changed(self) -> bool:
        return self.neutral_us != self.old_neutral_us or self.direction != self.old_direction


def _angles_for(cals: Sequence[JointCalibration], pulses_us: Sequence[float]) -> np.ndarray:
    """The angles the bus's (configured) calibrations turn into exactly these pulses."""
    return np.array([c.direction * (p - c.neutral_us) / c.us_per_rad for c, p in zip(cals, pulses_us)])


def parse_nudge(text: str, step_us: float) -> float | None:
    """'+', '---', '+20', '-7.5' → signed µs (in the 'left' sense); None if not a nudge."""
    t = text.strip().replace(" ", "")
    if not _NUDGE.match(t):
        return None
    if set(t) <= {"+", "-"}:
        return step_us * (t.count("+") - t.count("-"))
    return float(t)


def trim_joints(bus, *, joints: Sequence[int] | None = None, ask: Callable[[str], str] = input,
                say: Callable[[str], None] = print, sleep: Callable[[float], None] = time.sleep,
                swing_rad: float = SWING_RAD, step_us: float = STEP_US, max_trim_us: float = MAX_TRIM_US,
                nominal_us: float = NOMINAL_US) -> list[JointTrim]:
    """Run the routine on `bus` (an open MaestroJointBus); the trims of every joint (skipped ones unchanged).

    `joints`: 0-based indices to trim, default all. Raises TrimAborted on 'q' (the joints are left at the pulses
    sent last; the caller decides what to write, i.e. nothing).
    """
    cals = list(bus.calibrations)
    pulses = [c.neutral_us for c in cals]  # what each joint is being sent
    order = list(range(len(cals))) if joints is None else list(joints)
    results = {i: JointTrim(i, c.channel, c.neutral_us, c.direction, c.neutral_us, c.direction, skipped=True)
               for i, c in enumerate(cals)}

    def send() -> None:
        bus.send_angles(_angles_for(cals, pulses))

    def prompt(text: str) -> str:
        answer = ask(text)
        if answer.strip().lower() in ("q", "quit"):
            raise TrimAborted("quit by the technician: nothing written")
        return answer.strip()

    send()
    say(f"All {len(cals)} joints at their configured neutral pulses.")
    for i in order:
        c = cals[i]
        n = i + 1
        swing_us = c.us_per_rad * swing_rad
        lo, hi = c.neutral_us - swing_us, c.neutral_us + swing_us
        if lo < c.min_us or hi > c.max_us:  # keep the swing inside the end stops
            swing_us = max(0.0, min(c.neutral_us - c.min_us, c.max_us - c.neutral_us))
        say(f"\nJoint {n} (channel {c.channel}, between modules {n} and {n + 1}; neutral {c.neutral_us:g} µs, "
            f"direction {c.direction:+d}).")
        # 1. direction
        while True:
            for _ in range(SWING_REPEATS):
                for sign in (+1, 0, -1, 0):
                    pulses[i] = c.neutral_us + sign * c.direction * swing_us
                    send()
                    sleep(SWING_HOLD_S)
            a = prompt(f"Joint {n} swung ±{math.degrees(swing_us / c.us_per_rad):.0f}°. Did the head side turn "
                       "LEFT first, relative to the tail side (counter-clockwise seen from above)? [y/n, r = repeat, "
                       "s = skip, q = quit] ").lower()
            if a in ("y", "yes", "n", "no", "s", "skip"):
                break
            if a not in ("r", "repeat", ""):
                say("  answer y, n, r, s or q")
        if a in ("s", "skip"):
            pulses[i] = c.neutral_us
            send()
            say(f"  joint {n} skipped: kept as configured")
            continue
        direction = c.direction if a in ("y", "yes") else -c.direction
        if direction != c.direction:
            say(f"  joint {n}: direction {c.direction:+d} -> {direction:+d}")
        # 2. neutral
        neutral = c.neutral_us
        pulses[i] = neutral
        send()
        while True:
            a = prompt(f"Joint {n} at {neutral:g} µs ({neutral - nominal_us:+g} from {nominal_us:g}). Nudge until "
                       f"modules {n} and {n + 1} are in line: '+' turns it left, '-' right ({step_us:g} µs each, "
                       "'+++', '+20'), Enter accepts, q quits: ")
            if a == "":
                break
            delta = parse_nudge(a, step_us)
            if delta is None:
                say("  type '+' or '-' (repeat for more, or e.g. +20 for µs), Enter to accept, q to quit")
                continue
            new = neutral + direction * delta  # '+' = left = a positive angle = pulse up when direction is +1
            if abs(new - nominal_us) > max_trim_us:
                say(f"  {new:g} µs is more than {max_trim_us:g} µs from {nominal_us:g}: re-seat the servo horn one "
                    "spline tooth towards straight instead, then rerun this joint")
                continue
            if not c.min_us < new < c.max_us:
                say(f"  {new:g} µs is outside the configured range {c.min_us:g}..{c.max_us:g} µs")
                continue
            neutral = new
            pulses[i] = neutral
            send()
        results[i] = JointTrim(i, c.channel, neutral, direction, c.neutral_us, c.direction)
        say(f"  joint {n}: neutral {neutral:g} µs, direction {direction:+d}")
    return [results[i] for i in range(len(cals))]

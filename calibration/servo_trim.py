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
    session = _TrimSession(bus, ask, say, sleep, swing_rad, step_us, max_trim_us, nominal_us)
    cals = session.cals
    results = {i: JointTrim(i, c.channel, c.neutral_us, c.direction, c.neutral_us, c.direction, skipped=True)
               for i, c in enumerate(cals)}
    session.send()
    say(f"All {len(cals)} joints at their configured neutral pulses.")
    for i in range(len(cals)) if joints is None else joints:
        trim = session.trim(i)
        if trim is not None:
            results[i] = trim
    return [results[i] for i in range(len(cals))]


class _TrimSession:
    """The pulses being sent to every joint, and the dialogue that trims one joint at a time."""

    def __init__(self, bus, ask, say, sleep, swing_rad, step_us, max_trim_us, nominal_us):
        self.bus, self.ask, self.say, self.sleep = bus, ask, say, sleep
        self.swing_rad, self.step_us, self.max_trim_us, self.nominal_us = swing_rad, step_us, max_trim_us, nominal_us
        self.cals: list[JointCalibration] = list(bus.calibrations)
        self.pulses = [c.neutral_us for c in self.cals]  # what each joint is being sent

    def send(self) -> None:
        self.bus.send_angles(_angles_for(self.cals, self.pulses))

    def set_pulse(self, i: int, pulse_us: float) -> None:
        self.pulses[i] = pulse_us
        self.send()

    def prompt(self, text: str) -> str:
        answer = self.ask(text)
        if answer.strip().lower() in ("q", "quit"):
            raise TrimAborted("quit by the technician: nothing written")
        return answer.strip()

    def trim(self, i: int) -> JointTrim | None:
        """Joint i's direction, then its neutral; None if the technician skips it."""
        c, n = self.cals[i], i + 1
        self.say(f"\nJoint {n} (channel {c.channel}, between modules {n} and {n + 1}; neutral {c.neutral_us:g} µs, "
                 f"direction {c.direction:+d}).")
        direction = self.ask_direction(i)
        if direction is None:
            self.set_pulse(i, c.neutral_us)
            self.say(f"  joint {n} skipped: kept as configured")
            return None
        if direction != c.direction:
            self.say(f"  joint {n}: direction {c.direction:+d} -> {direction:+d}")
        neutral = self.nudge_neutral(i, direction)
        self.say(f"  joint {n}: neutral {neutral:g} µs, direction {direction:+d}")
        return JointTrim(i, c.channel, neutral, direction, c.neutral_us, c.direction)

    def swing_us(self, c: JointCalibration) -> float:
        swing_us = c.us_per_rad * self.swing_rad
        if c.neutral_us - swing_us < c.min_us or c.neutral_us + swing_us > c.max_us:  # inside the end stops
            swing_us = max(0.0, min(c.neutral_us - c.min_us, c.max_us - c.neutral_us))
        return swing_us

    def ask_direction(self, i: int) -> int | None:
        """Swing joint i until the technician says which way it went: its direction, None to skip it."""
        c, n = self.cals[i], i + 1
        swing_us = self.swing_us(c)
        while True:
            for _ in range(SWING_REPEATS):
                for sign in (+1, 0, -1, 0):
                    self.set_pulse(i, c.neutral_us + sign * c.direction * swing_us)
                    self.sleep(SWING_HOLD_S)
            a = self.prompt(f"Joint {n} swung ±{math.degrees(swing_us / c.us_per_rad):.0f}°. Did the head side "
                            "turn LEFT first, relative to the tail side (counter-clockwise seen from above)? "
                            "[y/n, r = repeat, s = skip, q = quit] ").lower()
            if a in ("s", "skip"):
                return None
            if a in ("y", "yes", "n", "no"):
                return c.direction if a in ("y", "yes") else -c.direction
            if a not in ("r", "repeat", ""):
                self.say("  answer y, n, r, s or q")

    def nudge_neutral(self, i: int, direction: int) -> float:
        """Hold joint i at its neutral and move it by the technician's nudges until Enter; the accepted pulse."""
        c, n = self.cals[i], i + 1
        neutral = c.neutral_us
        self.set_pulse(i, neutral)
        while True:
            a = self.prompt(f"Joint {n} at {neutral:g} µs ({neutral - self.nominal_us:+g} from {self.nominal_us:g}). "
                            f"Nudge until modules {n} and {n + 1} are in line: '+' turns it left, '-' right "
                            f"({self.step_us:g} µs each, '+++', '+20'), Enter accepts, q quits: ")
            if a == "":
                return neutral
            new = self.nudged(c, neutral, direction, a)
            if new is not None:
                neutral = new
                self.set_pulse(i, neutral)

    def nudged(self, c: JointCalibration, neutral: float, direction: int, answer: str) -> float | None:
        """The pulse after the nudge `answer`; None (and why) if it is not a nudge or leaves the allowed range."""
        delta = parse_nudge(answer, self.step_us)
        if delta is None:
            self.say("  type '+' or '-' (repeat for more, or e.g. +20 for µs), Enter to accept, q to quit")
            return None
        new = neutral + direction * delta  # '+' = left = a positive angle = pulse up when direction is +1
        if abs(new - self.nominal_us) > self.max_trim_us:
            self.say(f"  {new:g} µs is more than {self.max_trim_us:g} µs from {self.nominal_us:g}: re-seat the servo "
                     "horn one spline tooth towards straight instead, then rerun this joint")
            return None
        if not c.min_us < new < c.max_us:
            self.say(f"  {new:g} µs is outside the configured range {c.min_us:g}..{c.max_us:g} µs")
            return None
        return new

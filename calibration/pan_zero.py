"""Pan zero: the AX-12A position at which the camera looks straight along the head.

With the head held square to a marker (its long axis perpendicular to the board: the head module on the
marker's centre line, facing it), the marker's world yaw β_m equals the head's yaw, so for a true pan angle
θ_PT the detector's θ_ac = β_m − ψ_cam = −θ_PT (firmware_py.localization.geometry). The driver reports
θ_rep = θ_PT + δ, where δ is the error of the configured zero (δ = direction · (true zero − configured
zero) / ticks-per-rad). Hence at every pan position

    θ_ac + θ_rep = δ,

a constant. The routine steps the pan through a few positions, waits until the servo has settled, averages
θ_ac over a few frames of the marker, and fits the camera angle −θ_ac = a + b · θ_rep: b must be +1 (b ≈ −1
means the configured direction is wrong; anything else means the head or the marker moved), δ is the mean of
θ_ac + θ_rep, and the residual is the RMS scatter about it. The new zero is configured zero + direction · δ ·
ticks-per-rad. θ_ac is a rotation only, so the camera's offset ahead of the pan axis and the distance to the
marker do not enter; a head yawed by ε off square biases δ by ε — the jig is what makes the result right.

Two measurements of the camera's true pan angle are taken from each detection, and either can be used:

- `theta` (the default, what the issue asks): −θ_ac, from the tag pose's *rotation*. Needs the head square to
  the board; immune to the head sitting off the centre line. A single tag's rotation is its weak part: with
  four corners the planar pose has two near-equal solutions (IPPE), and in the harness single positions are
  off by up to ~1.3°; averaging several positions brings δ within ~0.3°.
- `bearing`: atan2(t_x, t_z + d) from the tag centre's *position* t in the camera frame (d = the camera's
  offset ahead of the pan axis, robot.camera_ahead_of_pan_axis_m): the tag seen from the pan axis. ~100×
  less scatter (0.007° in the harness), but it also needs the pan axis on the tag's centre line: a head
  e metres off it biases δ by e / distance (1 cm at 1 m = 0.6°).

Both are always computed; the other one is reported beside the result, and a disagreement of more than
`MAX_METHOD_DISAGREEMENT_DEG` refuses the result (the head is not square to the board or not on its centre
line, or the pose flipped).

Devices are injected (the real drivers on the robot; the real drivers against the twins, a MuJoCo-rendered
camera and a physics-stepping `sleep` in the tests), as is the clock the camera stamps frames with.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from firmware_py.devices.dynamixel.ax12a_table import POSITION_MAX_TICKS, TICKS_PER_RAD
from firmware_py.devices.dynamixel.pan_mount import PanCalibration

DEFAULT_POSITIONS_DEG = (-15.0, -10.0, -5.0, 0.0, 5.0, 10.0, 15.0)
METHODS = ("theta", "bearing")
SETTLED_TICKS = 2.0  # within this of the goal and ...
STILL_TICKS = 0.5  # ... moved less than this since the previous poll: settled
POLL_S = 0.05
SETTLE_EXTRA_S = 0.3  # after the servo reads settled: the camera and its mount stop ringing
MAX_RESIDUAL_DEG = {"theta": 1.0, "bearing": 0.3}  # RMS about the fit, per method
MAX_METHOD_DISAGREEMENT_DEG = 2.0
SLOPE_TOLERANCE = 0.15  # |b − 1| above this: not the pan moving in front of a fixed marker
MAX_OFFSET_DEG = 10.0  # more than this off: the camera or the horn is mounted wrongly


class PanZeroError(Exception):
    """The measurement cannot be trusted; the message says what to do."""


@dataclass(frozen=True)
class PanSample:
    pan_rad: float  # the driver's reading (configured zero), mean of before and after the frames
    theta_ac_rad: float  # mean over the frames
    theta_ac_std_rad: float
    bearing_rad: float  # atan2(t_x, t_z + d): the tag seen from the pan axis, mean over the frames
    frames: int
    marker_id: int
    distance_m: float

    def camera_angle_rad(self, method: str) -> float:
        """The camera's true pan angle by one method (the head square to the tag / on its centre line)."""
        return -self.theta_ac_rad if method == "theta" else self.bearing_rad


@dataclass(frozen=True)
class PanZero:
    method: str
    offset_rad: float  # δ: the driver reads +δ when the camera looks straight along the head
    residual_rad: float  # RMS of θ_rep − angle − δ over the positions
    slope: float  # fitted d(angle)/dθ_rep, +1 ideally
    other_offset_rad: float  # δ by the other method, the cross-check
    old_zero_ticks: float
    zero_ticks: float  # the new zero, unrounded
    samples: list[PanSample] = field(default_factory=list)
    missed_deg: list[float] = field(default_factory=list)  # positions at which the marker was not seen

    @property
    def zero_ticks_int(self) -> int:
        return round(self.zero_ticks)


def zero_from_offset(cal: PanCalibration, offset_rad: float) -> float:
    return cal.zero_ticks + cal.direction * offset_rad * TICKS_PER_RAD


def settle(pan, goal_rad: float, sleep, timeout_s: float, clock) -> float:
    """Poll the servo until it holds still near the goal; its reading (rad)."""
    t_end = clock() + timeout_s
    prev = None
    tol, still = SETTLED_TICKS / TICKS_PER_RAD, STILL_TICKS / TICKS_PER_RAD
    while True:
        sleep(POLL_S)
        a = pan.read_angle()
        if abs(a - goal_rad) <= tol and prev is not None and abs(a - prev) <= still:
            return a
        if clock() > t_end:
            raise PanZeroError(
                f"the pan did not settle at {math.degrees(goal_rad):.1f}° within {timeout_s:.0f} s (it reads "
                f"{math.degrees(a):.2f}°): check that nothing blocks the camera and that torque is on")
        prev = a


def _gray(image: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image


def observe(camera, detector, intrinsics, tag_size_m: float, marker_id: int | None, n_frames: int, since_s: float,
            sleep, clock, timeout_s: float) -> list:
    """Detections of the marker in n frames captured at or after `since_s` (fewer if the time runs out)."""
    found: list = []
    ids: set[int] = set()
    t_end = clock() + timeout_s
    while len(found) < n_frames and clock() <= t_end:
        frame = camera.read_latest(0.2)
        if frame is None:
            sleep(0.01)
            continue
        if frame.stamp_s < since_s:  # captured while the pan was still moving
            continue
        dets = detector.detect(_gray(frame.image), intrinsics, tag_size_m)
        if marker_id is not None:
            dets = [d for d in dets if d.id == marker_id]
        seen = {d.id for d in dets}
        if len(seen) > 1:
            raise PanZeroError(f"markers {sorted(seen)} are in view: give --marker-id, or cover the others")
        ids |= seen
        if len(ids) > 1:
            raise PanZeroError(f"the marker in view changed ({sorted(ids)}): give --marker-id")
        if dets:
            found.append(max(dets, key=lambda d: d.area_px))
    return found


def sample(pan_rad: float, dets: Sequence, camera_ahead_m: float) -> PanSample:
    th = np.array([d.theta_ac_rad for d in dets])
    t = np.array([d.pose_t for d in dets]).mean(axis=0)
    bearing = math.atan2(float(t[0]), float(t[2]) + camera_ahead_m)
    return PanSample(pan_rad, float(th.mean()), float(th.std()), bearing, len(dets), dets[0].id,
                     float(np.mean([d.distance_m for d in dets])))


def _offset(samples: Sequence[PanSample], method: str) -> tuple[float, float, float]:
    p = np.array([s.pan_rad for s in samples])
    m = np.array([s.camera_angle_rad(method) for s in samples])
    slope = float(np.polyfit(p, m, 1)[0]) if np.ptp(p) > 0 else float("nan")
    d = p - m  # = δ at every position
    offset = float(np.mean(d))
    return offset, float(np.sqrt(np.mean((d - offset) ** 2))), slope


def fit(samples: Sequence[PanSample], cal: PanCalibration, method: str = "theta") -> PanZero:
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    offset, residual, slope = _offset(samples, method)
    other, _, _ = _offset(samples, METHODS[1 - METHODS.index(method)])
    return PanZero(method, offset, residual, slope, other, float(cal.zero_ticks), zero_from_offset(cal, offset),
                   list(samples))


def check(result: PanZero, pan_limit_rad: float, max_residual_rad: float | None = None) -> None:
    """PanZeroError unless the fit is what a fixed marker and a turning camera give, and the new zero is usable."""
    if max_residual_rad is None:
        max_residual_rad = math.radians(MAX_RESIDUAL_DEG[result.method])
    b = result.slope
    if not abs(b - 1.0) <= SLOPE_TOLERANCE:
        if abs(b + 1.0) <= SLOPE_TOLERANCE:
            raise PanZeroError(
                f"the camera turns against the pan reading (slope {b:+.2f}, expected +1): devices.pan.direction "
                "has the wrong sign; flip it in the config and rerun")
        raise PanZeroError(
            f"the camera angle against the pan reading has slope {b:+.2f}, expected +1: the head or the marker "
            "moved during the measurement; fix the head in the jig and rerun")
    if result.residual_rad > max_residual_rad:
        raise PanZeroError(
            f"residual {math.degrees(result.residual_rad):.2f}° is above {math.degrees(max_residual_rad):.2f}°: "
            "the head or the marker moved, or the marker is too small/far in the image; check the jig, the light "
            "and the focus, and rerun")
    gap = math.degrees(result.offset_rad - result.other_offset_rad)
    if abs(gap) > MAX_METHOD_DISAGREEMENT_DEG:
        raise PanZeroError(
            f"the tag's rotation and its position disagree by {gap:+.1f}° (more than "
            f"{MAX_METHOD_DISAGREEMENT_DEG:.0f}°): the head is not square to the board or not on its centre line; "
            "re-place it in the jig and rerun")
    if abs(result.offset_rad) > math.radians(MAX_OFFSET_DEG):
        raise PanZeroError(
            f"the camera looks {math.degrees(result.offset_rad):+.1f}° off at the configured zero (more than "
            f"{MAX_OFFSET_DEG:.0f}°): re-seat the camera bracket / servo horn, then rerun")
    span = pan_limit_rad * TICKS_PER_RAD
    lo, hi = result.zero_ticks - span, result.zero_ticks + span
    if lo < 0 or hi > POSITION_MAX_TICKS:
        raise PanZeroError(
            f"a zero of {result.zero_ticks:.1f} ticks leaves the ±{math.degrees(pan_limit_rad):.0f}° pan range "
            f"({lo:.0f}..{hi:.0f}) outside the servo's 0..{POSITION_MAX_TICKS}: re-seat the horn closer to centre "
            "(or reduce pan.limit_rad)")


def measure_pan_zero(pan, camera, detector, intrinsics, tag_size_m: float, *, camera_ahead_m: float = 0.0,
                     calibration: PanCalibration | None = None, method: str = "theta", marker_id: int | None = None,
                     positions_deg: Sequence[float] = DEFAULT_POSITIONS_DEG, frames: int = 5,
                     speed_rad_s: float = 1.0, sleep: Callable[[float], None] = time.sleep,
                     clock: Callable[[], float] = time.monotonic, settle_timeout_s: float = 4.0,
                     frame_timeout_s: float = 3.0, say: Callable[[str], None] = print) -> PanZero:
    """Step the pan through `positions_deg` (driver angles), measure the marker at each, fit. Needs the marker
    at ≥ 3 positions; PanZeroError otherwise. The pan is left at the driver's 0 (the configured zero). Call
    check() on the result before writing it."""
    cal = calibration or pan.calibration
    samples, missed = [], []
    try:
        for deg in positions_deg:
            goal = math.radians(deg)
            pan.set_goal(goal, speed_rad_s)
            before = settle(pan, goal, sleep, settle_timeout_s, clock)
            t_still = clock()
            sleep(SETTLE_EXTRA_S)
            dets = observe(camera, detector, intrinsics, tag_size_m, marker_id, frames, t_still, sleep, clock,
                           frame_timeout_s)
            after = pan.read_angle()
            if len(dets) < max(2, frames // 2):
                missed.append(deg)
                say(f"  pan {deg:+6.1f}°: marker not seen in {frame_timeout_s:.0f} s")
                continue
            s = sample(0.5 * (before + after), dets, camera_ahead_m)
            marker_id = s.marker_id
            samples.append(s)
            say(f"  pan reads {math.degrees(s.pan_rad):+7.2f}°   θ_ac {math.degrees(s.theta_ac_rad):+7.2f}° "
                f"(± {math.degrees(s.theta_ac_std_rad):.2f}°)   bearing {math.degrees(s.bearing_rad):+7.2f}°   "
                f"marker {s.marker_id} at {s.distance_m:.2f} m, {s.frames} frames")
    finally:
        with contextlib.suppress(Exception):  # the original error matters more than the return move
            pan.set_goal(0.0, speed_rad_s)
    if len(samples) < 3:
        raise PanZeroError(
            f"the marker was seen at only {len(samples)} of {len(positions_deg)} pan positions (need 3): place the "
            "head on the marker's centre line, facing it, 0.5-1.5 m away, with the whole tag in view")
    result = fit(samples, cal, method)
    result.missed_deg.extend(missed)
    return result

"""Where the head is now, between marker fixes.

A fix is up to one camera period old (100 ms at 10 fps, 33 ms at 30 fps): at 0.27 m/s the head has moved
1-3 cm since. The head's velocity from the last fixes (smoothed) carries the estimate forward, for at most
`max_extrapolate_s`; older than that the last fix is held as it is (its age drives the loss-of-fix rules).
"""
from __future__ import annotations

import bisect
import math

import numpy as np

from firmware_py.gait import mean_link_yaw


def track_velocity(xy_m, stamp_s, prev_xy_m, prev_stamp_s, velocity_m_s, smoothing: float, max_gap_s: float):
    """The smoothed head velocity after a new fix (xy_m at stamp_s) following the previous one.

    Vector form: xy arrays (..., 2), stamps (...), for one track or N at once (sim_harness.sensing); the
    daemon's HeadTrack calls it with one. After a gap longer than max_gap_s the old velocity means nothing
    and it restarts from zero."""
    dt = np.asarray(stamp_s - prev_stamp_s, dtype=float)
    fresh = (dt > 0) & (dt <= max_gap_s)
    v = (xy_m - prev_xy_m) / np.where(fresh, dt, 1.0)[..., None]
    return np.where(fresh[..., None], smoothing * v + (1 - smoothing) * velocity_m_s, 0.0)


def track_predict(xy_m, stamp_s, velocity_m_s, t_s, max_extrapolate_s: float):
    """The last fix carried forward to t_s at the smoothed velocity, for at most max_extrapolate_s of age;
    older (or not yet older than the fix) it is held as it is. Vector form as track_velocity."""
    age = np.asarray(t_s - stamp_s, dtype=float)
    carried = (age > 0) & (age <= max_extrapolate_s)
    return xy_m + velocity_m_s * np.where(carried, age, 0.0)[..., None]


class HeadTrack:
    def __init__(self, max_extrapolate_s: float = 0.25, smoothing: float = 0.5, max_gap_s: float = 0.5):
        self.max_extrapolate_s, self.smoothing, self.max_gap_s = max_extrapolate_s, smoothing, max_gap_s
        self.xy: np.ndarray | None = None
        self.stamp_s = 0.0
        self.velocity = np.zeros(2)

    def update(self, x_m: float, y_m: float, stamp_s: float) -> None:
        xy = np.array([x_m, y_m], dtype=float)
        if self.xy is not None:
            self.velocity = track_velocity(xy, stamp_s, self.xy, self.stamp_s, self.velocity, self.smoothing,
                                           self.max_gap_s)
        self.xy, self.stamp_s = xy, stamp_s

    def predict(self, t_s: float) -> np.ndarray | None:
        if self.xy is None:
            return None
        return track_predict(self.xy, self.stamp_s, self.velocity, t_s, self.max_extrapolate_s)


class PanHistory:
    """The pan angles measured over the last `span_s`, to know where the pan was when a frame was exposed.

    A camera delivers a frame some time after its exposure (a D435i at 640×480: tens of ms; the realtime
    harness: the render time), and the pan keeps turning meanwhile — at up to 6 rad/s during a board
    handover. The frame's own stamp picks the pan angle for the pose, interpolated between readings.
    """

    def __init__(self, span_s: float = 0.5):
        self.span_s = float(span_s)
        self._t: list[float] = []
        self._a: list[float] = []

    def add(self, t_s: float, angle_rad: float) -> None:
        self._t.append(float(t_s))
        self._a.append(float(angle_rad))
        while self._t[-1] - self._t[0] > self.span_s:
            del self._t[0], self._a[0]

    def add_reading(self, t_s: float, reading_rad: float | None, goal_rad: float) -> float:
        """Add this tick's reading and return the angle taken for it: the reading; without one (the pan
        link retrying) the last reading; before any, the goal last sent (the servo holds it)."""
        if reading_rad is not None:
            angle = reading_rad
        else:
            angle = self._a[-1] if self._a else goal_rad
        self.add(t_s, angle)
        return angle

    def at(self, t_s: float) -> float | None:
        """The angle at t_s (interpolated; the nearest end outside the span); None before any reading."""
        if not self._t:
            return None
        if t_s >= self._t[-1]:
            return self._a[-1]
        if t_s <= self._t[0]:
            return self._a[0]
        i = bisect.bisect_right(self._t, t_s)
        t0, t1, a0, a1 = self._t[i - 1], self._t[i], self._a[i - 1], self._a[i]
        return a0 + (a1 - a0) * (t_s - t0) / (t1 - t0) if t1 > t0 else a1


def body_bend_rad(joint_cmd_rad: np.ndarray) -> float:
    """θ_head − θ̄ for these joint angles: how far the head points from the body's mean heading."""
    return -mean_link_yaw(0.0, joint_cmd_rad)


class HeadEstimate:
    """The newest marker fix, its position carried forward to the present (HeadTrack), and the head's yaw:
    the body's mean heading at the fix plus the bend of the joints commanded since (a feed-forward)."""

    def __init__(self):
        self.fix = None
        self.track = HeadTrack()
        self.mean_yaw_at_fix = 0.0

    def add_fix(self, fix, joint_cmd_rad: np.ndarray) -> None:
        self.fix = fix
        self.track.update(fix.x_m, fix.y_m, fix.stamp_s)
        self.mean_yaw_at_fix = fix.yaw_rad - body_bend_rad(joint_cmd_rad)

    def xy(self, t_s: float) -> np.ndarray | None:
        return self.track.predict(t_s)

    def yaw_rad(self, joint_cmd_rad: np.ndarray) -> float:
        return self.mean_yaw_at_fix + body_bend_rad(joint_cmd_rad)

    def age_s(self, t_s: float) -> float:
        return math.inf if self.fix is None else t_s - self.fix.stamp_s

"""The head between marker fixes: the one between-fix head estimator, and the pan angle at exposure.

`HeadEstimator` carries the last accepted fix forward with what the daemon commands (firmware_py/gait_motion.py:
the gait's amplitude, frequency and offset give the body's speed and turn, the gait's phase the head's swing),
and with the camera's gyro where there is one (the yaw then comes from it, less the pan's own turn; a small
Kalman filter on [yaw, gyro bias] blends it with each fix's yaw). Its uncertainty grows with the age of the
fix; it never jumps back to an old fix. A fix may be older than the tick that receives it (the frame's latency,
a detection worker): the estimator anchors it at its own stamp and carries it to now through the commands held
since (`HISTORY_S` of them). The staleness rules still count the age of the last fix (`age_s`).

Seams: `advance(t, gyro, pan_at)` once per tick before the fix (the motion up to t), `add_fix(fix)` for an accepted
fix, `command(t, gait)` once the tick's gait command is known, `pose_at(t)` the pose (and σ) at any time from the
oldest held tick on (the prior for a frame's stamp, the estimate now).
"""
from __future__ import annotations

import bisect
import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from firmware_py import gait_motion as gm
from firmware_py.angles import wrap_angle

HISTORY_S = 0.6  # commands held for fixes that arrive late: a frame's latency plus a detection worker's delay
FIX_XY_SIGMA_FLOOR_M = 0.01  # a fix is never trusted to better than this (the solver's σ assumes perfect corners)
FIX_YAW_SIGMA_FLOOR_RAD = 0.005


@dataclass(frozen=True)
class GaitInput:
    """What the gait commands at an instant: its phase ω·t_gait, the amplitude (slow-down and start ramp in),
    its frequency and the offset φ_o. A still body (joints straight) is amp 0, offset 0."""

    phase_rad: float = 0.0
    amp_rad: float = 0.0
    freq_hz: float = 0.0
    offset_rad: float = 0.0

    def later(self, dt_s: float) -> GaitInput:
        return replace(self, phase_rad=self.phase_rad + 2.0 * math.pi * self.freq_hz * dt_s)


STILL = GaitInput()


@dataclass(frozen=True)
class HeadPrediction:
    """The head at t_s: carried from the fix of stamp fix_stamp_s (age_s = t_s − that), with 1σ bounds."""

    t_s: float
    x_m: float
    y_m: float
    yaw_rad: float
    age_s: float
    sigma_xy_m: float
    sigma_yaw_rad: float

    @property
    def xy(self) -> np.ndarray:
        return np.array([self.x_m, self.y_m])


@dataclass
class _Tick:
    t_s: float
    gait: GaitInput  # held from t_s to the next tick
    swing: GaitInput  # the command held up to t_s, carried to it: the body's shape (the head's swing) at t_s
    body: gm.BodyMotion  # at t_s
    gyro_head_yaw_rad: float  # the gyro's integral less the pan, at the last gyro sample (nan without a gyro)


class YawFilter:
    """[head yaw error, gyro bias] of the gyro's carried yaw: grows between fixes, corrected by each.
    `kind` "kalman": the fix's yaw weighed against the carried one by their variances, the bias learnt from the
    innovations; "complementary": the fix's yaw taken as it is, the bias nudged by BIAS_GAIN of each innovation."""

    GYRO_NOISE_RAD_S_SQRT_HZ = math.radians(0.014)  # BMI055 rate noise density (docs/sim_model.md)
    BIAS_SIGMA_RAD_S = math.radians(1.0 / 3.0)  # the turn-on offset, ±1 °/s as 3σ
    BIAS_WALK_RAD_S_SQRT_S = math.radians(0.015) / math.sqrt(600.0)
    BIAS_GAIN = 0.2

    def __init__(self, kind: str = "kalman"):
        if kind not in ("kalman", "complementary"):
            raise ValueError(f"yaw filter: kind must be 'kalman' or 'complementary', got {kind!r}")
        self.kind = kind
        self.bias_rad_s = 0.0
        self.cov = np.diag([math.radians(5.0) ** 2, self.BIAS_SIGMA_RAD_S ** 2])

    def predict(self, dt_s: float) -> None:
        f = np.array([[1.0, -dt_s], [0.0, 1.0]])
        q = np.diag([self.GYRO_NOISE_RAD_S_SQRT_HZ ** 2 * dt_s, self.BIAS_WALK_RAD_S_SQRT_S ** 2 * dt_s])
        self.cov = f @ self.cov @ f.T + q

    def correct(self, innovation_rad: float, fix_sigma_rad: float, since_last_s: float) -> float:
        """The share of the innovation (fix − carried yaw) the yaw takes; the bias takes its own."""
        if self.kind == "complementary":
            if since_last_s > 0:
                self.bias_rad_s -= self.BIAS_GAIN * innovation_rad / since_last_s
            self.cov[0, :] = self.cov[:, 0] = 0.0
            self.cov[0, 0] = fix_sigma_rad ** 2
            return 1.0
        s = self.cov[0, 0] + fix_sigma_rad ** 2
        gain = self.cov[:, 0] / s
        self.bias_rad_s += gain[1] * innovation_rad  # gain[1] < 0: a carried yaw too high is a bias too low
        self.cov = self.cov - np.outer(gain, self.cov[0, :])
        return float(gain[0])

    @property
    def yaw_sigma_rad(self) -> float:
        return math.sqrt(max(self.cov[0, 0], 0.0))


class HeadEstimator:
    def __init__(self, fit: gm.GaitMotionFit = gm.FIT, yaw_filter: str = "kalman", history_s: float = HISTORY_S):
        self.fit = fit
        self.fix = None  # the last accepted fix (HeadPose)
        self.history_s = history_s
        self._ticks: deque[_Tick] = deque()
        self._yaw_filter_kind = yaw_filter
        self.yaw_filter: YawFilter | None = None  # made on the first gyro sample
        self._gyro_t: float | None = None  # stamp of the last gyro sample integrated
        self._camera_yaw = 0.0  # the gyro's integral
        self._anchor_sigma = (FIX_XY_SIGMA_FLOOR_M, FIX_YAW_SIGMA_FLOOR_RAD)

    # ------------------------------------------------------------------------------------------- the seams
    def advance(self, t_s: float, gyro=(), pan_at: Callable[[float], float | None] | None = None) -> None:
        """The motion up to t_s under the command held since the last tick; `gyro`: the camera's samples
        since the last call (GyroSample), `pan_at(t)` the pan angle at any recent time (PanHistory.at): the
        camera turns with the pan, so the head's turn is the gyro's less the pan's over the same interval."""
        head_yaw = self._gyro_head_yaw(gyro, pan_at)
        if not self._ticks:
            body = gm.BodyMotion(np.array(0.0), np.zeros(2), np.array(0.0))
            self._ticks.append(_Tick(t_s, STILL, STILL, body, head_yaw))
            return
        last = self._ticks[-1]
        if t_s <= last.t_s:
            return
        carried = last.gait.later(t_s - last.t_s)
        self._ticks.append(_Tick(t_s, carried, carried, self._stepped(last, t_s, head_yaw), head_yaw))
        while self._ticks[-1].t_s - self._ticks[0].t_s > self.history_s:
            self._ticks.popleft()
        if self.yaw_filter is not None:
            self.yaw_filter.predict(t_s - last.t_s)

    def command(self, t_s: float, gait: GaitInput) -> None:
        """The gait commanded at t_s (held until the next tick)."""
        if self._ticks and self._ticks[-1].t_s == t_s:
            self._ticks[-1].gait = gait

    def add_fix(self, fix) -> None:
        """An accepted fix (HeadPose: x_m, y_m, yaw_rad, stamp_s, xy_sigma_m, yaw_sigma_rad): the motion anchored
        on it at its stamp and carried through the commands held since to the newest tick."""
        if not self._ticks:
            self.advance(fix.stamp_s)
        i = max(0, bisect.bisect_right([k.t_s for k in self._ticks], fix.stamp_s) - 1)
        base = self._ticks[i]
        at = self._carried(base, max(fix.stamp_s, base.t_s))
        swing = self._swing(base, fix.stamp_s)
        yaw = self._fused_yaw(fix, at, swing)
        body = gm.anchor(self.fit, (fix.x_m, fix.y_m), yaw, swing.phase_rad, swing.amp_rad, at.offset_taken_rad)
        self._replay(i, fix.stamp_s, swing, body)
        self.fix = fix
        self._anchor_sigma = (max(fix.xy_sigma_m, FIX_XY_SIGMA_FLOOR_M), max(fix.yaw_sigma_rad, FIX_YAW_SIGMA_FLOOR_RAD))

    def pose_at(self, t_s: float) -> HeadPrediction | None:
        """The head at t_s (None before the first fix): from the held tick at or before t_s, carried on."""
        if self.fix is None or not self._ticks:
            return None
        i = max(0, bisect.bisect_right([k.t_s for k in self._ticks], t_s) - 1)
        base = self._ticks[i]
        dt = max(0.0, t_s - base.t_s)
        body = self._carried(base, base.t_s + dt)
        swing = self._swing(base, t_s)
        xy, yaw = gm.head_pose(self.fit, body, swing.phase_rad, swing.amp_rad)
        age = t_s - self.fix.stamp_s
        sxy, syaw = self._sigma(age)
        return HeadPrediction(t_s, float(xy[0]), float(xy[1]), wrap_angle(float(yaw)), age, sxy, syaw)

    def age_s(self, t_s: float) -> float:
        return math.inf if self.fix is None else t_s - self.fix.stamp_s

    @property
    def has_gyro(self) -> bool:
        return self.yaw_filter is not None

    # ---------------------------------------------------------------------------------------------- inside
    def _stepped(self, tick: _Tick, t_s: float, gyro_head_yaw: float) -> gm.BodyMotion:
        """tick's motion carried to t_s (the next tick): by the gyro's yaw if there is one, else the model's."""
        dt = t_s - tick.t_s
        g = tick.gait
        if math.isnan(gyro_head_yaw) or math.isnan(tick.gyro_head_yaw_rad):
            return gm.step(self.fit, tick.body, dt, g.amp_rad, g.freq_hz, g.offset_rad)
        head_step = (gyro_head_yaw - tick.gyro_head_yaw_rad) - self.yaw_filter.bias_rad_s * dt
        after = g.later(dt)  # the next tick's swing: this command carried to it
        return gm.step(self.fit, tick.body, dt, g.amp_rad, g.freq_hz, g.offset_rad, head_step,
                       (tick.swing.phase_rad, tick.swing.amp_rad), (after.phase_rad, after.amp_rad))

    @staticmethod
    def _swing(tick: _Tick, t_s: float) -> GaitInput:
        """The command that shapes the body at t_s (at or after the tick): on the tick, the one held up to it."""
        return tick.swing if t_s <= tick.t_s else tick.gait.later(t_s - tick.t_s)

    def _carried(self, tick: _Tick, t_s: float) -> gm.BodyMotion:
        """tick's motion part of the way to the next tick (the model's turn: the gyro is per tick)."""
        dt = t_s - tick.t_s
        if dt <= 0.0:
            return tick.body
        g = tick.gait
        return gm.step(self.fit, tick.body, dt, g.amp_rad, g.freq_hz, g.offset_rad)

    def _replay(self, i: int, stamp_s: float, gait: GaitInput, body: gm.BodyMotion) -> None:
        """The ticks after tick i re-integrated from the anchor (stamp_s, body), with the commands they held."""
        ticks, base = self._ticks, self._ticks[i]
        if stamp_s <= base.t_s:  # on tick i (or older than the history: anchored at its oldest tick)
            base.body, prev = body, base
        else:
            nxt = ticks[i + 1] if i + 1 < len(ticks) else None
            w = 0.0 if nxt is None else (stamp_s - base.t_s) / (nxt.t_s - base.t_s)
            yaw = base.gyro_head_yaw_rad if nxt is None else (
                base.gyro_head_yaw_rad + w * (nxt.gyro_head_yaw_rad - base.gyro_head_yaw_rad))
            prev = _Tick(stamp_s, gait, gait, body, yaw)
            if nxt is None:
                ticks.append(prev)
                return
        for k in range(i + 1, len(ticks)):
            ticks[k].body = self._stepped(prev, ticks[k].t_s, ticks[k].gyro_head_yaw_rad)
            prev = ticks[k]

    def _fused_yaw(self, fix, at: gm.BodyMotion, swing: GaitInput) -> float:
        """The fix's yaw, or with a gyro the filter's blend of it with the yaw carried to its stamp."""
        sigma = max(fix.yaw_sigma_rad, FIX_YAW_SIGMA_FLOOR_RAD)
        if self.yaw_filter is None:
            return fix.yaw_rad
        if self.fix is None:  # the first fix: the gyro has carried nothing yet
            self.yaw_filter.cov[0, :] = self.yaw_filter.cov[:, 0] = 0.0
            self.yaw_filter.cov[0, 0] = sigma ** 2
            return fix.yaw_rad
        carried = gm.head_pose(self.fit, at, swing.phase_rad, swing.amp_rad)[1]
        innovation = wrap_angle(fix.yaw_rad - float(carried))
        gain = self.yaw_filter.correct(innovation, sigma, fix.stamp_s - self.fix.stamp_s)
        return float(carried) + gain * innovation

    def _gyro_head_yaw(self, samples, pan_at) -> float:
        """The gyro's integral (the camera's yaw, from an arbitrary zero) less the pan at the newest sample's
        stamp: the head's yaw as the gyro sees it, at that instant (nan without a gyro)."""
        for s in samples:
            if self.yaw_filter is None:
                self.yaw_filter = YawFilter(self._yaw_filter_kind)
            if self._gyro_t is not None and s.stamp_s > self._gyro_t:
                self._camera_yaw += s.yaw_rate_rad_s * (s.stamp_s - self._gyro_t)
            self._gyro_t = s.stamp_s if self._gyro_t is None else max(self._gyro_t, s.stamp_s)
        pan = None if pan_at is None or self._gyro_t is None else pan_at(self._gyro_t)
        return math.nan if self.yaw_filter is None else self._camera_yaw - (0.0 if pan is None else pan)

    def _sigma(self, age_s: float) -> tuple[float, float]:
        fix_xy, fix_yaw = self._anchor_sigma
        if self.yaw_filter is None:
            sxy, syaw = gm.sigma_at(self.fit, age_s, fix_xy, fix_yaw)
            return float(sxy), float(syaw)
        sxy, _ = gm.sigma_at(self.fit, age_s, fix_xy, fix_yaw)
        return float(sxy), self.yaw_filter.yaw_sigma_rad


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

"""Where the gait takes the head: the body's speed and turn rate from what the daemon commands (the gait's
amplitude, frequency and offset), and the head's swing about that smooth motion. Written once, for N robots at
once (arrays of any shape S): the daemon's head estimator (firmware_py/daemon/head_track.py) carries its pose
between marker fixes with it, and the environments' modelled sensing (sim_harness/sensing.py) does the same.

The model (fitted, not derived: `python -m sim_harness.gait_motion_fit` regenerates FIT from MuJoCo runs):

- state: the smooth body heading Θ (the head's yaw less its swing and bend), the smooth head point P, and the
  gait offset as the body has taken it up, φe (the commanded offset through a first-order lag, the servos
  and the body's shape following it);
- inputs per tick: the gait phase ϕ = 2π·f·t_gait, the amplitude the gait commands α (rad, with the slow-down
  and the start ramp applied), its frequency f, and the commanded offset φ_o;
- the head travels along Θ + o with o = k_b·φe (on an arc the head points ahead of the body's mean line) at
  v = f·c_λ·tanh(α/α₀)·(1 − c_φ·φe²), and Θ turns at v·κ, κ = k_κ·φe·(1 + k_κ3·φe²) (1/m);
- the head's yaw is Θ + o + α·(A sin ϕ + B cos ϕ), its position P + R(Θ + o)·α·[E sin 2ϕ + F cos 2ϕ,
  C sin ϕ + D cos ϕ] (along, across the direction of travel).

With a gyro, the measured yaw replaces the turn model (`step(..., yaw_step_rad=...)`); the speed and the swing
stay the model's. Valid for the gait it was fitted at (phase lag, joint count, module length: FIT.fitted_for);
the speed scales with f, the swing with α.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class GaitMotionFit:
    speed_per_hz_m: float  # c_λ: metres per gait period at full propulsion
    speed_alpha0_rad: float  # α₀: the amplitude at which propulsion is tanh(1) of full
    speed_offset_drop: float  # c_φ: speed lost to the offset, per rad²
    curvature_per_rad: float  # k_κ: 1/m of path curvature per rad of offset
    curvature_cubic: float  # k_κ3: per rad² (tighter than linear at large offsets)
    bend_per_offset: float  # k_b: the head's yaw and travel ahead of Θ, per rad of offset
    offset_lag_s: float  # τ: how fast the body takes up a new offset
    yaw_sin: float  # A, B: the head's yaw swing, rad per rad of amplitude
    yaw_cos: float
    lat_sin: float  # C, D: the head's sideways swing, m per rad of amplitude
    lat_cos: float
    along_sin2: float  # E, F: the head's swing along its travel (twice per period), m per rad
    along_cos2: float
    # how far the prediction strays from the truth with the age h of the anchor (fitted on the validation runs):
    # σ_xy(h)² = σ_fix² + (pos_rate·h)² + (pos_curve·h²)², σ_yaw(h)² = σ_fix² + (yaw_rate·h)²
    sigma_pos_rate_m_s: float
    sigma_pos_curve_m_s2: float
    sigma_yaw_rate_rad_s: float
    fitted_for: tuple[float, int, float] = (-1.2, 8, 0.12)  # (phase lag rad, joints, module length m)

    def as_vector(self) -> np.ndarray:
        return np.array([getattr(self, k) for k in MODEL_KEYS], dtype=float)

    @classmethod
    def from_vector(cls, values, base: GaitMotionFit) -> GaitMotionFit:
        kw = {k: getattr(base, k) for k in base.__dataclass_fields__}
        kw.update({k: float(v) for k, v in zip(MODEL_KEYS, values)})
        return cls(**kw)


MODEL_KEYS = ("speed_per_hz_m", "speed_alpha0_rad", "speed_offset_drop", "curvature_per_rad", "curvature_cubic",
              "bend_per_offset", "offset_lag_s", "yaw_sin", "yaw_cos", "lat_sin", "lat_cos", "along_sin2",
              "along_cos2")

# BEGIN FIT (written by `python -m sim_harness.gait_motion_fit --write`; do not edit by hand)
FIT = GaitMotionFit(
    speed_per_hz_m=0.53685, speed_alpha0_rad=0.1157, speed_offset_drop=1.0185, curvature_per_rad=7.8193,
    curvature_cubic=-0.079321, bend_per_offset=1.6364, offset_lag_s=0.063239, yaw_sin=0.46552,
    yaw_cos=-0.74449, lat_sin=-0.066428, lat_cos=-0.034409, along_sin2=0.0013914, along_cos2=-0.00424,
    sigma_pos_rate_m_s=0.03695, sigma_pos_curve_m_s2=0.0001, sigma_yaw_rate_rad_s=0.054499,
    fitted_for=(-1.2, 8, 0.12),
)
FIT_PROVENANCE = (
    'python -m sim_harness.gait_motion_fit: 6 MuJoCo runs of 60 s (seeds (1, 2, 3, 4, 5, 6)), gait α 0.3 rad, δ -1.2 rad, f [0.35, 0.5, 0.7] Hz, offset walk within ±0.4 rad, slowed ×0.5; validated on seeds (101, 102, 103)'
)
# END FIT


@dataclass
class BodyMotion:
    """The smooth motion of N robots (arrays of one shape S): Θ, P (S + (2,)), φe."""

    heading_rad: np.ndarray
    point_m: np.ndarray
    offset_taken_rad: np.ndarray

    def copy(self) -> BodyMotion:
        return BodyMotion(self.heading_rad.copy(), self.point_m.copy(), self.offset_taken_rad.copy())


def _rot(angle, vec):
    c, s = np.cos(angle), np.sin(angle)
    return np.stack([c * vec[0] - s * vec[1], s * vec[0] + c * vec[1]], axis=-1)


def head_swing(fit: GaitMotionFit, phase_rad, amp_rad, offset_taken_rad):
    """(yaw of the head ahead of Θ, [along, across] offset of the head from P in the travel frame)."""
    s1, c1, s2, c2 = np.sin(phase_rad), np.cos(phase_rad), np.sin(2 * phase_rad), np.cos(2 * phase_rad)
    yaw = fit.bend_per_offset * offset_taken_rad + amp_rad * (fit.yaw_sin * s1 + fit.yaw_cos * c1)
    along = amp_rad * (fit.along_sin2 * s2 + fit.along_cos2 * c2)
    across = amp_rad * (fit.lat_sin * s1 + fit.lat_cos * c1)
    return yaw, (along, across)


def anchor(fit: GaitMotionFit, head_xy_m, head_yaw_rad, phase_rad, amp_rad, offset_taken_rad) -> BodyMotion:
    """The smooth motion that puts the head at this pose at this point of the gait."""
    off = np.asarray(offset_taken_rad, dtype=float)
    yaw_ahead, swing = head_swing(fit, phase_rad, amp_rad, off)
    heading = np.asarray(head_yaw_rad, dtype=float) - yaw_ahead
    point = np.asarray(head_xy_m, dtype=float) - _rot(heading + fit.bend_per_offset * off, swing)
    return BodyMotion(heading, point, off.copy())


def head_pose(fit: GaitMotionFit, body: BodyMotion, phase_rad, amp_rad):
    """(xy S + (2,), yaw S) of the head for this motion at this point of the gait."""
    yaw_ahead, swing = head_swing(fit, phase_rad, amp_rad, body.offset_taken_rad)
    travel = body.heading_rad + fit.bend_per_offset * body.offset_taken_rad
    return body.point_m + _rot(travel, swing), body.heading_rad + yaw_ahead


def speed_and_turn(fit: GaitMotionFit, amp_rad, freq_hz, offset_taken_rad):
    """(v m/s, Θ's turn rate rad/s) of the gait as the body has taken it up."""
    off = offset_taken_rad
    speed = (freq_hz * fit.speed_per_hz_m * np.tanh(np.asarray(amp_rad) / fit.speed_alpha0_rad)
             * np.maximum(0.0, 1.0 - fit.speed_offset_drop * off * off))
    return speed, speed * fit.curvature_per_rad * off * (1.0 + fit.curvature_cubic * off * off)


def step(fit: GaitMotionFit, body: BodyMotion, dt_s, amp_rad, freq_hz, offset_rad,
         yaw_step_rad=None, swing_before: tuple | None = None, swing_after: tuple | None = None) -> BodyMotion:
    """The motion dt_s later under these commands (held over the step). With `yaw_step_rad` (a gyro's yaw
    change of the head over the step) and the (phase, amplitude) that shaped the body at both ends of it, the
    heading follows the measured yaw instead of the turn model. Returns a new BodyMotion."""
    lag = 1.0 - np.exp(-np.asarray(dt_s, dtype=float) / fit.offset_lag_s)
    off = body.offset_taken_rad + (np.asarray(offset_rad, dtype=float) - body.offset_taken_rad) * lag
    speed, turn = speed_and_turn(fit, amp_rad, freq_hz, off)
    if yaw_step_rad is None:
        heading = body.heading_rad + turn * dt_s
    else:  # the head's yaw moved by the measured step; Θ is what is left of it after the swing and bend
        if swing_before is None or swing_after is None:
            raise ValueError("a gyro step needs the swing (phase, amplitude) at both ends of it")
        before, _ = head_swing(fit, swing_before[0], swing_before[1], body.offset_taken_rad)
        after, _ = head_swing(fit, swing_after[0], swing_after[1], off)
        heading = body.heading_rad + yaw_step_rad - (after - before)
    k = fit.bend_per_offset
    travel = 0.5 * (body.heading_rad + k * body.offset_taken_rad + heading + k * off)
    point = body.point_m + np.asarray(speed * dt_s)[..., None] * np.stack([np.cos(travel), np.sin(travel)], axis=-1)
    return BodyMotion(np.asarray(heading, dtype=float), point, off)


def sigma_at(fit: GaitMotionFit, age_s, fix_xy_sigma_m=0.0, fix_yaw_sigma_rad=0.0):
    """(σ_xy m, σ_yaw rad) of the prediction age_s after its anchor (the fix's own σ and the model's growth)."""
    h = np.maximum(np.asarray(age_s, dtype=float), 0.0)
    sxy = np.sqrt(np.square(fix_xy_sigma_m) + (fit.sigma_pos_rate_m_s * h) ** 2 + (fit.sigma_pos_curve_m_s2 * h * h) ** 2)
    syaw = np.sqrt(np.square(fix_yaw_sigma_rad) + (fit.sigma_yaw_rate_rad_s * h) ** 2)
    return sxy, syaw

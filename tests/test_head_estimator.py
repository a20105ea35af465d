"""The one between-fix head estimator (firmware_py/daemon/head_track.py HeadEstimator, on firmware_py/gait_motion):
carried forward from the commanded gait, never back to an old fix, σ growing with age, late fixes carried to
now from their stamps, and the gyro's yaw (less the pan) with its bias learnt from the fixes."""
import math

import numpy as np
import pytest

from firmware_py import gait_motion as gm
from firmware_py.daemon.head_track import STILL, GaitInput, HeadEstimator
from firmware_py.devices.base import GyroSample
from firmware_py.localization.estimator import HeadPose

TICK_S = 0.02


def gait(t):
    """The daemon's gait at t: 0.5 Hz, α 0.3 rad, an offset that turns the robot left."""
    return GaitInput(2 * math.pi * 0.5 * t, 0.3, 0.5, 0.15)


def fix(x, y, yaw, stamp_s, sigma_xy=0.005, sigma_yaw=0.003):
    return HeadPose(x, y, yaw, 0, stamp_s, xy_sigma_m=sigma_xy, yaw_sigma_rad=sigma_yaw)


def run(est, ticks, t0=0.0, fixes=None, gyro=None, pan_at=None):
    """Tick the estimator as the daemon does: advance, a fix if one came, the tick's command."""
    out = []
    for k in range(ticks):
        t = t0 + k * TICK_S
        est.advance(t, gyro(t) if gyro else (), pan_at)
        if fixes and t in fixes:
            est.add_fix(fixes[t])
        out.append(est.pose_at(t))
        est.command(t, gait(t))
    return out


def test_between_fixes_the_pose_moves_on_with_the_gait_and_its_sigma_grows():
    """Two seconds without a fix: the head is carried along at the gait's speed, never back to the fix."""
    est = HeadEstimator()
    poses = run(est, 101, fixes={0.0: fix(1.0, 2.0, 0.3, 0.0)})
    xy = np.array([p.xy for p in poses])
    steps = np.hypot(*np.diff(xy, axis=0).T)
    speed, _ = gm.speed_and_turn(gm.FIT, 0.3, 0.5, 0.15)
    assert np.hypot(*(xy[-1] - xy[0])) > 0.8 * float(speed) * 2.0  # moved on ~0.5 m in 2 s
    assert steps.max() < 3 * float(speed) * TICK_S  # in small steps: no jump, forward or back
    ages = [p.age_s for p in poses]
    sigmas = [p.sigma_xy_m for p in poses]
    assert ages[-1] == pytest.approx(2.0) and np.all(np.diff(sigmas) > 0)
    assert sigmas[0] == pytest.approx(0.01, abs=1e-3) and sigmas[-1] > 0.05  # the fix's floor, then the model's
    assert est.age_s(2.0) == pytest.approx(2.0)  # the staleness rules still count from the fix


def test_a_still_body_stays_where_the_fix_put_it():
    est = HeadEstimator()
    est.advance(0.0)
    est.add_fix(fix(1.0, 2.0, 0.3, 0.0))
    for k in range(1, 50):
        est.advance(k * TICK_S)
        est.command(k * TICK_S, STILL)
    p = est.pose_at(49 * TICK_S)
    assert (p.x_m, p.y_m, p.yaw_rad) == pytest.approx((1.0, 2.0, 0.3), abs=1e-9)


def test_a_late_fix_is_anchored_at_its_stamp_and_carried_to_now():
    """A fix that reaches the tick 0.1 s after its exposure (latency, a detection worker) ends where the same fix
    taken in time would have been carried to."""
    on_time, late = HeadEstimator(), HeadEstimator()
    run(on_time, 20, fixes={0.0: fix(0.0, 0.0, 0.0, 0.0), 0.2: fix(0.055, 0.004, 0.08, 0.2)})
    run(late, 15, fixes={0.0: fix(0.0, 0.0, 0.0, 0.0)})
    late.advance(0.3)
    late.add_fix(fix(0.055, 0.004, 0.08, 0.2))  # exposed at 0.2 s, here at 0.3 s
    late.command(0.3, gait(0.3))
    run(late, 5, t0=0.32)
    a, b = on_time.pose_at(0.38), late.pose_at(0.38)
    assert (a.x_m, a.y_m, a.yaw_rad) == pytest.approx((b.x_m, b.y_m, b.yaw_rad), abs=1e-9)
    assert a.age_s == pytest.approx(0.18)


def test_the_pose_is_queried_at_any_time_of_the_held_ticks():
    """The prior for a frame's stamp between two ticks lies between the poses at those ticks."""
    est = HeadEstimator()
    poses = run(est, 30, fixes={0.0: fix(0.0, 0.0, 0.0, 0.0)})
    mid = est.pose_at(0.51)
    lo, hi = poses[25], poses[26]
    assert min(lo.x_m, hi.x_m) <= mid.x_m <= max(lo.x_m, hi.x_m)


def gyro_of(rate_rad_s, bias_rad_s):
    """The camera's gyro at 200 Hz: a constant true yaw rate (the pan held still), read with a bias."""
    def samples(t):
        return [GyroSample(t - TICK_S + (i + 1) * 0.005, rate_rad_s + bias_rad_s) for i in range(4)]
    return samples


@pytest.mark.parametrize("kind", ["kalman", "complementary"])
def test_the_gyro_gives_the_yaw_and_its_bias_is_learnt_from_the_fixes(kind):
    """A head turning at 0.2 rad/s, a gyro 0.6 °/s off: after 8 s of fixes every 0.1 s the bias is known, and
    through a 2 s gap the yaw stays within 0.3° (the bias alone would have put it 1.2° off)."""
    rate, bias = 0.2, math.radians(0.6)
    est = HeadEstimator(yaw_filter=kind)
    fixes = {round(k * 0.1, 2): None for k in range(101)}
    for t in range(501):
        t_s = round(t * TICK_S, 2)
        est.advance(t_s, gyro_of(rate, bias)(t_s) if t > 0 else ())
        if t_s in fixes and t_s <= 8.0:
            p = est.pose_at(t_s) or fix(0.0, 0.0, 0.0, 0.0)
            est.add_fix(fix(p.x_m, p.y_m, rate * t_s, t_s))  # the fix's yaw: the truth
        est.command(t_s, STILL)
    assert est.has_gyro and est.yaw_filter.bias_rad_s == pytest.approx(bias, rel=0.2)
    p = est.pose_at(10.0)
    assert abs(p.yaw_rad - rate * 10.0) < math.radians(0.3)  # 2 s after the last fix


def test_the_head_turn_is_the_gyros_less_the_pan():
    """The camera turns with the pan: a pan slewing at 3 rad/s on a still head leaves the head's yaw alone."""
    est = HeadEstimator()
    pan = lambda t: 3.0 * t
    est.advance(0.0)
    est.add_fix(fix(0.0, 0.0, 0.5, 0.0))
    for k in range(1, 20):
        t = k * TICK_S
        est.advance(t, gyro_of(3.0, 0.0)(t), pan)
        est.command(t, STILL)
    assert est.pose_at(19 * TICK_S).yaw_rad == pytest.approx(0.5, abs=1e-6)

"""The modelled head-pose estimate (sim_harness/sensing.py): latency, frame rate, noise, and the daemon's own
carry-forward (firmware_py.daemon.head_track.HeadEstimator on firmware_py.gait_motion), batched for N snakes
with per-snake knobs and resets."""
import math

import numpy as np
import pytest

from firmware_py import gait_motion as gm
from firmware_py.daemon.head_track import GaitInput, HeadEstimator
from firmware_py.localization.estimator import HeadPose
from sim_harness.perturb import POSE_NOISE_YAW_LEVER_M
from sim_harness.sensing import GaitTicks, SensedHeadPose

TICK_S = 0.02


def _line(t_s, v_m_s=0.27):
    """True pose on a straight line at constant speed."""
    t = np.asarray(t_s, dtype=float)
    return np.stack([v_m_s * t, 0.3 + 0 * t, 0.1 + 0 * t], axis=-1)


def test_latency_delays_the_fix_by_whole_ticks():
    """A step in the true position shows in the estimate at the first tick ≥ latency after it (frames every
    tick), for each snake's own latency."""
    latencies = np.array([0.0, 0.02, 0.05, 0.12])
    s = SensedHeadPose(len(latencies), TICK_S, np.random.default_rng(1))
    s.reset(np.arange(4), [0.0, 0.0, 0.0], {"camera_latency_s": latencies, "camera_fps": 50.0})
    first_seen = np.full(4, np.nan)
    for k in range(1, 40):
        t = k * TICK_S
        true = np.zeros((4, 3))
        if t >= 0.2 - 1e-9:
            true[:, 0] = 1.0
        est = s.step(true)
        newly = np.isnan(first_seen) & (est[:, 0] > 0.5)
        first_seen[newly] = t
    expected = 0.2 + np.ceil(latencies / TICK_S - 1e-9) * TICK_S
    assert np.allclose(first_seen, expected)
    assert np.all(s.fix_stamp_s <= s.t_s - latencies + 1e-9)  # stamped at exposure, not at arrival


def test_frame_rate_holds_the_fix_between_frames():
    fps = np.array([10.0, 15.0, 30.0])
    s = SensedHeadPose(3, TICK_S, np.random.default_rng(2))
    s.reset(np.arange(3), [0.0, 0.0, 0.0], {"camera_fps": fps})
    stamps = [[] for _ in range(3)]
    for k in range(1, 501):  # 10 s
        before = s.fixes.copy()
        s.step(_line(np.full(3, k * TICK_S)))
        for i in np.flatnonzero(s.fixes > before):
            stamps[i].append(s.fix_stamp_s[i])
    for i, f in enumerate(fps):
        gaps = np.diff(stamps[i])
        assert len(stamps[i]) == pytest.approx(10 * f, abs=1.5)
        assert gaps.mean() == pytest.approx(1 / f, rel=0.02)
        assert gaps.max() <= 1 / f + TICK_S + 1e-9  # frames fall on ticks: at most one tick late


def test_noise_sigma_is_pose_noise_on_xy_and_scaled_on_yaw():
    n = 300
    s = SensedHeadPose(n, TICK_S, np.random.default_rng(3))
    s.reset(np.arange(n), [1.0, 2.0, 0.5], {"camera_fps": 25.0, "pose_noise_m": 0.02})
    fixes = []
    for _ in range(50):  # 1 s: ~25 frames per snake
        before = s.fixes.copy()
        s.step(np.tile([1.0, 2.0, 0.5], (n, 1)))
        got = s.fixes > before
        fixes.append(np.column_stack([s.fix_xy[got], s.fix_yaw[got]]))
    err = np.concatenate(fixes) - [1.0, 2.0, 0.5]
    assert len(err) > 5000
    assert err[:, 0].std() == pytest.approx(0.02, rel=0.05) and err[:, 1].std() == pytest.approx(0.02, rel=0.05)
    assert err[:, 2].std() == pytest.approx(0.02 / POSE_NOISE_YAW_LEVER_M, rel=0.05)
    assert abs(err[:, :2].mean()) < 0.002
    assert abs(np.corrcoef(err[:, 0], err[:, 1])[0, 1]) < 0.05


def _gait(t):
    """A controller-like command: the gait's phase and amplitude (ramped in over 2 s), an offset that moves."""
    return GaitInput(2 * math.pi * 0.5 * t, 0.3 * min(1.0, t / 2.0), 0.5, 0.3 * math.sin(0.7 * t))


def _gait_ticks(t, n):
    g = _gait(t)
    return GaitTicks(*(np.full(n, v) for v in (g.phase_rad, g.amp_rad, g.freq_hz, g.offset_rad)))


def _fix(pose, stamp_s):
    return HeadPose(float(pose[0]), float(pose[1]), float(pose[2]), 0, float(stamp_s))


def _reference(latency_s, fps, phase_s, seconds, truth):
    """One snake, event by event, with the daemon's HeadEstimator and its tick order (advance, a fix if one
    arrived, the tick's command): the camera twin's capture schedule, frames delivered at the first tick at
    least the latency after exposure, newest first."""
    est = HeadEstimator()
    est.advance(0.0)
    est.add_fix(_fix(truth(0.0), 0.0))
    est.command(0.0, _gait(0.0))
    next_s, period, flight, out = phase_s, 1.0 / fps, [], []
    for k in range(1, round(seconds / TICK_S) + 1):
        t = k * TICK_S
        est.advance(t)
        if t + 1e-9 >= next_s:
            next_s += period
            if next_s <= t:
                next_s = t + period
            flight.append((t, truth(t)))
        arrived = [f for f in flight if f[0] + latency_s <= t + 1e-9]
        if arrived:
            stamp, pose = arrived[-1]
            flight = [f for f in flight if f[0] > stamp]
            est.add_fix(_fix(pose, stamp))
        p = est.pose_at(t)
        out.append([p.x_m, p.y_m, p.yaw_rad])
        est.command(t, _gait(t))
    return np.array(out)


def _curvy(t):
    return np.array([0.27 * t, 0.3 * np.sin(2.0 * t), 0.6 * np.cos(2.0 * t)])


def _run_batch(truth, latency, fps, seconds, seed=4):
    n = len(fps)
    s = SensedHeadPose(n, TICK_S, np.random.default_rng(seed))
    s.reset(np.arange(n), truth(0.0), {"camera_latency_s": latency, "camera_fps": fps})
    phase = s.next_exposure_s.copy()
    got = [s.step(np.tile(truth(k * TICK_S), (n, 1)), _gait_ticks((k - 1) * TICK_S, n))
           for k in range(1, int(seconds / TICK_S) + 1)]
    return np.array(got), phase


def test_batched_estimate_matches_the_daemons_head_estimator():
    """One model: N snakes at once (sensing.py) give what the daemon's HeadEstimator gives, late fixes anchored
    at their stamps and carried through the commands held since."""
    latency = np.array([0.0, 0.03, 0.07, 0.12, 0.12])
    fps = np.array([30.0, 10.0, 17.0, 30.0, 12.0])
    got, phase = _run_batch(_curvy, latency, fps, 6.0)
    for i in range(len(fps)):
        ref = _reference(latency[i], fps[i], phase[i], 6.0, _curvy)
        np.testing.assert_allclose(got[:, i, :2], ref[:, :2], atol=1e-9, err_msg=f"snake {i}")
        assert np.all(np.abs(np.angle(np.exp(1j * (got[:, i, 2] - ref[:, 2])))) < 1e-9), f"snake {i}"


def _model_truth():
    """A head that moves exactly as the gait model says under _gait: the carry-forward has nothing to miss."""
    fit = gm.FIT
    body = gm.anchor(fit, (0.0, 0.0), 0.3, 0.0, 0.0, 0.0)
    poses = {0: (0.0, 0.0, 0.3)}
    for k in range(1, 400):
        g = _gait((k - 1) * TICK_S)
        body = gm.step(fit, body, TICK_S, g.amp_rad, g.freq_hz, g.offset_rad)
        now = g.later(TICK_S)
        xy, yaw = gm.head_pose(fit, body, now.phase_rad, now.amp_rad)
        poses[k] = (float(xy[0]), float(xy[1]), float(yaw))
    return lambda t: np.array(poses[round(t / TICK_S)])


def test_between_late_fixes_the_estimate_follows_a_head_that_moves_as_the_model_says():
    """Never the last fix held or jumped back to: with latency and a slow camera the estimate is the truth on
    every tick, when the truth moves as the model does (the model's own error is measured in docs)."""
    truth = _model_truth()
    got, _ = _run_batch(truth, np.array([0.12, 0.05]), np.array([10.0, 12.0]), 7.0)
    want = np.array([truth(k * TICK_S) for k in range(1, len(got) + 1)])
    np.testing.assert_allclose(got[:, :, :2], np.stack([want[:, :2]] * 2, axis=1), atol=1e-9)
    assert np.hypot(*np.diff(want[:, :2], axis=0).T).sum() > 1.5  # it did drive, and turn
    assert np.ptp(want[:, 2]) > 1.0


def test_resetting_one_snake_leaves_the_others_alone():
    knobs = {"camera_latency_s": [0.05, 0.1, 0.0], "camera_fps": [10.0, 20.0, 30.0]}
    a = SensedHeadPose(3, TICK_S, np.random.default_rng(5))
    b = SensedHeadPose(3, TICK_S, np.random.default_rng(5))
    for s in (a, b):
        s.reset(np.arange(3), _curvy(0.0), knobs)
    for k in range(1, 150):
        pose = np.tile(_curvy(k * TICK_S), (3, 1))
        ea, eb = a.step(pose), b.step(pose)
        if k == 70:  # snake 1 starts a new episode elsewhere, with other knobs
            a.reset(1, [5.0, -1.0, 2.0], {"camera_latency_s": 0.12, "camera_fps": 12.0, "pose_noise_m": 0.01})
            assert a.t_s[1] == 0.0 and np.allclose(a.fix_xy[1], [5.0, -1.0], atol=0.05)
        assert np.array_equal(ea[[0, 2]], eb[[0, 2]])
    assert a.t_s[0] == pytest.approx(149 * TICK_S) and a.t_s[1] == pytest.approx(79 * TICK_S)


def test_knobs_outside_what_the_queue_holds_are_refused():
    s = SensedHeadPose(2, TICK_S, max_latency_s=0.12)
    with pytest.raises(ValueError, match="camera_latency_s"):
        s.reset(0, [0, 0, 0], {"camera_latency_s": 0.2})
    with pytest.raises(ValueError, match="camera_fps"):
        s.reset(0, [0, 0, 0], {"camera_fps": 0.0})

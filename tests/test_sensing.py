"""The modelled head-pose estimate (sim_harness/sensing.py): latency, frame rate, noise, and the daemon's own
carry-forward (firmware_py.daemon.head_track), batched for N snakes with per-snake knobs and resets."""
import numpy as np
import pytest

from firmware_py.daemon.head_track import HeadTrack, track_predict, track_velocity
from sim_harness.perturb import POSE_NOISE_YAW_LEVER_M
from sim_harness.sensing import SensedHeadPose

TICK_S = 0.02


def test_vector_carry_forward_agrees_with_the_daemons_head_track():
    """One formula: HeadTrack (scalar, the daemon's) and track_velocity/track_predict on N tracks at once."""
    rng = np.random.default_rng(0)
    n, steps = 6, 80
    tracks = [HeadTrack() for _ in range(n)]
    xy, stamp, vel = np.zeros((n, 2)), np.zeros(n), np.zeros((n, 2))
    for tr in tracks:
        tr.update(0.0, 0.0, 0.0)
    t = np.zeros(n)
    for _ in range(steps):
        # irregular fix intervals, some longer than the 0.5 s gap and some zero (a repeated stamp)
        t = t + rng.choice([0.0, 0.033, 0.1, 0.2, 0.7], size=n)
        new_xy = xy + rng.normal(0, 0.05, (n, 2))
        for i, tr in enumerate(tracks):
            tr.update(new_xy[i, 0], new_xy[i, 1], t[i])
        vel = track_velocity(new_xy, t, xy, stamp, vel, 0.5, 0.5)
        xy, stamp = new_xy, t.copy()
        for age in (-0.01, 0.0, 0.05, 0.25, 0.3):
            batch = track_predict(xy, stamp, vel, t + age, 0.25)
            for i, tr in enumerate(tracks):
                assert np.array_equal(tr.predict(t[i] + age), batch[i])
        for i, tr in enumerate(tracks):
            assert np.array_equal(tr.velocity, vel[i])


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


def _reference(latency_s, fps, phase_s, seconds, truth, bend=None):
    """One snake, event by event, with the daemon's HeadTrack: the camera twin's capture schedule, frames
    delivered at the first tick at least the latency after exposure, newest first."""
    track = HeadTrack()
    p0 = truth(0.0)
    track.update(p0[0], p0[1], 0.0)
    yaw_mean = p0[2] - (0.0 if bend is None else bend(0.0))
    fix_yaw = p0[2]
    next_s, period, flight, out = phase_s, 1.0 / fps, [], []
    for k in range(1, round(seconds / TICK_S) + 1):
        t = k * TICK_S
        if t + 1e-9 >= next_s:
            next_s += period
            if next_s <= t:
                next_s = t + period
            flight.append((t, truth(t)))
        arrived = [f for f in flight if f[0] + latency_s <= t + 1e-9]
        if arrived:
            stamp, pose = arrived[-1]
            flight = [f for f in flight if f[0] > stamp]
            track.update(pose[0], pose[1], stamp)
            fix_yaw = pose[2]
            yaw_mean = pose[2] - (0.0 if bend is None else bend(t))
        xy = track.predict(t)
        out.append([xy[0], xy[1], fix_yaw if bend is None else yaw_mean + bend(t)])
    return np.array(out)


def _curvy(t):
    return np.array([0.27 * t, 0.3 * np.sin(2.0 * t), 0.6 * np.cos(2.0 * t)])


def _bend(t):
    return 0.2 * np.sin(np.pi * t)


@pytest.mark.parametrize("with_bend", [False, True])
def test_batched_estimate_matches_the_daemons_carry_forward(with_bend):
    latency = np.array([0.0, 0.03, 0.07, 0.12, 0.12])
    fps = np.array([30.0, 10.0, 17.0, 30.0, 12.0])
    n, seconds = len(fps), 6.0
    s = SensedHeadPose(n, TICK_S, np.random.default_rng(4))
    s.reset(np.arange(n), _curvy(0.0), {"camera_latency_s": latency, "camera_fps": fps},
            bend_rad=_bend(0.0) if with_bend else None)
    phase = s.next_exposure_s.copy()
    got = []
    for k in range(1, int(seconds / TICK_S) + 1):
        t = k * TICK_S
        got.append(s.step(np.tile(_curvy(t), (n, 1)), np.full(n, _bend(t)) if with_bend else None))
    got = np.array(got)
    for i in range(n):
        ref = _reference(latency[i], fps[i], phase[i], seconds, _curvy, _bend if with_bend else None)
        assert np.allclose(got[:, i], ref, atol=1e-12), f"snake {i}"
    # the carry-forward helps: closer to the truth than the last fix held as it is
    truth = np.array([_curvy(k * TICK_S) for k in range(1, int(seconds / TICK_S) + 1)])
    assert np.abs(got[:, 3, :2] - truth[:, :2]).mean() < 0.03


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

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_py.daemon.timing import TickTimes
from firmware_py.gait import GaitParams, gait_angles, link_yaws, mean_link_yaw
from firmware_py.observation import OBS_SIZE, build_observation
from firmware_py.reward import RewardParams, path_reward, reward_terms

GAIT = GaitParams(amplitude_rad=0.6, frequency_hz=1.0, phase_lag_rad=0.8, offset_limit_rad=0.4, joint_limit_rad=1.2)


@settings(max_examples=50, deadline=None)
@given(t=st.floats(0, 100), off=st.floats(-0.4, 0.4))
def test_gait_has_its_period_phase_lag_and_offset(t, off):
    a = gait_angles(GAIT, t, off)
    np.testing.assert_allclose(gait_angles(GAIT, t + GAIT.period_s, off), a, atol=1e-9)
    # joint i+1 lags joint i by δ: it reaches joint i's value δ/ω later... i.e. φ_{i+1}(t) = φ_i(t + δ/ω)
    shifted = gait_angles(GAIT, t + GAIT.phase_lag_rad / GAIT.omega_rad_s, off)
    np.testing.assert_allclose(a[1:], shifted[:-1], atol=1e-9)
    # the mean over one period is the offset
    ts = t + np.linspace(0, GAIT.period_s, 200, endpoint=False)
    mean = np.mean([gait_angles(GAIT, v, off) for v in ts], axis=0)
    np.testing.assert_allclose(mean, off, atol=1e-9)


def test_gait_respects_offset_and_joint_limits():
    wide = GaitParams(1.0, 1.0, 0.8, 0.5, 1.2)
    assert np.max(np.abs([gait_angles(wide, t, 5.0) for t in np.linspace(0, 1, 50)])) <= 1.2
    assert np.mean([gait_angles(GAIT, t, 5.0)[0] for t in np.linspace(0, 1, 400, endpoint=False)]) == pytest.approx(0.4)


def test_link_yaws_follow_the_sign_convention():
    q = np.zeros(8)
    q[0] = 0.3  # head points left of module 2
    yaws = link_yaws(1.0, q)
    assert yaws[0] == 1.0 and yaws[1] == pytest.approx(0.7) and yaws[-1] == pytest.approx(0.7)
    assert mean_link_yaw(0.0, np.full(8, 0.1)) == pytest.approx(-np.mean(np.cumsum([0] + [0.1] * 8)))


REWARD = RewardParams(c_p=1.0, d1_m=0.05, d2_m=1.0, decay_m=0.25, c_e=10.0, c_h=0.5, phi_star_rad=0.45)


def test_path_reward_piecewise_as_eq_10():
    assert path_reward(REWARD, 0.01) == 1.0
    assert path_reward(REWARD, -0.3) == pytest.approx(math.exp((0.05 - 0.3) / 0.25))
    assert path_reward(REWARD, 1.01) == 0.0


def test_reward_terms_sum_as_eq_9():
    terms = reward_terms(REWARD, d_p_next_m=0.0, d_e_m=3.0, d_e_next_m=2.9, head_cmd_rad=0.0, head_cmd_next_rad=0.5)
    assert terms.r_e == pytest.approx(1.0) and terms.p_h == 0.5
    assert terms.total == pytest.approx(1.0 + 1.0 - 0.5)
    calm = reward_terms(REWARD, 0.0, 3.0, 3.0, 0.0, 0.2)
    assert calm.p_h == 0.0 and set(calm.as_info()) == {"r_p", "r_e", "p_h", "r_target", "reward"}


def test_observation_layout_and_clipping():
    obs = build_observation(0.2, 12.0, np.arange(8) * 0.1, d_e_clip_m=5.0)
    assert obs.shape == (OBS_SIZE,) and obs.dtype == np.float32
    assert obs[0] == pytest.approx(0.2) and obs[1] == 5.0 and obs[9] == pytest.approx(0.7)
    assert build_observation(0, -1.0, np.zeros(8), 5.0)[1] == 0.0


def test_tick_times_percentiles_in_constant_memory():
    rng = np.random.default_rng(0)
    xs = rng.gamma(2.0, 0.8, size=20000)
    tt = TickTimes()
    for v in xs:
        tt.add(float(v))
    for q in (50, 99):
        assert tt.percentile(q) == pytest.approx(np.percentile(xs, q), abs=0.011)
    assert tt.max_ms == xs.max() and tt.n == xs.size and tt.counts.nbytes < 200_000

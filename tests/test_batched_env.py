"""The batched env (N snakes on mujoco.rollout) against the single SnakeEnv and the firmware_py scalar forms."""
from __future__ import annotations

import mujoco
import numpy as np
import pytest

from firmware_py.config import load_config
from firmware_py.gait import gait_angles, gait_angles_batch
from firmware_py.observation import build_observation, build_observations, tangent_ahead
from firmware_py.paths import PathBatch, parse_path
from firmware_py.reward import reward_terms, reward_terms_batch
from sim_harness import model as sim
from sim_harness.envs.snake_env import DEFAULT_CONFIG, SnakeEnv
from sim_harness.envs.vector_env import BatchedSnakeEnv

SPECS = ["line:y=0.7", "sine:a=0.6,w=2.5,phi=-0.4", "circle:r=2.2", "sine:a=0.3,w=1.7,phi=0.9", "line:y=-1.1"]


def test_batched_and_single_env_give_the_same_trajectory():
    """Five snakes on five paths in one batch, each against its own single env: same states, rewards, ends."""
    starts = [(0.0, 0.0, 0.0), (0.2, -0.5, 1.0), (0.0, -2.0, 0.3), (-0.3, 0.4, -2.5), (0.1, 0.1, 3.0)]
    rng = np.random.default_rng(3)
    actions = rng.uniform(-0.4, 0.4, (40, len(SPECS), 1))
    batched = BatchedSnakeEnv(len(SPECS), "hierarchical", nthread=2)
    singles = [SnakeEnv("hierarchical") for _ in SPECS]
    _obs_b, _ = batched.reset(seed=0)
    for i, (spec, start) in enumerate(zip(SPECS, starts)):  # the same task in both
        batched.batch.reset(i, type(batched.batch.tasks[i])(spec, start, 4.5))
        singles[i].reset(seed=0, options={"path": spec, "start": start, "target_distance_m": 4.5})
    for k in range(actions.shape[0]):
        r = batched.batch.step(actions[k])
        for i, env in enumerate(singles):
            obs, reward, term, trunc, info = env.step(actions[k, i])
            np.testing.assert_allclose(r.obs[i], obs, rtol=0, atol=1e-6)
            assert r.reward[i] == pytest.approx(reward, abs=1e-9)
            assert (bool(r.terminated[i]), bool(r.truncated[i])) == (term, trunc)
            assert r.info["head_x_m"][i] == pytest.approx(info["head_x_m"], abs=1e-9)
    batched.close()


def test_autoreset_returns_the_final_observation_and_starts_a_new_episode():
    env = BatchedSnakeEnv(4, "hierarchical", nthread=1)
    env.reset(seed=1, options={"path": "line:y=2.9", "start": (0.0, 0.0, 0.0)})  # 2.9 m off: a hard right turn
    # leaves the 3 m band soon
    for _ in range(300):
        obs, _reward, term, trunc, info = env.step(np.full((4, 1), -0.4))
        if np.any(term | trunc):
            break
    done = np.flatnonzero(term | trunc)
    assert done.size and "final_obs" in info
    i = done[0]
    assert term[i] and abs(info["final_obs"][i][0]) > env.cfg.sim.off_track_m  # the old episode's last d_p
    assert env.batch.steps[i] == 0  # a new episode, 2.9 m below the same line again
    assert obs[i][0] == pytest.approx(-2.9, abs=0.01)
    env.close()


def test_each_snake_may_have_its_own_model():
    """A heavier snake on the same task and actions moves differently: the per-snake model is used."""
    env = BatchedSnakeEnv(2, "hierarchical", nthread=1)
    env.reset(seed=0, options={"path": "line:y=0", "start": (0.0, 0.0, 0.0)})
    heavy = sim.build_model(timestep_s=env.cfg.rates.physics_step_s)
    heavy.body_mass[:] *= 1.6
    env.batch.set_model(1, heavy)
    env.batch.reset(1, env.batch.tasks[0])
    for _ in range(30):
        _, _, _, _, info = env.step(np.zeros((2, 1)))
    assert abs(info["head_x_m"][0] - info["head_x_m"][1]) > 0.01
    env.close()


def test_head_pose_from_qpos_matches_mjdata():
    m = sim.build_model(timestep_s=0.01)
    idx, d = sim.SnakeIndex.of(m), mujoco.MjData(m)
    sim.reset(m, d, idx, 0.3, -0.2, 2.5)
    d.ctrl[idx.joint_act] = 0.3
    mujoco.mj_step(m, d, nstep=37)
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(sim.head_poses_from_qpos(m, idx, d.qpos[None])[0], sim.head_pose(d, idx), atol=1e-12)


# ------------------------------------------------------------------ vector forms agree with the scalar ones
def test_path_batch_agrees_with_each_path():
    rng = np.random.default_rng(0)
    batch = PathBatch(len(SPECS))
    paths = [parse_path(s) for s in SPECS]
    for i, p in enumerate(paths):
        batch.set(i, p)
    for _ in range(20):
        xy = rng.uniform(-3, 5, (len(SPECS), 2))
        closest, yaw, s, d_p = batch.project(xy)
        pts, tan = batch.points_at(s + 0.7)
        for i, p in enumerate(paths):
            one = p.project(xy[i])
            np.testing.assert_allclose(closest[i], one.closest_xy, atol=1e-12)
            assert (yaw[i], s[i], d_p[i]) == pytest.approx((one.tangent_yaw_rad, one.s_m, one.d_p_m), abs=1e-12)
            np.testing.assert_allclose(pts[i], p.point_at(s[i] + 0.7), atol=1e-12)
            assert tan[i] == pytest.approx(p.tangent_yaw_at(s[i] + 0.7), abs=1e-12)


def test_sine_point_at_inverts_its_arc_length():
    p = parse_path("sine:a=1.0,w=3.1416,phi=0.3")
    for s in np.linspace(-2, 12, 15):
        assert p.project(p.point_at(s)).s_m == pytest.approx(s, abs=1e-4)


def test_gait_reward_and_observation_batches_agree_with_one_robot():
    g = load_config(DEFAULT_CONFIG).gait
    t = np.array([[0.0, 0.02, 0.04], [1.3, 1.32, 1.34]])
    q = gait_angles_batch(g, t, np.array([[0.2], [-0.9]]), np.array([[1.0, 1.0, 1.0], [0.5, 0.5, 0.5]]))
    np.testing.assert_allclose(q[0], gait_angles(g, t[0], 0.2))
    np.testing.assert_allclose(q[1], gait_angles(g, t[1], -0.9, np.full(3, 0.5)))
    params = load_config(DEFAULT_CONFIG).reward
    batch = reward_terms_batch(params, np.array([0.05, 1.2]), np.array([3.0, 3.0]), np.array([2.97, 3.01]),
                               np.array([0.0, 0.0]), np.array([0.2, 0.01]), 0.1, np.array([False, True]))
    for i, (dp, de1, h1, reached) in enumerate([(0.05, 2.97, 0.2, False), (1.2, 3.01, 0.01, True)]):
        one = reward_terms(params, dp, 3.0, de1, 0.0, h1, 0.1, reached)
        assert batch["reward"][i] == pytest.approx(one.total)
    path = parse_path("circle:r=2.0")
    joints, psi = np.linspace(-0.3, 0.3, 8), path.tangent_yaw_at(1.6)
    obs = build_observations("heading_preview", np.array([0.1]), np.array([7.0]), joints[None], 5.0,
                             np.array([1.0]), np.array([psi]), tangent_ahead(path, 1.6)[None])[0]
    one = build_observation(0.1, 7.0, joints, 5.0, "heading_preview", 1.0, psi, tangent_ahead(path, 1.6))
    np.testing.assert_array_equal(obs, one)
    assert obs[1] == 5.0 and obs[4] == pytest.approx(0.25) and obs[5] == pytest.approx(0.5)  # Δψ = L / R


def test_perturbed_snakes_get_their_physics_zero_errors_and_sensing():
    """Snake 0 nominal, snake 1 with camera latency and noise, snake 2 slippery and heavy with zero errors:
    same task and actions. Reward and termination use the truth; the observation of snake 1 the estimate."""
    from sim_harness.envs.batch import SnakeBatch
    from sim_harness.envs.tasks import Task

    cfg = load_config(DEFAULT_CONFIG)
    batch = SnakeBatch(3, "hierarchical", cfg, cfg.reward, perturbable=True, seed=4)
    task = Task("line:y=0.5", (0.0, 0.0, 0.0), 4.5)
    batch.reset(0, task)
    batch.reset(1, task, {"camera_latency_s": 0.1, "camera_fps": 10, "pose_noise_m": 0.02})
    batch.reset(2, task, {"lateral_friction": 0.4, "mass": 1.3, "joint_zero_error_rad": 0.05})
    assert np.max(np.abs(batch.zero_error[2])) == pytest.approx(0.05) and not batch.zero_error[:2].any()
    assert batch.models[2].body_mass[1] == pytest.approx(1.3 * batch.model.body_mass[1])
    gaps = []
    for _ in range(40):
        r = batch.step(np.full((3, 1), 0.1))
        gaps.append(abs(r.obs[1][0] - r.info["d_p_m"][1]))
        assert r.obs[0][0] == pytest.approx(r.info["d_p_m"][0], abs=1e-6)  # nominal: the truth
    assert np.mean(gaps) > 0.005  # the estimate lags and is noisy
    assert abs(batch.pose[0, 1] - batch.pose[1, 1]) < 1e-9  # sensing does not touch snake 1's physics
    assert abs(batch.pose[0, 1] - batch.pose[2, 1]) > 0.01  # snake 2 moves differently
    batch.close()


def test_tangents_ahead_agree_with_points_at():
    batch = PathBatch(len(SPECS))
    for i, spec in enumerate(SPECS):
        batch.set(i, parse_path(spec))
    s = np.linspace(-1.0, 6.0, len(SPECS))
    got = batch.tangents_ahead(s, (0.5, 1.0))
    for k, ahead in enumerate((0.5, 1.0)):
        np.testing.assert_allclose(got[:, k], batch.points_at(s + ahead)[1], atol=1e-12)

"""The training environments: Gymnasium's contract, determinism, the paper's task and the LOS baseline."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import sim_harness  # noqa: F401  (registers the ids)
from firmware_py.angles import wrap_angle
from firmware_py.controllers import LineOfSight, LosParams, PlainGait
from sim_harness.rollout import rollout

IDS = ["SnakeHierarchical-v0", "SnakeEndToEnd-v0"]


@pytest.mark.parametrize("env_id", IDS)
def test_check_env_passes(env_id):
    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    assert env.unwrapped.model is not None and env.unwrapped.data is not None


@pytest.mark.parametrize("env_id", IDS)
def test_same_seed_same_trajectory(env_id):
    def run(seed):
        env = gym.make(env_id)
        env.reset(seed=seed)
        env.action_space.seed(seed)
        out = []
        for _ in range(30):
            obs, r, term, trunc, info = env.step(env.action_space.sample())
            out.append(np.concatenate([obs, [r, info["head_x_m"], info["head_y_m"]]]))
            if term or trunc:
                break
        return env.unwrapped.task, np.array(out)

    task_a, a = run(3)
    task_b, b = run(3)
    task_c, _ = run(4)
    assert task_a == task_b and np.array_equal(a, b)
    assert task_c != task_a


def test_reward_terms_in_info_add_up():
    env = gym.make("SnakeHierarchical-v0")
    env.reset(seed=0)
    _, reward, *_, info = env.step(np.array([0.1], dtype=np.float32))
    assert {"r_p", "r_e", "p_h"} <= set(info)
    assert reward == pytest.approx(info["r_p"] + info["r_e"] - info["p_h"] + info["r_target"])


def _config_with_start(start: str):
    import dataclasses

    from firmware_py.config import load_config
    from sim_harness.envs.snake_env import DEFAULT_CONFIG

    cfg = load_config(DEFAULT_CONFIG)
    return cfg.replace(sim=dataclasses.replace(cfg.sim, start=start))


def test_tasks_come_from_the_papers_ranges():
    env = gym.make("SnakeHierarchical-v0", config=_config_with_start("paper"))
    kinds = set()
    for seed in range(40):
        env.reset(seed=seed)
        task = env.unwrapped.task
        kinds.add(task.path_spec.split(":")[0])
        assert 4.0 <= task.target_distance_m <= 5.0
        value = float(task.path_spec.split("=")[1].split(",")[0])
        if not task.path_spec.startswith("circle"):
            assert task.start == (0.0, 0.0, 0.0)  # the paper's start
        else:  # near the path: the centre has no closest point (sim_harness/envs/tasks.py)
            rho = np.hypot(*task.start[:2])
            assert rho >= 0.5 and abs(value - rho) <= 1.5 and abs(task.start[2]) <= 0.5
        if task.path_spec.startswith("line"):
            assert -1.5 <= value <= 1.5
        if task.path_spec.startswith("circle"):
            assert 1.5 <= value <= 3.0
    assert kinds == {"line", "sine", "circle"}


def test_training_starts_lie_around_the_path_at_any_heading():
    """The shipped training distribution (sim.start: around_path): up to 2 m off, heading anywhere."""
    from firmware_py.paths import parse_path

    env = gym.make("SnakeHierarchical-v0")
    offsets, errors = [], []
    for seed in range(60):
        env.reset(seed=seed)
        task = env.unwrapped.task
        proj = parse_path(task.path_spec).project(task.start[:2])
        offsets.append(proj.d_p_m)
        errors.append(wrap_angle(task.start[2] - proj.tangent_yaw_rad))
    assert max(np.abs(offsets)) <= 2.0 + 1e-6 and max(offsets) > 1.0 and min(offsets) < -1.0
    assert max(errors) > 2.5 and min(errors) < -2.5  # heading backwards both ways
    assert np.mean(np.abs(errors) > np.pi / 2) > 0.3  # a good share facing away from the direction of travel


def test_open_loop_gait_drives_forward_to_the_target_on_a_straight_line():
    env = gym.make("SnakeHierarchical-v0")
    traj = rollout(env, PlainGait(0.0), options={"path": "line:y=0", "start": (0.0, 0.0, 0.0), "target_distance_m": 4.0})
    assert traj.success, "the straight gait should reach a target 4 m ahead"
    assert traj.t_s[-1] < 25.0  # ≥ 0.16 m/s
    assert max(abs(y) for _, y in traj.xy) < 0.2


@pytest.mark.parametrize("offset, sign", [(0.2, +1), (-0.2, -1)])
def test_constant_offset_turns_left_when_positive(offset, sign):
    env = gym.make("SnakeHierarchical-v0")
    env.reset(seed=0, options={"path": "line:y=0", "start": (0.0, 0.0, 0.0)})
    for _ in range(30):  # 3 s
        *_, info = env.step(np.array([offset], dtype=np.float32))
    assert sign * info["head_yaw_rad"] > 0.3
    assert sign * info["head_y_m"] > 0.05


def test_los_converges_to_and_follows_a_line_one_metre_to_the_side():
    from firmware_py.config import load_config
    from sim_harness.envs.snake_env import DEFAULT_CONFIG

    los = load_config(DEFAULT_CONFIG).controller.los
    env = gym.make("SnakeHierarchical-v0")
    traj = rollout(env, LineOfSight(LosParams(los.lookahead_m, los.kp, los.kd_s, 0.4)),
                   options={"path": "line:y=1.0", "start": (0.0, 0.0, 0.0), "target_distance_m": 8.0})
    d = np.abs(np.array(traj.d_p_m))
    t = np.array(traj.t_s)
    inside = np.flatnonzero(d < 0.10)
    assert inside.size, "never came within 0.10 m of the line"
    t_conv = t[inside[0]]
    assert t_conv < 15.0
    assert np.mean(d[t >= t_conv]) < 0.10
    assert traj.success


def test_episode_terminates_when_the_head_strays_off_track():
    env = gym.make("SnakeHierarchical-v0")
    env.reset(seed=0, options={"path": "line:y=2.8", "start": (0.0, 0.0, 0.0)})
    for step in range(400):
        *_, term, trunc, info = env.step(np.array([-0.4], dtype=np.float32))  # tight right-hand circles
        if term or trunc:
            ended_at = step
            break
    assert term and not trunc and not info["is_success"]
    assert abs(info["d_p_m"]) > env.unwrapped.cfg.sim.off_track_m
    assert ended_at < env.unwrapped.max_steps - 1

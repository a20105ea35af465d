"""What training, export and evaluation share: the three methods, the config, and how an environment is built.

Imports go one way: policies → sim_harness → firmware_py. Nothing here re-implements the gait, the path
geometry, the observation or the reward; the environments (sim_harness.envs) use the firmware_py ones.
"""
from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import yaml

from firmware_py.config import Config, ConfigError, config_to_dict, load_config, load_config_dict
from sim_harness.envs.snake_env import DEFAULT_CONFIG, SnakeEnv
from sim_harness.envs.tasks import Task, sample_task
from sim_harness.envs.vector_env import BatchedSnakeEnv

POLICIES_DIR = os.path.dirname(os.path.abspath(__file__))
REPO_DIR = os.path.dirname(POLICIES_DIR)
REPORTS_DIR = os.path.join(POLICIES_DIR, "reports")
RUNS_DIR = os.path.join(POLICIES_DIR, "runs")


@dataclass(frozen=True)
class Method:
    name: str
    mode: str  # SnakeEnv mode: hierarchical | end_to_end
    head_penalty: bool  # p_h in the reward (False = the paper's ablation)
    action_kind: str  # model card action.kind
    layout: str | None = None  # the observation layout the method needs (None: the config's)
    residual: bool = False  # PPO's action is the residual on LOS: φ_o = sat(φ_LOS + ρ·a)


METHODS = {
    "hierarchical": Method("hierarchical", "hierarchical", True, "gait_offset"),
    "end_to_end": Method("end_to_end", "end_to_end", True, "joint_angles"),
    "hierarchical_no_head_penalty": Method("hierarchical_no_head_penalty", "hierarchical", False, "gait_offset"),
    "residual_los": Method("residual_los", "hierarchical", True, "gait_offset", layout="residual_los", residual=True),
}
DEFAULT_RESIDUAL_AUTHORITY_RAD = 0.2  # ρ: half the gait's offset limit (docs/training.md, the residual)


def method_config(method: str, cfg: Config) -> Config:
    """The config with the observation layout the method needs (residual_los: the one with φ_LOS)."""
    lay = METHODS[method].layout
    if lay is None or cfg.observation.layout == lay:
        return cfg
    return cfg.replace(observation=dataclasses.replace(cfg.observation, layout=lay))


def load_harness_config(path: str | None = None) -> Config:
    return load_config(path or DEFAULT_CONFIG)


class OverrideError(ValueError):
    """A `--set SECTION.KEY=VALUE` that names no config key or whose value the config refuses."""


def with_overrides(cfg: Config, items: list[str]) -> Config:
    """The config with `SECTION.KEY=VALUE` items replaced (e.g. reward.c_target=20,
    observation.layout=heading_preview, sim.start=around_path), validated as a config file would be."""
    if not items:
        return cfg
    data = config_to_dict(cfg)
    for item in items:
        key, sep, text = item.partition("=")
        *sections, name = key.split(".")
        node = data
        for section in sections:
            node = node.get(section) if isinstance(node, dict) else None
        if not sep or not sections or not isinstance(node, dict) or name not in node:
            raise OverrideError(f"--set {item!r}: expected SECTION.KEY=VALUE naming a key of the config, "
                                f"e.g. reward.c_target=20 or sim.randomization.enabled=true")
        try:
            node[name] = yaml.safe_load(text)
        except yaml.YAMLError:
            raise OverrideError(f"--set {item!r}: the value is not valid YAML") from None
    try:
        return load_config_dict(data, f"{cfg.source} with {' '.join(items)}")
    except ConfigError as exc:
        raise OverrideError(str(exc)) from None


def mean_present(values) -> float | None:
    """The mean of the values that are not None (a run without the figure has None); None if there are none."""
    present = [v for v in values if v is not None]
    return float(np.mean(present)) if present else None


def median_present(values) -> float | None:
    """The median of the values that are not None; None if there are none."""
    present = [v for v in values if v is not None]
    return float(np.median(present)) if present else None


# ------------------------------------------------------------------------------------------------ environments
def training_task(rng: np.random.Generator, cfg: Config) -> Task:
    """A training task: sim_harness.envs.tasks.sample_task with the config's start distribution."""
    return sample_task(rng, cfg.sim)


class TrainingTasks(gym.Wrapper):
    """One SnakeEnv as the learner sees it (the subproc/dummy vector envs; the batched env does the same in
    policies.vec_env): tasks from its own seeded generator, and reaching the target reported as a truncation
    rather than a terminal state.

    Why the latter: under the paper's reward r_p is positive at every step on the path, so if reaching the
    target were terminal the value of the state just before it would lose the whole future stream of r_p, and
    PPO learns to avoid the target (measured: at 300 k steps 68 % of the training episodes dodged it until the
    40 s time limit). The episode still ends at the target, exactly as in the environment; only the learner
    bootstraps V(s′) there, as it does at the time limit, as if the path went on. Straying off the path
    (|d_p| > off_track_m) stays terminal.
    """

    def __init__(self, env: SnakeEnv, seed: int, goal_is_terminal: bool = False):
        super().__init__(env)
        self.rng = np.random.default_rng(seed)
        self.goal_is_terminal = goal_is_terminal

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        if terminated and info.get("is_success") and not self.goal_is_terminal:
            terminated, truncated = False, True
        return obs, reward, terminated, truncated, info

    def reset(self, *, seed=None, options=None):
        if seed is not None:
            self.rng = np.random.default_rng(seed)
        if not options or "path" not in options:
            task = training_task(self.rng, self.env.unwrapped.cfg)
            options = {**(options or {}), "path": task.path_spec, "start": task.start,
                       "target_distance_m": task.target_distance_m}
        return self.env.reset(seed=seed, options=options)


def make_env(method: str, cfg: Config | None = None, seed: int = 0, scaled: bool = True) -> gym.Env:
    """One training environment: SnakeEnv → TrainingTasks → RescaleAction to [−1, 1] (PPO's scale).

    The ONNX graph undoes the rescaling, so the shipped policy outputs radians like the environment expects.
    """
    m = METHODS[method]
    env = SnakeEnv(m.mode, config=method_config(method, cfg or load_harness_config()), head_penalty=m.head_penalty)
    env = TrainingTasks(env, seed)
    if scaled:
        n = env.action_space.shape[0]
        env = gym.wrappers.RescaleAction(env, np.full(n, -1.0, np.float32), np.full(n, 1.0, np.float32))
    return env


def make_batched_env(method: str, cfg: Config | None = None, n_envs: int = 16, nthread: int | None = None,
                     residual_authority_rad: float = DEFAULT_RESIDUAL_AUTHORITY_RAD):
    """The training default: N snakes on mujoco.rollout (BatchedSnakeEnv) as an SB3 VecEnv in [−1, 1];
    every episode's perturbations drawn from sim.randomization when it is enabled. For residual_los PPO's
    action is the residual on LOS with authority `residual_authority_rad`."""
    m = METHODS[method]
    cfg = method_config(method, cfg or load_harness_config())
    env = BatchedSnakeEnv(n_envs, m.mode, cfg, head_penalty=m.head_penalty, nthread=nthread,
                          randomize=cfg.sim.randomization.enabled)
    from policies.vec_env import SB3BatchedEnv  # noqa: PLC0415 - stable_baselines3 (torch): only to train

    return SB3BatchedEnv(env, residual_authority_rad=residual_authority_rad if m.residual else None)


def action_limits(method: str, cfg: Config) -> tuple[float, int]:
    """(limit in radians, action size) of the environment's action space."""
    g = cfg.gait
    if METHODS[method].mode == "hierarchical":
        return g.offset_limit_rad, 1
    return g.joint_limit_rad, g.n_joints

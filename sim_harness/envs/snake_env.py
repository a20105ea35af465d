"""SnakeHierarchical-v0 and SnakeEndToEnd-v0: the paper's training environments on the MuJoCo snake, one snake.

One policy step lasts `rates.policy_period_s` (0.1 s): the action is held while the joint commands go out at
the servo stream rate (`rates.tick_hz`, zero-order hold), exactly as the daemon sends them. Observation
(the config's `observation.layout`), reward, gait and path geometry are the firmware_py ones. The head pose
is the simulator's ground truth.

- hierarchical: action = φ_o in radians, Box(−offset_limit, +offset_limit, (1,)); the gait makes the joints.
- end-to-end:   action = the eight joint angles in radians, Box(−joint_limit, +joint_limit, (8,)).

An episode starts at rest on a path drawn from the paper's ranges (sim_harness/envs/tasks.py; or
options["path"], options["start"], options["target_distance_m"]). A drawn start is one where a board is
keepable (firmware_py/localization/board_view.py; `sim.boards_in_view`). It terminates when the target is
reached (the goal rule, firmware_py/paths.py), when the head strays more than `sim.off_track_m` from the path,
or when no board has been keepable for `localization.fix_stop_after_s` (the daemon stops there; info
`boards_lost`), and is truncated after `sim.episode_max_s`. This is `SnakeBatch` of one (sim_harness/envs/batch.py): the batched training env steps
the same code for N snakes.
"""
from __future__ import annotations

import dataclasses
import os
from typing import ClassVar

import gymnasium as gym
import mujoco
import numpy as np

from firmware_py.config import Config, load_config
from sim_harness.envs.batch import SnakeBatch
from sim_harness.envs.tasks import PATH_KINDS, Task, sample_task

DEFAULT_CONFIG = os.path.join(os.path.dirname(__file__), "..", "configs", "harness.yaml")


def env_config(config: str | Config | None) -> Config:
    return config if isinstance(config, Config) else load_config(config or DEFAULT_CONFIG)


def reward_params_for(cfg: Config, head_penalty: bool):
    params = cfg.reward
    return params if head_penalty else dataclasses.replace(params, c_h=0.0)  # the paper's ablation


def spaces_for(mode: str, cfg: Config, obs_size: int) -> tuple[gym.spaces.Box, gym.spaces.Box]:
    g = cfg.gait
    limit = g.offset_limit_rad if mode == "hierarchical" else g.joint_limit_rad
    n = 1 if mode == "hierarchical" else g.n_joints
    return (gym.spaces.Box(-limit, limit, (n,), dtype=np.float32),
            gym.spaces.Box(-np.inf, np.inf, (obs_size,), dtype=np.float32))


def task_from_options(task: Task, options: dict) -> Task:
    return Task(options.get("path", task.path_spec), tuple(options.get("start", task.start)),
                float(options.get("target_distance_m", task.target_distance_m)))


class SnakeEnv(gym.Env):
    metadata: ClassVar[dict] = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, mode: str = "hierarchical", config: str | Config | None = None,
                 head_penalty: bool = True, path_kinds=PATH_KINDS, render_mode: str | None = None,
                 perturb: dict | None = None):
        """perturb: fixed sim_harness.perturb knobs for every episode (robustness evaluation), e.g.
        {"mass": 1.3, "camera_latency_s": 0.1}; the observation then comes from the modelled estimate
        when a camera knob is set."""
        cfg = env_config(config)
        self.perturb = dict(perturb or {})
        self.batch = SnakeBatch(1, mode, cfg, reward_params_for(cfg, head_penalty), perturbable=bool(perturb))
        self.cfg, self.mode, self.path_kinds, self.render_mode = cfg, mode, tuple(path_kinds), render_mode
        self.gait, self.reward_params = self.batch.gait, self.batch.reward_params
        self.model, self.idx, self.max_steps = self.batch.model, self.batch.idx, self.batch.max_steps
        self.data = mujoco.MjData(self.model)  # the current state, loaded on demand (render)
        self.action_space, self.observation_space = spaces_for(mode, cfg, self.batch.layout.size)
        self._renderer = None

    # ---------------------------------------------------------------------- what the rollout helpers read
    @property
    def task(self) -> Task | None:
        return self.batch.tasks[0]

    @property
    def state(self):
        return self.batch.track.of(0)

    @property
    def t_s(self) -> float:
        return float(self.batch.t_s[0])

    @property
    def steps(self) -> int:
        return int(self.batch.steps[0])

    @property
    def joint_cmd(self) -> np.ndarray:
        return self.batch.joint_cmd[0].copy()

    def observation_for(self, layout_name: str) -> np.ndarray:
        """The current observation in another layout (evaluation runs each controller in its own)."""
        return self.batch.observe(layout_name)[0]

    # -------------------------------------------------------------------------------------------------- api
    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        if seed is not None and self.batch.perturbable:  # the camera's phase and noise follow the seed too
            self.batch.sensing.rng = np.random.default_rng([seed, 0x5E75])
        options = options or {}
        drawn = sample_task(self.np_random, self.cfg.sim, self.path_kinds, options.get("path"),
                            self.batch.start_in_view if self.cfg.sim.boards_in_view else None)
        task = task_from_options(drawn, options)
        self.batch.reset(0, task, self.perturb or None)
        return self.batch.observe()[0], self._info()

    def step(self, action):
        r = self.batch.step(np.asarray(action, dtype=float).reshape(1, -1))
        info = {k: v[0].item() for k, v in r.info.items()}
        info["path"] = self.task.path_spec
        return r.obs[0], float(r.reward[0]), bool(r.terminated[0]), bool(r.truncated[0]), info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, 480, 640)
        self.batch.load_into(0, self.data)
        self._renderer.update_scene(self.data, camera=-1)
        return self._renderer.render()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self.batch.close()

    def _info(self) -> dict:
        info = {k: v[0].item() for k, v in self.batch.info().items()}
        info["path"] = self.task.path_spec
        return info

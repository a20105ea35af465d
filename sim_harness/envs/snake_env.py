"""SnakeHierarchical-v0 and SnakeEndToEnd-v0: the paper's training environments on the MuJoCo snake.

One policy step lasts `rates.policy_period_s` (0.1 s): the action is held while the joint commands go out at
the servo stream rate (`rates.tick_hz`, zero-order hold), exactly as the daemon sends them. Observation,
reward, gait and path geometry are the firmware_py ones. The head pose is the simulator's ground truth.

- hierarchical: action = φ_o in radians, Box(−offset_limit, +offset_limit, (1,)); the gait makes the joints.
- end-to-end:   action = the eight joint angles in radians, Box(−joint_limit, +joint_limit, (8,)).

An episode starts at rest at (0, 0) heading +x (or options["start"]) on a path drawn from the paper's ranges
(or options["path"]). It terminates when the target is reached (d_e ≤ goal tolerance) or the head strays
more than `sim.off_track_m` from the path, and is truncated after `sim.episode_max_s`.
"""
from __future__ import annotations

import os

import gymnasium as gym
import mujoco
import numpy as np

from firmware_py.config import Config, load_config
from firmware_py.controllers.base import ControlOutput
from firmware_py.gait import start_ramp
from firmware_py.observation import OBS_SIZE, build_observation
from firmware_py.paths import PathTracker, parse_path
from firmware_py.reward import reward_terms
from sim_harness import model as sim
from sim_harness.envs.tasks import PATH_KINDS, Task, sample_task

DEFAULT_CONFIG = os.path.join(os.path.dirname(__file__), "..", "configs", "harness.yaml")


class SnakeEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, mode: str = "hierarchical", config: str | Config | None = None,
                 head_penalty: bool = True, path_kinds=PATH_KINDS, render_mode: str | None = None):
        if mode not in ("hierarchical", "end_to_end"):
            raise ValueError(f"mode must be 'hierarchical' or 'end_to_end', got {mode!r}")
        cfg = config if isinstance(config, Config) else load_config(config or DEFAULT_CONFIG)
        if cfg.sim is None:
            raise ValueError(f"{cfg.source}: the environments need a `sim` section")
        self.cfg, self.mode, self.path_kinds, self.render_mode = cfg, mode, tuple(path_kinds), render_mode
        self.gait = cfg.gait_params
        self.reward_params = cfg.reward_params
        if not head_penalty:  # the paper's ablation: no visual-stabilisation term
            self.reward_params = type(self.reward_params)(**{**vars(self.reward_params), "c_h": 0.0})
        self.model = sim.build_model(timestep_s=cfg.rates.physics_step_s)
        self.data = mujoco.MjData(self.model)
        self.idx = sim.SnakeIndex.of(self.model)
        self.tick_s = 1.0 / cfg.rates.tick_hz
        self.substeps = sim.substeps(self.model, self.tick_s)
        self.ticks_per_step = cfg.ticks_per_policy_step
        self.max_steps = int(round(cfg.sim.episode_max_s / cfg.rates.policy_period_s))
        limit = self.gait.offset_limit_rad if mode == "hierarchical" else self.gait.joint_limit_rad
        n = 1 if mode == "hierarchical" else self.gait.n_joints
        self.action_space = gym.spaces.Box(-limit, limit, (n,), dtype=np.float32)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (OBS_SIZE,), dtype=np.float32)
        self._renderer = None
        self.task: Task | None = None

    # -------------------------------------------------------------------------------------------------- api
    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        options = options or {}
        task = sample_task(self.np_random, self.cfg.sim, self.path_kinds)
        self.task = Task(options.get("path", task.path_spec), tuple(options.get("start", task.start)),
                         float(options.get("target_distance_m", task.target_distance_m)))
        x, y, yaw = self.task.start
        sim.reset(self.model, self.data, self.idx, x, y, yaw)
        self.tracker = PathTracker(parse_path(self.task.path_spec), self.task.target_distance_m)
        self.state = self.tracker.reset(self._head_xy())
        self.t_s, self.steps = 0.0, 0
        self.joint_cmd = np.zeros(self.gait.n_joints)
        self.obs = self._observe()
        return self.obs.copy(), self._info(None)

    def step(self, action):
        action = np.asarray(action, dtype=float).reshape(-1)
        if self.mode == "hierarchical":
            out = ControlOutput(gait_offset_rad=float(action[0]))
        else:
            out = ControlOutput(joint_angles_rad=action)
        head_cmd_before, d_e_before = self.joint_cmd[0], self.state.d_e_m
        # the step's ticks in one gait call (one row per tick), then physics tick by tick
        ticks_t = self.t_s + self.tick_s * np.arange(self.ticks_per_step)
        commands = out.joint_command(self.gait, ticks_t, start_ramp(self.gait, ticks_t))
        ctrl, act = self.data.ctrl, self.idx.joint_act
        for q in commands:
            ctrl[act] = q
            mujoco.mj_step(self.model, self.data, nstep=self.substeps)
        self.joint_cmd = commands[-1].copy()
        self.t_s = float(ticks_t[-1] + self.tick_s)
        self.steps += 1
        self.state = self.tracker.update(self._head_xy())
        terms = reward_terms(self.reward_params, self.state.d_p_m, d_e_before, self.state.d_e_m,
                             head_cmd_before, self.joint_cmd[0])
        reached = self.tracker.reached(self._head_xy(), self.state, self.cfg.task.goal_tolerance_m)
        lost = abs(self.state.d_p_m) > self.cfg.sim.off_track_m
        truncated = self.steps >= self.max_steps and not (reached or lost)
        self.obs = self._observe()
        info = self._info(terms)
        info["is_success"] = bool(reached)
        return self.obs.copy(), float(terms.total), bool(reached or lost), bool(truncated), info

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            self._renderer = mujoco.Renderer(self.model, 480, 640)
        self._renderer.update_scene(self.data, camera=-1)
        return self._renderer.render()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # ------------------------------------------------------------------------------------------------ parts
    def _head_xy(self) -> np.ndarray:
        return self.data.site_xpos[self.idx.head_site][:2].copy()

    def _observe(self) -> np.ndarray:
        return build_observation(self.state.d_p_m, self.state.d_e_m, self.joint_cmd, self.cfg.observation.d_e_clip_m)

    def _info(self, terms) -> dict:
        x, y, yaw = sim.head_pose(self.data, self.idx)
        info = {"d_p_m": self.state.d_p_m, "d_e_m": self.state.d_e_m, "progress_m": self.state.progress_m,
                "head_x_m": float(x), "head_y_m": float(y), "head_yaw_rad": float(yaw), "t_s": self.t_s,
                "path": self.task.path_spec}
        if terms is not None:
            info.update(terms.as_info())
        return info

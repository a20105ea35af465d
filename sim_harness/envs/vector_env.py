"""BatchedSnakeEnv: N snakes as one Gymnasium vector env (the training default; sim_harness/envs/batch.py).

Same-step autoreset (Gymnasium 1.x `AutoresetMode.SAME_STEP`): a snake whose episode ended is reset in the
same `step`; the returned observation is its new episode's first, and the last one of the old episode is in
`infos["final_obs"]` (its info in `infos["final_info"]`), as SB3's VecEnv expects too.
Each snake draws its tasks from its own generator (seeded from the env's seed and its index), so a run is
reproducible whatever the number of threads.

    env = BatchedSnakeEnv(16, "hierarchical")
    obs, info = env.reset(seed=1)
    obs, reward, terminated, truncated, info = env.step(actions)   # actions [16, 1], radians
"""
from __future__ import annotations

import os
from typing import ClassVar

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv

from firmware_py.config import Config
from sim_harness import perturb
from sim_harness.envs.batch import SnakeBatch
from sim_harness.envs.snake_env import env_config, reward_params_for, spaces_for
from sim_harness.envs.tasks import PATH_KINDS, Task, sample_task

DEFAULT_N = 16



def default_threads() -> int:
    return max(1, min(os.cpu_count() or 1, 8))


class BatchedSnakeEnv(VectorEnv):
    metadata: ClassVar[dict] = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, num_envs: int = DEFAULT_N, mode: str = "hierarchical", config: str | Config | None = None,
                 head_penalty: bool = True, path_kinds=PATH_KINDS, nthread: int | None = None,
                 randomize: bool = False, seed: int = 0):
        """randomize: every episode of every snake draws its perturbation knobs from the config's
        sim.randomization ranges (domain randomisation; sim_harness.perturb)."""
        cfg = env_config(config)
        self.cfg, self.mode, self.path_kinds, self.randomize = cfg, mode, tuple(path_kinds), randomize
        self.num_envs = int(num_envs)
        self.batch = SnakeBatch(self.num_envs, mode, cfg, reward_params_for(cfg, head_penalty),
                                nthread=default_threads() if nthread is None else nthread,
                                perturbable=randomize, seed=seed)
        self.single_action_space, self.single_observation_space = spaces_for(mode, cfg, self.batch.layout.size)
        self.action_space = gym.vector.utils.batch_space(self.single_action_space, self.num_envs)
        self.observation_space = gym.vector.utils.batch_space(self.single_observation_space, self.num_envs)
        self.rngs = [np.random.default_rng([0, i]) for i in range(self.num_envs)]
        self._options: dict = {}

    def _start(self, i: int) -> None:
        rng = self.rngs[i]
        opts = self._options
        drawn = sample_task(rng, self.cfg.sim, self.path_kinds, opts.get("path"),
                            self.batch.start_in_view if self.cfg.sim.boards_in_view else None)
        knobs = perturb.sample_knobs(rng, self.cfg.sim.randomization) if self.randomize else None
        self.batch.reset(i, Task(opts.get("path", drawn.path_spec), tuple(opts.get("start", drawn.start)),
                                 float(opts.get("target_distance_m", drawn.target_distance_m))), knobs)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self.rngs = [np.random.default_rng([seed, i]) for i in range(self.num_envs)]
        self._options = dict(options or {})  # a fixed path/start applies to every snake (tests, evaluation)
        for i in range(self.num_envs):
            self._start(i)
        return self.batch.observe(), self.batch.info()

    def step(self, actions):
        r = self.batch.step(actions)
        done = np.flatnonzero(r.terminated | r.truncated)
        infos = r.info
        obs = r.obs
        if done.size:
            infos = dict(infos)
            infos["final_obs"] = np.array([r.obs[i] if i in done else None for i in range(self.num_envs)],
                                          dtype=object)
            infos["final_info"] = {k: v.copy() for k, v in r.info.items()}
            infos["_final_obs"] = infos["_final_info"] = np.isin(np.arange(self.num_envs), done)
            for i in done:
                self._start(int(i))
            obs = self.batch.observe()
        return obs, r.reward, r.terminated, r.truncated, infos

    def close_extras(self, **kwargs):
        self.batch.close()

"""The batched snake env (sim_harness.envs.vector_env) as a stable-baselines3 VecEnv.

What it adds to the Gymnasium vector env: SB3's list of per-env info dicts (with `terminal_observation` and
`TimeLimit.truncated`, and each step's reward terms), actions in PPO's [−1, 1] scale (the ONNX export undoes it, as RescaleAction did),
the residual on LOS for method residual_los (`residual_authority_rad`), and the choice to treat reaching the target as a time-limit truncation for the learner (`goal_bootstrap`):
with the paper's reward r_p pays every step on the path, so a terminal target would take the rest of that
stream away from the state before it, and PPO learned to avoid the target (docs/training.md).
"""
from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from firmware_py.controllers.residual import residual_offset
from firmware_py.reward import RewardTerms
from sim_harness.envs.vector_env import BatchedSnakeEnv

# the reward's terms (firmware_py.reward.RewardTerms' fields, the envs' info keys), passed on in every info
REWARD_TERMS = tuple(f.name for f in dataclasses.fields(RewardTerms))


class SB3BatchedEnv(VecEnv):
    def __init__(self, env: BatchedSnakeEnv, goal_bootstrap: bool = True, residual_authority_rad: float | None = None):
        """residual_authority_rad: PPO's action a is the residual on LOS, φ_o = sat(φ_LOS + ρ·a) with
        φ_LOS each snake's observation feature (firmware_py.controllers.residual; method residual_los)."""
        low, high = env.single_action_space.low, env.single_action_space.high
        self.env, self.goal_bootstrap = env, goal_bootstrap
        self.residual_authority_rad = residual_authority_rad
        self._scale, self._centre = (high - low) / 2.0, (high + low) / 2.0
        unit = gym.spaces.Box(-1.0, 1.0, low.shape, dtype=np.float32)
        super().__init__(env.num_envs, env.single_observation_space, unit)
        self._actions = None
        self._seed = None

    def reset(self):
        obs, _ = self.env.reset(seed=self._seed)
        self._seed = None
        return obs

    def seed(self, seed=None):
        self._seed = seed
        return [seed] * self.num_envs

    def step_async(self, actions):
        a = np.clip(np.asarray(actions, dtype=float), -1.0, 1.0)
        if self.residual_authority_rad is not None:  # the φ_LOS of the observation PPO just acted on
            phi = residual_offset(self.env.batch.los_offset, a[:, 0], self.residual_authority_rad, float(self._scale[0]))
            self._actions = phi[:, None]
            return
        self._actions = self._centre + self._scale * a

    def step_wait(self):
        obs, reward, terminated, truncated, info = self.env.step(self._actions)
        success = info["is_success"]
        if self.goal_bootstrap:
            truncated = truncated | (terminated & success)
            terminated = terminated & ~success
        done = terminated | truncated
        terms = np.column_stack([info[k] for k in REWARD_TERMS]).tolist()  # for the TensorBoard log
        infos = [{"is_success": bool(success[i]), **dict(zip(REWARD_TERMS, terms[i]))} for i in range(self.num_envs)]
        for i in np.flatnonzero(done):
            infos[i]["terminal_observation"] = info["final_obs"][i]
            infos[i]["TimeLimit.truncated"] = bool(truncated[i])
        return obs, reward.astype(np.float32), done, infos

    def close(self):
        self.env.close()

    def get_attr(self, attr_name, indices=None):
        return [getattr(self.env, attr_name)] * len(self._get_indices(indices))

    def set_attr(self, attr_name, value, indices=None):
        setattr(self.env, attr_name, value)

    def env_method(self, method_name, *method_args, indices=None, **method_kwargs):
        result = getattr(self.env, method_name)(*method_args, **method_kwargs)
        return [result] * len(self._get_indices(indices))

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False] * len(self._get_indices(indices))

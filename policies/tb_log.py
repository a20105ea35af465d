"""TensorBoard for training: every policies.train run writes event files into RUN_DIR/tb/.

    make tensorboard                      # TensorBoard on policies/runs (every run and sweep trial below it)
    make tensorboard RUNS=policies/runs/sweep/shipped/runs

What is in them, by tag:
- SB3's own PPO diagnostics, through SB3's logger (configured here to write TensorBoard, nothing to stdout):
  train/approx_kl, train/clip_fraction, train/explained_variance, train/entropy_loss (−entropy),
  train/policy_gradient_loss, train/value_loss, train/loss, train/std, train/learning_rate,
  train/clip_range, rollout/ep_rew_mean, rollout/ep_len_mean, time/fps — one point per PPO update.
- episode/<term>: per finished episode the sum of each reward term the environments return in info (r_p the
  path reward, r_e the progress reward, p_h the head penalty, r_target the target bonus; firmware_py/reward.py),
  averaged over the episodes that finished in the update; episode/return, episode/length_steps and
  episode/success_rate (reached the target) beside them.
- eval/<figure>: the figures of an evaluation of the run, when one is made (log_figures: a sweep logs each
  trial's final return and steps to 90 % of it).

The x axis is environment steps (num_timesteps) throughout.
"""
from __future__ import annotations

import glob
import os

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import configure

from policies.vec_env import REWARD_TERMS  # the environments' info keys (sim_harness/envs/batch.py)

TB_DIR = "tb"


def tb_dir(run_dir: str) -> str:
    return os.path.join(run_dir, TB_DIR)


class EpisodeTerms(BaseCallback):
    """Sums each reward term over every episode of every environment; logs their means per PPO update."""

    def __init__(self) -> None:
        super().__init__()
        self.sums: np.ndarray | None = None
        self.steps: np.ndarray | None = None
        self.finished: list[np.ndarray] = []  # per episode: the term sums, then the return, length, success

    def _on_step(self) -> bool:
        infos, dones = self.locals["infos"], self.locals["dones"]
        if self.sums is None:
            self.sums, self.steps = np.zeros((len(infos), len(REWARD_TERMS))), np.zeros(len(infos))
        self.sums += [[float(info.get(k, 0.0)) for k in REWARD_TERMS] for info in infos]
        self.steps += 1
        for i in np.flatnonzero(dones):
            success = float(bool(infos[i].get("is_success", False)))
            ret = infos[i].get("episode", {}).get("r", np.nan)  # VecMonitor's: the raw return, before VecNormalize
            self.finished.append(np.r_[self.sums[i], ret, self.steps[i], success])
            self.sums[i], self.steps[i] = 0.0, 0.0
        return True

    def _on_rollout_end(self) -> None:
        """Recorded into SB3's logger, which writes them with this update's other figures."""
        if not self.finished:
            return
        mean = np.nanmean(self.finished, axis=0)
        for k, v in zip((*REWARD_TERMS, "return", "length_steps", "success_rate"), mean):
            self.logger.record(f"episode/{k}", float(v))
        self.logger.record("episode/count", len(self.finished))
        self.finished = []


def attach_tensorboard(model, run_dir: str, resumed: bool) -> EpisodeTerms:
    """SB3's logger writes TensorBoard into RUN_DIR/tb (a fresh run first clears an old run's event files; a
    resumed one appends); returns the callback that adds the reward terms."""
    if not resumed:
        for path in glob.glob(os.path.join(tb_dir(run_dir), "events.out.tfevents.*")):
            os.remove(path)
    model.set_logger(configure(tb_dir(run_dir), ["tensorboard"]))
    return EpisodeTerms()


def log_figures(run_dir: str, figures: dict, step: int, prefix: str = "eval") -> None:
    """Scalars of an evaluation (or any figures of the run) at `step`, beside the training curves; None and
    non-numbers are left out."""
    from torch.utils.tensorboard import SummaryWriter  # noqa: PLC0415 - heavy (torch): only when figures come

    with SummaryWriter(tb_dir(run_dir)) as writer:
        for key, value in figures.items():
            if isinstance(value, (int, float)) and not isinstance(value, bool) and np.isfinite(value):
                writer.add_scalar(f"{prefix}/{key}", float(value), global_step=int(step))

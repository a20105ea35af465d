"""Train a path-following policy with PPO (stable-baselines3), CleanRL-style: read it top to bottom.

    python -m policies.train --method hierarchical --timesteps 1000000 --seed 1
    python -m policies.train --method hierarchical --timesteps 1000000 --seed 1 --resume   # after an interruption

Methods: hierarchical (PPO picks the gait offset φ_o), end_to_end (PPO picks the eight joint angles),
hierarchical_no_head_penalty (the paper's ablation: c_h = 0) and residual_los (PPO picks a correction a to the
LOS law's offset, φ_o = sat(φ_LOS + ρ·a), starting from a = 0: LOS's behaviour). One run directory (default policies/runs/<method>,
git-ignored) holds everything of a run:

    run.json             arguments, hyperparameters, seeds, commit
    episodes.csv         one row per finished training episode: timesteps, return, length, success, wall time
    checkpoints/         step_<N>.zip (PPO) + step_<N>_vecnormalize.pkl, every --checkpoint-every steps
    model.zip, vecnormalize.pkl, policy.onnx (+ policy.json, its model card)   at the end
    tb/                  TensorBoard event files: PPO diagnostics, reward terms per episode (policies/tb_log.py)
    summary.json         timesteps, wall time, training steps per second
"""
from __future__ import annotations

import argparse
import csv
import dataclasses
import glob
import os
import re
import sys
import time

import numpy as np

from firmware_py import strict_json
from firmware_py.config import ConfigError
from firmware_py.git_commit import git_commit
from policies.cli_checks import (
    InputError,
    OneLineParser,
    exits_on_input_error,
    finite_float,
    float_in,
    non_negative_float,
    output_dir,
    positive_float,
    positive_int,
    read_json,
    seed_int,
)
from policies.common import (
    DEFAULT_RESIDUAL_AUTHORITY_RAD,
    METHODS,
    RUNS_DIR,
    OverrideError,
    load_harness_config,
    make_batched_env,
    make_env,
    method_config,
    with_overrides,
)
from sim_harness.envs.snake_env import DEFAULT_CONFIG

# PPO hyperparameters (the paper gives only the network: three tanh hidden layers [64, 32, 32]).
HYPERPARAMETERS = {
    "n_steps": 128,  # per environment: 16 batched snakes → 2048 transitions (~10 episodes) per update
    "batch_size": 512,  # 40 minibatches per update: the update is a third of a 1 M run at 256 (docs/training.md)
    "n_epochs": 10,
    "learning_rate": 3e-4,
    "gamma": 0.99,  # horizon ~100 steps = 10 s of robot time
    "gae_lambda": 0.95,
    "clip_range": 0.2,
    "ent_coef": 0.0,
    "vf_coef": 0.5,
    "max_grad_norm": 0.5,
}
HYPERPARAMETER_TYPES = {  # the range of each (--gamma 1.5 or --learning-rate nan would train on nonsense)
    "n_steps": positive_int, "batch_size": positive_int, "n_epochs": positive_int, "learning_rate": positive_float,
    "gamma": float_in(0.0, 1.0), "gae_lambda": float_in(0.0, 1.0), "clip_range": positive_float,
    "ent_coef": non_negative_float, "vf_coef": non_negative_float, "max_grad_norm": positive_float,
}
NET_ARCH = [64, 32, 32]
LOG_STD_INIT = -1.0  # initial std 0.37 of the [−1, 1] action: ±0.15 rad of φ_o, ±0.37 rad of a joint
CLIP_OBS = 10.0  # VecNormalize clips normalised observations to ±this; the ONNX graph does the same
CSV_FIELDS = ["timesteps", "episode", "return", "length", "success", "wall_s"]


def parse_args(argv=None):
    p = OneLineParser(prog="python -m policies.train", description=__doc__.split("\n")[0],
                      formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    p.add_argument("--method", choices=sorted(METHODS), default="hierarchical")
    p.add_argument("--timesteps", type=positive_int, default=1_000_000, help="total environment steps (0.1 s each)")
    p.add_argument("--seed", type=seed_int, default=1)
    p.add_argument("--out", default=None, help="run directory (default policies/runs/<method>)")
    p.add_argument("--resume", action="store_true", help="continue from the last checkpoint in --out")
    p.add_argument("--config", default=None, help="harness config (default sim_harness/configs/harness.yaml)")
    p.add_argument("--reward", action="append", default=[], metavar="KEY=VALUE",
                   help="override one reward constant of the config for this run, e.g. --reward c_e=2 "
                        "(for tuning; the model card records the values used)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE", dest="overrides",
                   help="override any config value for this run, e.g. --set observation.layout=heading_preview "
                        "--set sim.start=around_path (recorded in run.json and the model card)")
    p.add_argument("--n-envs", type=positive_int, default=16, help="parallel snakes (batched: one mujoco.rollout call "
                   "steps them all; docs/training.md)")
    p.add_argument("--vec", choices=["batched", "subproc", "dummy"], default="batched",
                   help="batched: N snakes in one process on MuJoCo's threaded rollout (default); subproc/dummy: "
                        "SB3's vector envs of single SnakeEnvs (the old way, for comparison)")
    p.add_argument("--threads", type=positive_int, default=None, help="rollout threads (default: the machine's cores)")
    p.add_argument("--checkpoint-every", type=positive_int, default=100_000, help="steps between checkpoints")
    p.add_argument("--no-export", action="store_true", help="skip the ONNX export at the end")
    for key, value in HYPERPARAMETERS.items():  # every hyperparameter can be overridden: --learning-rate 1e-4
        p.add_argument("--" + key.replace("_", "-"), type=HYPERPARAMETER_TYPES[key], default=value)
    p.add_argument("--log-std-init", type=finite_float, default=LOG_STD_INIT)
    p.add_argument("--unbounded-mean", action="store_true",
                   help="SB3's plain MlpPolicy (mean not squashed) instead of BoundedMeanPolicy")
    p.add_argument("--residual-authority-rad", type=positive_float, default=DEFAULT_RESIDUAL_AUTHORITY_RAD,
                   help="residual_los: ρ, the largest correction the policy may add to LOS's offset (rad)")
    args = p.parse_args(argv)
    if METHODS[args.method].residual and args.vec != "batched":
        p.error("argument --vec: residual_los trains on the batched env only (it composes φ_LOS + ρ·a there)")
    if args.batch_size < 2:  # SB3 normalises the advantages over each minibatch
        p.error(f"argument --batch-size: expected a whole number ≥ 2, got {args.batch_size}")
    if args.n_steps * args.n_envs < 2:
        p.error(f"arguments --n-steps × --n-envs: expected ≥ 2 transitions per update, got "
                f"{args.n_steps} × {args.n_envs}")
    return args


if __name__ == "__main__":  # --help and a bad flag are answered here, before torch and SB3 load (issue 25)
    parse_args()

import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor, VecNormalize
from tqdm import tqdm

from policies.export import export_run
from policies.tb_log import attach_tensorboard


class BoundedMeanPolicy(ActorCriticPolicy):
    """SB3's MlpPolicy with the Gaussian's mean passed through tanh, so that it stays inside [−1, 1].

    With an unbounded mean, a policy that wants the largest turn pushes its mean beyond the action limit;
    every sample is then clipped to the same action and the advantages carry no information about the mean.
    A bounded mean keeps some samples inside the range, so the gradient can pull it back. (It did not cure the
    circling far from the path that prompted it: docs/training.md.) The ONNX graph applies the same tanh.
    """

    def _build(self, lr_schedule) -> None:
        super()._build(lr_schedule)  # the optimizer holds the Linear's parameters; wrapping keeps them
        self.action_net = torch.nn.Sequential(self.action_net, torch.nn.Tanh())


# ------------------------------------------------------------------------------------------------- callbacks
class EpisodeLog(BaseCallback):
    """Appends every finished episode (VecMonitor's info["episode"]) to episodes.csv."""

    def __init__(self, path: str, t0_wall: float):
        super().__init__()
        self.path, self.t0_wall = path, t0_wall
        new = not os.path.exists(path)
        self.file = open(path, "a", newline="")  # noqa: SIM115 (open for the whole run, closed at the end)
        self.writer = csv.writer(self.file)
        if new:
            self.writer.writerow(CSV_FIELDS)
        self.n_episodes = count_rows(path)
        self.recent: list[float] = []

    def _on_step(self) -> bool:
        for info in self.locals["infos"]:
            ep = info.get("episode")
            if ep is None:
                continue
            self.n_episodes += 1
            self.recent = (self.recent + [ep["r"]])[-50:]
            self.writer.writerow([self.num_timesteps, self.n_episodes, f"{ep['r']:.4f}", ep["l"],
                                  int(bool(info.get("is_success", False))),
                                  f"{time.time() - self.t0_wall:.1f}"])
        return True

    def _on_rollout_end(self) -> None:
        self.file.flush()

    def _on_training_end(self) -> None:
        self.file.close()


class Checkpoint(BaseCallback):
    """Every `every` steps: the PPO model and the VecNormalize statistics, enough to --resume."""

    def __init__(self, directory: str, every: int):
        super().__init__()
        self.directory, self.every = directory, every
        self.next_at = None

    def _on_training_start(self) -> None:
        self.next_at = (self.num_timesteps // self.every + 1) * self.every

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:  # between updates: the model and its statistics agree
        if self.num_timesteps >= self.next_at:
            save_checkpoint(self.model, self.directory)
            self.next_at = (self.num_timesteps // self.every + 1) * self.every


class Progress(BaseCallback):
    """A tqdm bar on a terminal; in a log file (nohup) one plain line every 30 s. Both show steps/s and the
    mean return of the last 50 episodes."""

    def __init__(self, total: int, episodes: EpisodeLog):
        super().__init__()
        self.total, self.episodes = total, episodes

    def _on_training_start(self) -> None:
        self.tty = sys.stderr.isatty()
        self.start_steps, self.t0, self.last_print = self.num_timesteps, time.time(), 0.0
        if self.tty:
            self.bar = tqdm(total=self.total, initial=self.num_timesteps, unit="step", unit_scale=True,
                            dynamic_ncols=True)
        self.last = self.num_timesteps

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        ret = f"{np.mean(self.episodes.recent):.1f}" if self.episodes.recent else "-"
        if self.tty:
            self.bar.update(self.num_timesteps - self.last)
            self.bar.set_postfix(ret=ret, refresh=False)
        elif time.time() - self.last_print >= 30.0:
            self.last_print = time.time()
            elapsed = time.time() - self.t0
            rate = (self.num_timesteps - self.start_steps) / max(elapsed, 1e-9)
            eta = (self.total - self.num_timesteps) / max(rate, 1e-9)
            print(f"{self.num_timesteps:>9d}/{self.total} steps ({self.num_timesteps / self.total:5.1%}) "
                  f"{rate:6.0f} steps/s  elapsed {elapsed / 60:5.1f} min  eta {eta / 60:5.1f} min  "
                  f"mean return (last 50 episodes) {ret}", file=sys.stderr, flush=True)
        self.last = self.num_timesteps

    def _on_training_end(self) -> None:
        if self.tty:
            self.bar.close()


def with_reward_overrides(cfg, overrides: list[str]):
    """The config with `KEY=VALUE` reward constants replaced (--reward KEY=VALUE = --set reward.KEY=VALUE)."""
    keys = [f.name for f in dataclasses.fields(cfg.reward)]
    for item in overrides:
        key, sep, _ = item.partition("=")
        if not sep or key not in keys:
            raise OverrideError(f"--reward {item!r}: expected KEY=VALUE with KEY one of {', '.join(keys)}")
    try:
        return with_overrides(cfg, [f"reward.{item}" for item in overrides])
    except OverrideError as exc:
        raise OverrideError(f"--reward {' '.join(overrides)}: {exc}") from None


def count_rows(path: str) -> int:
    if not os.path.exists(path):
        return 0
    with open(path) as f:
        return max(0, sum(1 for _ in f) - 1)


def save_checkpoint(model: PPO, directory: str) -> str:
    os.makedirs(directory, exist_ok=True)
    stem = os.path.join(directory, f"step_{model.num_timesteps:09d}")
    model.save(stem + ".zip")
    model.get_env().save(stem + "_vecnormalize.pkl")
    return stem


def latest_checkpoint(directory: str) -> tuple[str, int] | None:
    found = []
    for path in glob.glob(os.path.join(directory, "step_*.zip")):
        m = re.fullmatch(r"step_(\d+)\.zip", os.path.basename(path))
        if m and os.path.exists(path[:-4] + "_vecnormalize.pkl"):
            found.append((int(m.group(1)), path[:-4]))
    return (max(found)[1], max(found)[0]) if found else None


def truncate_csv(path: str, timesteps: int) -> None:
    """On resume, drop the episodes logged after the checkpoint: they are trained again."""
    if not os.path.exists(path):
        return
    with open(path) as f:
        rows = list(csv.reader(f))
    keep = [rows[0]] + [r for r in rows[1:] if r and int(r[0]) <= timesteps]
    with open(path, "w", newline="") as f:
        csv.writer(f).writerows(keep)


# ---------------------------------------------------------------------------------------------------- main
def previous_overrides(path: str) -> tuple[list[str], list[str]]:
    """(reward, config) overrides recorded in a run's run.json; InputError naming the file if it is unusable."""
    what = "the run.json policies.train writes"
    before = read_json(path, what)
    if not isinstance(before, dict):
        raise InputError(f"{path}: expected a JSON object ({what}), got {type(before).__name__}")
    lists = []
    for key in ("reward_overrides", "config_overrides"):
        value = before.get(key, [])
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise InputError(f"{path}: {key}: expected a list of KEY=VALUE strings, got {value!r}"[:300])
        lists.append(value)
    return lists[0], lists[1]


def load_checkpoint(stem: str, venv):
    """(VecNormalize, PPO) of a checkpoint; InputError naming the file if it is corrupt or does not fit."""
    path = stem + "_vecnormalize.pkl"
    try:
        venv = VecNormalize.load(path, venv)
        path = stem + ".zip"
        model = PPO.load(path, env=venv, device="cpu")
    except Exception as exc:  # noqa: BLE001 (unpickling and unzipping raise anything; the file is what is wrong)
        raise InputError(f"{path}: cannot resume from this checkpoint ({type(exc).__name__}: "
                         f"{str(exc)[:160]})") from None
    return venv, model


def run_config(args, out: str):
    """The harness config with the run's reward and config overrides; a resumed run keeps the ones it recorded
    unless new ones are given."""
    previous = os.path.join(out, "run.json")
    if args.resume and not (args.reward or args.overrides) and os.path.exists(previous):  # the run's own
        args.reward, args.overrides = previous_overrides(previous)
    if args.resume and os.path.exists(previous):  # a resumed residual keeps its authority
        recorded = read_json(previous, "the run.json policies.train writes").get("residual_authority_rad")
        args.residual_authority_rad = recorded or args.residual_authority_rad
    try:
        cfg = with_overrides(with_reward_overrides(load_harness_config(args.config), args.reward), args.overrides)
    except (ConfigError, OverrideError) as exc:
        raise InputError(str(exc)) from None
    return method_config(args.method, cfg)


def make_run_dir(out: str) -> None:
    try:
        os.makedirs(out, exist_ok=True)
    except OSError as exc:
        raise InputError(f"--out {out}: cannot create the run directory ({exc.strerror})") from None


def resume_point(args, out: str, ckpt_dir: str) -> tuple[str, int] | None:
    """(checkpoint stem, its timesteps) to continue from under --resume; without it, the old run's logs and
    checkpoints are removed, as a fresh run must not append to them."""
    if args.resume:
        resume = latest_checkpoint(ckpt_dir)
        if resume is None:
            print(f"{ckpt_dir}: no checkpoint to resume from; starting from scratch", file=sys.stderr)
        return resume
    for name in ("episodes.csv", "summary.json"):
        if os.path.exists(os.path.join(out, name)):
            os.remove(os.path.join(out, name))
    for path in glob.glob(os.path.join(ckpt_dir, "step_*")):
        os.remove(path)
    return None


def make_vec_env(args, cfg, env_seed: int):
    """args.n_envs snakes, each with its own seed, behind a VecMonitor (which must see the raw rewards)."""
    if args.vec == "batched":
        venv = make_batched_env(args.method, cfg, args.n_envs, nthread=args.threads,
                                residual_authority_rad=args.residual_authority_rad)
    else:
        fns = [lambda rank=rank: make_env(args.method, cfg, seed=env_seed + rank) for rank in range(args.n_envs)]
        venv = SubprocVecEnv(fns) if args.vec == "subproc" and args.n_envs > 1 else DummyVecEnv(fns)
    venv.seed(env_seed)
    return VecMonitor(venv, info_keywords=("is_success",))


def new_model(args, venv, hyper: dict):
    """(VecNormalize, PPO) of a fresh run: the paper's network, the policy's mean bounded unless asked not."""
    venv = VecNormalize(venv, norm_obs=True, norm_reward=True, clip_obs=CLIP_OBS, gamma=args.gamma)
    policy_kwargs = {"net_arch": {"pi": NET_ARCH, "vf": NET_ARCH}, "activation_fn": torch.nn.Tanh,
                     "log_std_init": args.log_std_init}
    policy_class = "MlpPolicy" if args.unbounded_mean else BoundedMeanPolicy
    model = PPO(policy_class, venv, seed=args.seed, device="cpu", policy_kwargs=policy_kwargs, verbose=0,
                **hyper)
    if METHODS[args.method].residual:  # the residual starts at zero: training starts from LOS's behaviour
        last = model.policy.action_net[0] if isinstance(model.policy.action_net, torch.nn.Sequential) \
            else model.policy.action_net
        torch.nn.init.zeros_(last.weight)
        torch.nn.init.zeros_(last.bias)
    return venv, model


def describe_run(args, cfg, hyper: dict) -> dict:
    """run.json: everything needed to repeat the run (and what --resume reads the overrides back from)."""
    return {
        "method": args.method, "timesteps": args.timesteps, "seed": args.seed, "n_envs": args.n_envs,
        "vec": args.vec, "hyperparameters": hyper, "net_arch": NET_ARCH, "log_std_init": args.log_std_init,
        "bounded_mean": not args.unbounded_mean, "clip_obs": CLIP_OBS,
        "config": os.path.abspath(args.config or DEFAULT_CONFIG), "reward_overrides": args.reward,
        "config_overrides": args.overrides,
        "reward": dataclasses.asdict(cfg.reward), "commit": git_commit(),
        "task_sampler": "sim_harness.envs.tasks.sample_task", "start": cfg.sim.start,
        "observation_layout": cfg.observation.layout, "threads": args.threads,
        "residual_authority_rad": args.residual_authority_rad if METHODS[args.method].residual else None,
    }


def prior_wall_time(episodes_csv: str) -> float:
    """Wall seconds the earlier sessions of a resumed run took: the last logged episode's wall_s."""
    if not os.path.exists(episodes_csv):
        return 0.0
    with open(episodes_csv) as f:
        rows = list(csv.reader(f))[1:]
    return float(rows[-1][5]) if rows else 0.0


def save_final(model: PPO, venv, out: str, ckpt_dir: str) -> None:
    """model.zip and vecnormalize.pkl (what export and evaluate read), and a last checkpoint."""
    model.save(os.path.join(out, "model.zip"))
    venv.save(os.path.join(out, "vecnormalize.pkl"))
    save_checkpoint(model, ckpt_dir)
    venv.close()


def write_json(path: str, obj: dict) -> None:
    with open(path, "w") as f:
        strict_json.dump(obj, f, indent=2)


def summarise(args, model: PPO, done_steps: int, wall: float, prior_wall: float, episodes: EpisodeLog,
              commit: str) -> dict:
    """summary.json: the run's timesteps, and this session's speed (a resumed run's earlier ones excluded)."""
    trained = model.num_timesteps - done_steps
    return {
        "method": args.method, "seed": args.seed, "timesteps": int(model.num_timesteps),
        "wall_s_this_session": round(wall, 1), "steps_this_session": int(trained),
        "steps_per_s": round(trained / wall, 1) if wall > 0 else None,
        "wall_s_total": round(prior_wall + wall, 1), "resumed_from": done_steps or None,
        "episodes": episodes.n_episodes, "commit": commit,
    }


@exits_on_input_error
def _cli(argv=None) -> int:
    main(argv)
    return 0


def main(argv=None) -> dict:
    """Train one run; bad input raises InputError (`python -m policies.train`: one line, exit code 2)."""
    args = parse_args(argv)
    out = os.path.abspath(output_dir(args.out or os.path.join(RUNS_DIR, args.method), "--out"))
    ckpt_dir = os.path.join(out, "checkpoints")
    episodes_csv = os.path.join(out, "episodes.csv")
    cfg = run_config(args, out)
    make_run_dir(out)
    torch.set_num_threads(1)  # measured: 2 torch threads train at 2,400 steps/s against 3,170-3,250 with 1
    hyper = {k: getattr(args, k) for k in HYPERPARAMETERS}

    # 1. What to resume from, if anything.
    resume = resume_point(args, out, ckpt_dir)
    done_steps = resume[1] if resume else 0

    # 2. Vectorised environments, each with its own seed; VecMonitor sees the raw rewards, VecNormalize after it.
    env_seed = args.seed * 1000 + done_steps  # a resumed run draws new tasks, not the first ones again
    venv = make_vec_env(args, cfg, env_seed)

    # 3. The model: fresh, or the checkpoint with its observation statistics.
    if resume:
        venv, model = load_checkpoint(resume[0], venv)
        venv.training = True
        truncate_csv(episodes_csv, done_steps)
        print(f"resuming {args.method} from {resume[0]} at {done_steps} steps", file=sys.stderr)
    else:
        venv, model = new_model(args, venv, hyper)
    run_info = describe_run(args, cfg, hyper)
    write_json(os.path.join(out, "run.json"), run_info)

    # 4. Learn, with the episode log, checkpoints and a progress bar.
    t0 = time.time()
    prior_wall = prior_wall_time(episodes_csv) if resume else 0.0
    episodes = EpisodeLog(episodes_csv, t0 - prior_wall)
    reward_terms = attach_tensorboard(model, out, resumed=bool(resume))  # PPO diagnostics and reward terms: tb/
    callbacks = CallbackList([episodes, Checkpoint(ckpt_dir, args.checkpoint_every),
                              Progress(args.timesteps, episodes), reward_terms])
    remaining = max(0, args.timesteps - done_steps)
    model.learn(total_timesteps=remaining, callback=callbacks, reset_num_timesteps=not resume)
    wall = time.time() - t0

    # 5. Save, export the deterministic actor to ONNX with its model card, and summarise.
    save_final(model, venv, out, ckpt_dir)
    summary = summarise(args, model, done_steps, wall, prior_wall, episodes, run_info["commit"])
    write_json(os.path.join(out, "summary.json"), summary)
    if not args.no_export:
        export_run(out, os.path.join(out, "policy.onnx"))
    print(strict_json.dumps(summary))
    return summary


if __name__ == "__main__":
    sys.exit(_cli())

"""Training curves in TensorBoard (issue 27): a short policies.train run's event files, read back with
TensorBoard's own EventAccumulator, carry SB3's PPO diagnostics and each reward term per episode; a sweep's
figures land in its trial's files."""
from __future__ import annotations

import os

import pytest
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from policies import train
from policies.tb_log import REWARD_TERMS, log_figures, tb_dir

SHORT = ["--n-envs", "4", "--n-steps", "256", "--batch-size", "256", "--n-epochs", "2", "--threads", "1",
         "--checkpoint-every", "100000", "--no-export"]


def scalars(run_dir: str) -> dict[str, list]:
    acc = EventAccumulator(tb_dir(run_dir))
    acc.Reload()
    return {tag: acc.Scalars(tag) for tag in acc.Tags()["scalars"]}


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("tb") / "run")
    train.main(["--method", "hierarchical", "--timesteps", "4096", "--seed", "2", "--out", out, *SHORT])
    return out


def test_ppo_diagnostics_are_in_the_event_files(short_run):
    tags = scalars(short_run)
    for tag in ("train/approx_kl", "train/clip_fraction", "train/explained_variance", "train/entropy_loss",
                "train/value_loss", "rollout/ep_rew_mean"):
        assert tag in tags, sorted(tags)
        assert len(tags[tag]) >= 2  # one point per update
    steps = [e.step for e in tags["train/approx_kl"]]
    assert steps == sorted(steps) and steps[-1] <= 4096  # on the environment-step axis
    assert all(0.0 <= e.value <= 1.0 for e in tags["train/clip_fraction"])


def test_each_reward_term_per_episode_is_in_the_event_files(short_run):
    tags = scalars(short_run)
    terms = [f"episode/{k}" for k in REWARD_TERMS]
    assert len(terms) >= 3 and set(terms) <= set(tags)
    assert {"episode/return", "episode/success_rate", "episode/length_steps"} <= set(tags)
    # the terms add up to the episode return VecMonitor measured: r = r_p + r_e − p_h + r_target (reward.py)
    for i, ret in enumerate(tags["episode/return"]):
        r_p, r_e, p_h, r_target = (tags[f"episode/{k}"][i].value for k in ("r_p", "r_e", "p_h", "r_target"))
        assert ret.value == pytest.approx(r_p + r_e - p_h + r_target, rel=1e-4, abs=1e-3)
    assert any(e.value != 0.0 for e in tags["episode/p_h"])  # the head penalty did bite: not a zero stream


def test_figures_of_an_evaluation_land_beside_the_curves(short_run):
    log_figures(short_run, {"final_return": 12.5, "steps_to_90pct": 3000, "note": "text", "missing": None}, 4096)
    tags = scalars(short_run)
    assert tags["eval/final_return"][-1].value == pytest.approx(12.5) and tags["eval/final_return"][-1].step == 4096
    assert "eval/note" not in tags and "eval/missing" not in tags
    assert len(os.listdir(tb_dir(short_run))) >= 2

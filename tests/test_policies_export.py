"""The ONNX export: onnxruntime agrees with torch and with SB3's own deterministic action; the graph loads
through the robot's runtime (firmware_py OnnxPolicy) and its model card is checked against the config."""
import dataclasses
import json

import numpy as np
import onnxruntime as ort
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

from firmware_py.controllers.onnx_policy import OnnxPolicy, PolicyLoadError
from firmware_py.daemon.factory import policy_expectation
from firmware_py.observation import layout
from policies.common import load_harness_config, make_env
from policies.export import TorchActor, actor_params, export_model
from policies.model_card import read_card
from policies.train import CLIP_OBS, NET_ARCH, BoundedMeanPolicy


def fresh_model(method: str, seed: int = 0, bounded: bool = True):
    """A freshly initialised PPO with the training architecture, and VecNormalize with made-up statistics."""
    cfg = load_harness_config()
    venv = VecNormalize(DummyVecEnv([lambda: make_env(method, cfg, seed=seed)]), clip_obs=CLIP_OBS)
    rng = np.random.default_rng(seed)
    n_obs = venv.observation_space.shape[0]  # the config's observation layout
    venv.obs_rms.mean = rng.normal(0, 0.5, n_obs)
    venv.obs_rms.var = rng.uniform(0.01, 2.0, n_obs)
    kwargs = {"net_arch": {"pi": NET_ARCH, "vf": NET_ARCH}, "activation_fn": torch.nn.Tanh}
    model = PPO(BoundedMeanPolicy if bounded else "MlpPolicy", venv, seed=seed, device="cpu", policy_kwargs=kwargs, n_steps=64, batch_size=64)
    head = model.policy.action_net[0] if bounded else model.policy.action_net
    with torch.no_grad():  # bigger output weights than SB3's 0.01 init, so that the action clip is exercised
        head.weight.mul_(300.0)
    return model, venv, cfg


def random_obs(n: int, seed: int = 1, size: int | None = None) -> np.ndarray:
    size = size or layout(load_harness_config().observation.layout).size
    rng = np.random.default_rng(seed)
    obs = np.empty((n, size), np.float32)
    obs[:, 0] = rng.uniform(-3, 3, n)
    obs[:, 1] = rng.uniform(0, 5, n)
    obs[:, 2:] = rng.uniform(-1, 1, (n, size - 2))
    return obs


@pytest.mark.parametrize("method, size, limit, bounded", [("hierarchical", 1, 0.4, True),
                                                          ("hierarchical", 1, 0.4, False),
                                                          ("end_to_end", 8, 1.0, True)])
def test_onnxruntime_agrees_with_torch_and_sb3(tmp_path, method, size, limit, bounded):
    model, venv, cfg = fresh_model(method, bounded=bounded)
    path = str(tmp_path / "p.onnx")
    export_model(model, venv, method, path, cfg)
    obs = random_obs(1000)
    sess = ort.InferenceSession(path, providers=["CPUExecutionProvider"])
    got = sess.run(["action"], {"obs": obs})[0]
    assert got.shape == (1000, size) and got.dtype == np.float32
    with torch.no_grad():
        ref = TorchActor(actor_params(model, venv, -limit, limit))(torch.from_numpy(obs)).numpy()
    np.testing.assert_allclose(got, ref, atol=1e-5, rtol=0)
    # SB3's deterministic action on the normalised observation, clipped to [−1, 1], then RescaleAction.
    sb3, _ = model.predict(venv.normalize_obs(obs), deterministic=True)
    np.testing.assert_allclose(got, -limit + (sb3 + 1.0) * limit, atol=1e-5, rtol=0)
    if not bounded:  # the clip is inside the graph, and it was reached
        assert np.abs(got).max() == pytest.approx(limit)
    assert np.abs(got).max() <= limit + 1e-6 and np.abs(got).max() > 0.9 * limit
    assert np.unique(np.round(got, 4)).size > 10  # and not everything is clipped


def test_graph_loads_through_the_robots_runtime_with_its_card(tmp_path):
    model, venv, cfg = fresh_model("hierarchical")
    path = str(tmp_path / "h.onnx")
    export_model(model, venv, "hierarchical", path, cfg, training={"timesteps": 0, "seed": 0})
    policy = OnnxPolicy(path, policy_expectation(cfg))
    assert policy.action_kind == "gait_offset"
    assert abs(policy.infer(random_obs(1)[0])[0]) <= 0.4
    card = read_card(path)
    with open(str(tmp_path / "h.json")) as f:
        assert json.load(f) == card  # the JSON beside the file is the same card
    assert card["observation"]["layout"][:2] == ["d_p_m", "d_e_m"] and card["reward"]["c_h"] > 0
    assert card["action"]["low"] == -0.4 and card["gait"]["amplitude_rad"] == cfg.gait.amplitude_rad


def test_card_check_refuses_a_different_gait_constant(tmp_path):
    model, venv, cfg = fresh_model("hierarchical")
    path = str(tmp_path / "h.onnx")
    export_model(model, venv, "hierarchical", path, cfg)
    exp = policy_expectation(cfg)
    other = dataclasses.replace(exp, gait={**exp.gait, "amplitude_rad": 0.35})
    with pytest.raises(PolicyLoadError, match=r"gait\.amplitude_rad = 0\.3, but the config has 0\.35"):
        OnnxPolicy(path, other)


def test_end_to_end_and_ablation_cards(tmp_path):
    model, venv, cfg = fresh_model("end_to_end")
    path = str(tmp_path / "e.onnx")
    export_model(model, venv, "end_to_end", path, cfg)
    assert OnnxPolicy(path, policy_expectation(cfg)).action_kind == "joint_angles"
    model, venv, cfg = fresh_model("hierarchical_no_head_penalty")
    export_model(model, venv, "hierarchical_no_head_penalty", str(tmp_path / "n.onnx"), cfg)
    assert read_card(str(tmp_path / "n.onnx"))["reward"]["c_h"] == 0.0

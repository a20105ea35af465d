"""The residual on LOS (method residual_los): the one LOS law in its batch form, the φ_LOS feature built the
same way by the environments and the daemon, the ONNX graph φ_o = sat(φ_LOS + ρ·a), its zero start (= LOS),
and the model card's LOS settings checked against the config."""
import dataclasses

import numpy as np
import onnxruntime as ort
import pytest
import torch

from firmware_py.controllers import LineOfSight
from firmware_py.controllers.base import ControlInput
from firmware_py.controllers.los import LosBatch
from firmware_py.controllers.onnx_policy import OnnxPolicy, PolicyLoadError
from firmware_py.controllers.residual import residual_offset
from firmware_py.daemon.factory import policy_expectation
from firmware_py.daemon.follow import PathFollower
from firmware_py.observation import layout
from firmware_py.path_tracker import PathState
from policies.common import load_harness_config, make_batched_env, method_config
from policies.export import TorchActor, actor_params, export_model
from policies.model_card import read_card
from policies.train import CLIP_OBS, NET_ARCH, BoundedMeanPolicy
from sim_harness.envs.snake_env import SnakeEnv
from sim_harness.rollout import rollout

CFG = load_harness_config()
LOS = dataclasses.replace(CFG.controller.los, kd_s=0.3)  # a derivative term too, so that its state is checked
CASE = {"path": "sine:a=0.6,w=2.5,phi=-0.4", "start": (0.0, 0.5, 2.0), "target_distance_m": 4.0}


def _inputs(rng, n):
    return (rng.normal(0, 0.6, n), rng.uniform(-3.2, 3.2, n), rng.uniform(-3.2, 3.2, n), rng.uniform(-0.7, 0.7, (n, 8)))


def test_the_batch_law_is_n_line_of_sights():
    """Five robots, each with its own state (resets at different steps, times that sometimes stand still):
    the batch form gives what five LineOfSight objects give, to the bit."""
    rng = np.random.default_rng(0)
    batch, single = LosBatch(LOS, 5), [LineOfSight(LOS) for _ in range(5)]
    for k in range(400):
        rows = np.flatnonzero(rng.random(5) < 0.7)  # not every robot every step
        if k % 97 == 0:
            batch.reset(rows)
            for i in rows:
                single[i].reset()
        d_p, tangent, yaw, q = _inputs(rng, len(rows))
        t = np.full(len(rows), 0.1 * (k - k % 3))
        got = batch.act(rows, t, d_p, tangent, yaw, q)
        for j, i in enumerate(rows):
            ps = PathState(d_p[j], 3.0, 0.0, 0.0, np.zeros(2), tangent[j])
            want = single[i].act(ControlInput(t[j], np.zeros(0, np.float32), ps, yaw[j], q[j])).gait_offset_rad
            assert got[j] == want


class _Spy(LineOfSight):
    """LOS as rollout runs it, reading the residual layout's feature on the way."""

    obs_layout = "residual_los"

    def __init__(self, params):
        super().__init__(params)
        self.pairs = []

    def act(self, inp):
        out = super().act(inp)
        self.pairs.append((inp.observation[layout("residual_los").los_index], out.gait_offset_rad))
        return out


@pytest.mark.parametrize("perturb", [None, {"camera_latency_s": 0.1, "pose_noise_m": 0.02}])
def test_the_environment_feature_is_the_los_the_controller_sees(perturb):
    """With the true pose, and with the modelled camera estimate, φ_LOS in the observation is the offset the
    one LineOfSight computes from what rollout hands a controller, at every step."""
    spy = _Spy(CFG.controller.los)
    rollout(SnakeEnv(perturb=perturb), spy, seed=3, options=CASE)
    pairs = np.array(spy.pairs)
    assert len(pairs) > 100 and np.abs(pairs[:, 1]).max() > 0.1
    np.testing.assert_allclose(pairs[:, 0], pairs[:, 1], atol=1e-6)


def fresh_residual(seed: int = 0, zero: bool = True):
    """A residual_los PPO as policies.train builds it (last actor layer zero unless asked), with made-up
    observation statistics."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    cfg = method_config("residual_los", CFG)
    venv = VecNormalize(make_batched_env("residual_los", cfg, n_envs=2, nthread=1), clip_obs=CLIP_OBS)
    rng = np.random.default_rng(seed)
    n_obs = venv.observation_space.shape[0]
    venv.obs_rms.mean, venv.obs_rms.var = rng.normal(0, 0.5, n_obs), rng.uniform(0.01, 2.0, n_obs)
    kwargs = {"net_arch": {"pi": NET_ARCH, "vf": NET_ARCH}, "activation_fn": torch.nn.Tanh}
    model = PPO(BoundedMeanPolicy, venv, seed=seed, device="cpu", policy_kwargs=kwargs, n_steps=64, batch_size=64)
    head = model.policy.action_net[0]
    with torch.no_grad():
        if zero:
            head.weight.zero_()
            head.bias.zero_()
        else:
            head.weight.mul_(300.0)
    return model, venv, cfg


def test_the_graph_is_sat_of_los_plus_rho_a(tmp_path):
    model, venv, cfg = fresh_residual(zero=False)
    path = str(tmp_path / "r.onnx")
    export_model(model, venv, "residual_los", path, cfg, residual_authority_rad=0.15)
    lay = layout("residual_los")
    rng = np.random.default_rng(1)
    obs = rng.uniform(-1, 1, (1000, lay.size)).astype(np.float32)
    obs[:, lay.los_index] = rng.uniform(-0.4, 0.4, 1000)
    got = ort.InferenceSession(path, providers=["CPUExecutionProvider"]).run(["action"], {"obs": obs})[0]
    sb3, _ = model.predict(venv.normalize_obs(obs), deterministic=True)
    want = residual_offset(obs[:, lay.los_index], sb3[:, 0], 0.15, cfg.gait.offset_limit_rad)
    np.testing.assert_allclose(got[:, 0], want, atol=1e-5)
    with torch.no_grad():
        p = actor_params(model, venv, -0.4, 0.4, (lay.los_index, 0.15))
        np.testing.assert_allclose(got, TorchActor(p)(torch.from_numpy(obs)).numpy(), atol=1e-5)
    corr = got[:, 0] - obs[:, lay.los_index]
    assert np.abs(corr).max() <= 0.15 + 1e-6 and np.abs(corr).max() > 0.1  # ρ is the authority, and it is used
    card = read_card(path)
    assert card["residual"]["authority_rad"] == 0.15 and card["residual"]["los_feature_index"] == lay.los_index
    assert card["observation"]["layout_name"] == "residual_los"


def test_a_fresh_residual_is_los(tmp_path):
    """Zero last layer: the shipped graph run by the robot's runtime drives exactly the LOS trajectory."""
    model, venv, cfg = fresh_residual(zero=True)
    path = str(tmp_path / "r0.onnx")
    export_model(model, venv, "residual_los", path, cfg)
    policy = OnnxPolicy(path, policy_expectation(cfg))
    a = rollout(SnakeEnv(), policy, options=CASE)
    b = rollout(SnakeEnv(), LineOfSight(CFG.controller.los), options=CASE)
    assert len(a.xy) == len(b.xy)
    np.testing.assert_allclose(a.offsets_rad, b.offsets_rad, atol=1e-6)
    np.testing.assert_allclose(a.xy, b.xy, atol=1e-4)


def test_the_daemon_refuses_a_residual_trained_on_another_los(tmp_path):
    model, venv, cfg = fresh_residual()
    path = str(tmp_path / "r.onnx")
    export_model(model, venv, "residual_los", path, cfg)
    other = cfg.replace(controller=dataclasses.replace(
        cfg.controller, los=dataclasses.replace(cfg.controller.los, lookahead_m=0.3)))
    with pytest.raises(PolicyLoadError) as err:
        OnnxPolicy(path, policy_expectation(other))
    msg = str(err.value)
    assert "residual.los.lookahead_m = 0.2" in msg and "controller.los.lookahead_m = 0.3" in msg and path in msg


def test_the_daemon_feeds_its_own_los_to_a_residual_policy(tmp_path):
    """PathFollower (the daemon's FOLLOW state) builds φ_LOS with its own LineOfSight: a fresh residual
    commands what LOS commands, step after step."""
    model, venv, cfg = fresh_residual()
    path = str(tmp_path / "r0.onnx")
    export_model(model, venv, "residual_los", path, cfg)
    cfg = cfg.replace(task=dataclasses.replace(cfg.task, path="line:y=0.5"))
    follower, policy, los = PathFollower(cfg), OnnxPolicy(path, policy_expectation(cfg)), LineOfSight(cfg.controller.los)
    follower.start(0.0, 0, np.zeros(2), policy)
    rng = np.random.default_rng(2)
    for k in range(60):
        xy, yaw, q = np.array([0.05 * k, rng.normal(0, 0.3)]), rng.uniform(-2, 2), rng.uniform(-0.6, 0.6, 8)
        follower.advance(xy)  # the policy step: the path task moved on to the head (issue 22: goal_reached only asks)
        follower.act(0.1 * k, policy, yaw, q)
        want = los.act(ControlInput(0.1 * k, np.zeros(0, np.float32), follower.path_state, yaw, q)).gait_offset_rad
        assert follower.output.gait_offset_rad == pytest.approx(want, abs=1e-6)

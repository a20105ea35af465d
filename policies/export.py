"""Export a trained PPO actor to the ONNX graph the robot runs, with its model card.

    python -m policies.export --run policies/runs/hierarchical --out policies/hierarchical.onnx

The graph is the deterministic actor with everything around it inside, so the robot feeds raw observations
and gets radians back:

    obs float32 [N, 10] → (obs − mean) / sqrt(var + ε), clipped to ±clip   (VecNormalize, frozen)
                        → 3 × (Gemm, Tanh) [64, 32, 32] → Gemm (→ Tanh)    (the Gaussian's mean)
                        → clip to [−1, 1] → mid + half·a                   (PPO's clip, RescaleAction)
                        → action float32 [N, 1] (φ_o, rad) or [N, 8] (joint angles, rad)

For residual_los the last step is the residual on LOS instead (firmware_py.controllers.residual):
                        → clip to [−1, 1] → clip(obs[:, k] + ρ·a, low, high)  (k: the layout's φ_LOS)

It is written node by node with onnx.helper (no exporter, no onnxscript), from the same weights that
`TorchActor` uses; tests/test_policies_export.py checks that onnxruntime and torch agree within 1e-5.
The model card (firmware_py.controllers.policy_card) goes into the metadata key `model_card` and beside the
file as <name>.json.
"""
from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import os
import pickle
import sys
import zipfile

import numpy as np
import onnx
import torch
from onnx import TensorProto, helper, numpy_helper

from firmware_py.controllers.policy_card import CARD_FORMAT
from firmware_py.git_commit import git_commit
from firmware_py.observation import LAYOUTS, layout
from policies.cli_checks import InputError, OneLineParser, existing_dir, exits_on_input_error, read_json
from policies.common import (
    DEFAULT_RESIDUAL_AUTHORITY_RAD,
    METHODS,
    POLICIES_DIR,
    action_limits,
    load_harness_config,
    method_config,
    with_overrides,
)
from policies.model_card import write_card

OPSET = 17
IR_VERSION = 8  # onnxruntime ≥ 1.10 reads it; the robot's runtime may be older than the training machine's


@dataclasses.dataclass(frozen=True)
class ActorParams:
    """Everything the deterministic actor is made of, as float32 arrays."""

    obs_mean: np.ndarray
    obs_std: np.ndarray  # sqrt(var + ε)
    clip_obs: float
    layers: list  # [(W [out, in], b [out])], the last one linear, the others followed by tanh
    action_low: np.ndarray
    action_high: np.ndarray
    tanh_mean: bool = False  # the Gaussian's mean is tanh(last layer)
    residual_index: int | None = None  # residual_los: the observation column of φ_LOS the output adds to
    residual_authority_rad: float = 0.0  # ρ


def actor_params(model, vecnormalize, low: float, high: float, residual: tuple[int, float] | None = None) -> ActorParams:
    """From an SB3 PPO model (MlpPolicy) and its VecNormalize (None = no normalisation); residual = (φ_LOS's
    observation column, ρ) for residual_los."""
    policy = model.policy
    linears = [m for m in policy.mlp_extractor.policy_net if isinstance(m, torch.nn.Linear)]
    head = policy.action_net  # Linear, or Sequential(Linear, Tanh) for policies.train.BoundedMeanPolicy
    tanh_mean = isinstance(head, torch.nn.Sequential)
    linears.append(head[0] if tanh_mean else head)
    layers = [(m.weight.detach().cpu().numpy().astype(np.float32), m.bias.detach().cpu().numpy().astype(np.float32))
              for m in linears]
    n_act = layers[-1][0].shape[0]
    if vecnormalize is not None and vecnormalize.norm_obs:
        rms = vecnormalize.obs_rms
        mean = rms.mean.astype(np.float32)
        std = np.sqrt(rms.var + vecnormalize.epsilon).astype(np.float32)
        clip = float(vecnormalize.clip_obs)
    else:
        n_obs = layers[0][0].shape[1]
        mean, std, clip = np.zeros(n_obs, np.float32), np.ones(n_obs, np.float32), float(np.finfo(np.float32).max)
    index, authority = residual if residual else (None, 0.0)
    return ActorParams(mean, std, clip, layers, np.full(n_act, low, np.float32), np.full(n_act, high, np.float32),
                       tanh_mean, index, float(authority))


class TorchActor(torch.nn.Module):
    """The same computation in torch (the reference the ONNX graph is tested against)."""

    def __init__(self, p: ActorParams):
        super().__init__()
        self.register_buffer("mean", torch.from_numpy(p.obs_mean))
        self.register_buffer("std", torch.from_numpy(p.obs_std))
        self.clip_obs = p.clip_obs
        self.linears = torch.nn.ModuleList()
        for w, b in p.layers:
            lin = torch.nn.Linear(w.shape[1], w.shape[0])
            lin.weight.data, lin.bias.data = torch.from_numpy(w.copy()), torch.from_numpy(b.copy())
            self.linears.append(lin)
        self.tanh_mean = p.tanh_mean
        self.register_buffer("action_mid", torch.from_numpy((p.action_high + p.action_low) / 2))
        self.register_buffer("action_half", torch.from_numpy((p.action_high - p.action_low) / 2))
        self.register_buffer("action_low", torch.from_numpy(p.action_low))
        self.register_buffer("action_high", torch.from_numpy(p.action_high))
        self.residual_index, self.residual_authority_rad = p.residual_index, p.residual_authority_rad

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        x = torch.clamp((obs - self.mean) / self.std, -self.clip_obs, self.clip_obs)
        for lin in self.linears[:-1]:
            x = torch.tanh(lin(x))
        a = self.linears[-1](x)
        if self.tanh_mean:
            a = torch.tanh(a)
        a = torch.clamp(a, -1.0, 1.0)
        if self.residual_index is not None:
            los = obs[:, self.residual_index:self.residual_index + 1]
            return torch.minimum(torch.maximum(los + self.residual_authority_rad * a, self.action_low), self.action_high)
        return self.action_mid + self.action_half * a


def build_graph(p: ActorParams) -> onnx.ModelProto:
    inits = [numpy_helper.from_array(p.obs_mean, "obs_mean"), numpy_helper.from_array(p.obs_std, "obs_std"),
             numpy_helper.from_array(np.array(-p.clip_obs, np.float32), "clip_lo"),
             numpy_helper.from_array(np.array(p.clip_obs, np.float32), "clip_hi"),
             numpy_helper.from_array(np.array(-1.0, np.float32), "minus_one"),
             numpy_helper.from_array(np.array(1.0, np.float32), "one"),
             numpy_helper.from_array((p.action_high + p.action_low) / 2, "action_mid"),
             numpy_helper.from_array((p.action_high - p.action_low) / 2, "action_half")]
    nodes = [helper.make_node("Sub", ["obs", "obs_mean"], ["centred"]),
             helper.make_node("Div", ["centred", "obs_std"], ["scaled"]),
             helper.make_node("Clip", ["scaled", "clip_lo", "clip_hi"], ["x0"])]
    x = "x0"
    for i, (w, b) in enumerate(p.layers):
        inits += [numpy_helper.from_array(w, f"W{i}"), numpy_helper.from_array(b, f"b{i}")]
        last = i == len(p.layers) - 1
        out = ("linear_mean" if p.tanh_mean else "mean_action") if last else f"h{i}"
        nodes.append(helper.make_node("Gemm", [x, f"W{i}", f"b{i}"], [out], transB=1))
        if last and p.tanh_mean:
            nodes.append(helper.make_node("Tanh", ["linear_mean"], ["mean_action"]))
        if not last:
            nodes.append(helper.make_node("Tanh", [f"h{i}"], [f"x{i + 1}"]))
            x = f"x{i + 1}"
    nodes.append(helper.make_node("Clip", ["mean_action", "minus_one", "one"], ["unit_action"]))
    if p.residual_index is None:
        nodes += [helper.make_node("Mul", ["unit_action", "action_half"], ["half_action"]),
                  helper.make_node("Add", ["half_action", "action_mid"], ["action"])]
    else:
        inits += _residual_inits(p)
        nodes += _residual_nodes()
    n_act = len(p.action_low)
    graph = helper.make_graph(
        nodes, "snake_policy_actor",
        [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["N", len(p.obs_mean)])],
        [helper.make_tensor_value_info("action", TensorProto.FLOAT, ["N", n_act])],
        initializer=inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)], producer_name="policies.export")
    model.ir_version = IR_VERSION
    onnx.checker.check_model(model)
    return model


def _residual_inits(p: ActorParams) -> list:
    k = p.residual_index
    return [numpy_helper.from_array(np.array([k], np.int64), "los_start"),
            numpy_helper.from_array(np.array([k + 1], np.int64), "los_end"),
            numpy_helper.from_array(np.array([1], np.int64), "los_axis"),
            numpy_helper.from_array(np.array(p.residual_authority_rad, np.float32), "authority"),
            numpy_helper.from_array(np.array(p.action_low[0], np.float32), "offset_low"),
            numpy_helper.from_array(np.array(p.action_high[0], np.float32), "offset_high")]


def _residual_nodes() -> list:
    """φ_o = clip(obs[:, k] + ρ·a, low, high): firmware_py.controllers.residual.residual_offset in the graph."""
    return [helper.make_node("Slice", ["obs", "los_start", "los_end", "los_axis"], ["los_offset"]),
            helper.make_node("Mul", ["unit_action", "authority"], ["correction"]),
            helper.make_node("Add", ["los_offset", "correction"], ["offset_raw"]),
            helper.make_node("Clip", ["offset_raw", "offset_low", "offset_high"], ["action"])]


# -------------------------------------------------------------------------------------------------- model card
def make_card(method: str, cfg, p: ActorParams, training: dict | None = None) -> dict:
    m = METHODS[method]
    lay = layout(cfg.observation.layout)
    reward = dataclasses.asdict(cfg.reward)
    if not m.head_penalty:
        reward["c_h"] = 0.0
    limit, _ = action_limits(method, cfg)
    low, high = -float(limit), float(limit)
    return {
        "format": CARD_FORMAT,
        "method": method,
        "created_utc": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%dT%H:%M:%SZ"),
        "observation": {
            "layout_name": lay.name, "size": lay.size, "layout": list(lay.fields),
            "d_e_clip_m": cfg.observation.d_e_clip_m,
            "normalisation": "inside the graph: clip((obs - mean) / std, -clip, clip)",
            "mean": [round(float(v), 7) for v in p.obs_mean], "std": [round(float(v), 7) for v in p.obs_std],
            "clip": p.clip_obs,
        },
        "rates": {"tick_hz": cfg.rates.tick_hz, "policy_period_s": cfg.rates.policy_period_s,
                  "physics_step_s": cfg.rates.physics_step_s},
        "gait": dataclasses.asdict(cfg.gait),
        "action": {"kind": m.action_kind, "size": len(p.action_low), "unit": "rad", "low": low, "high": high,
                   "in_graph": ("clip to [-1, 1], then clip(obs[los_offset_rad] + residual.authority_rad * a, "
                                "low, high)") if m.residual else "clip to [-1, 1], then low + (a + 1) * (high - low) / 2"},
        **({"residual": residual_card(cfg, p)} if m.residual else {}),
        "reward": reward,
        "network": {"hidden": [int(w.shape[0]) for w, _ in p.layers[:-1]], "activation": "tanh",
                    "tanh_mean": p.tanh_mean,
                    "algorithm": "PPO (stable-baselines3), deterministic actor (mean of the Gaussian)"},
        "training": training or {},
        "evaluation": {},
    }


def residual_card(cfg, p: ActorParams) -> dict:
    """The residual's card fields: ρ, where φ_LOS is in the observation, and the LOS settings it was trained on
    (the daemon refuses a config whose controller.los differs: firmware_py.controllers.policy_card)."""
    return {"authority_rad": p.residual_authority_rad, "los_feature": "los_offset_rad",
            "los_feature_index": p.residual_index, "los": dataclasses.asdict(cfg.controller.los),
            "law": "phi_o = clip(phi_LOS + authority_rad * a, -offset_limit_rad, offset_limit_rad), a in [-1, 1]"}


def export_model(model, vecnormalize, method: str, out_path: str, cfg=None, training: dict | None = None,
                 residual_authority_rad: float | None = None) -> dict:
    cfg = method_config(method, cfg or load_harness_config())
    limit, _ = action_limits(method, cfg)
    residual = None
    if METHODS[method].residual:
        residual = (layout(cfg.observation.layout).los_index, residual_authority_rad or DEFAULT_RESIDUAL_AUTHORITY_RAD)
    p = actor_params(model, vecnormalize, -limit, limit, residual)
    card = make_card(method, cfg, p, training)
    os.makedirs(os.path.dirname(os.path.abspath(out_path)), exist_ok=True)
    write_card(out_path, card, build_graph(p))
    return card


def run_config(run: dict, n_obs: int):
    """The config a run was trained with: the harness config, the run's --set overrides and reward constants.
    Runs from before those were recorded trained the paper's observation and reward additions' zeros; their
    layout is the one of the network's input size."""
    config = (run.get("config") or "").split(" with ")[0] or None  # older runs recorded "FILE with OVERRIDES"
    cfg = with_overrides(load_harness_config(config), run.get("config_overrides", []))
    if run.get("reward"):  # the constants the run was trained with (--reward overrides included)
        paper_extras = {"r_p_full_speed_m_s": 0.0, "c_target": 0.0, "c_p_fine": 0.0}  # absent from older records
        cfg = cfg.replace(reward=dataclasses.replace(cfg.reward, **{**paper_extras, **run["reward"]}))
    name = run.get("observation_layout") or next(n for n, lay in LAYOUTS.items() if lay.size == n_obs)
    return cfg.replace(observation=dataclasses.replace(cfg.observation, layout=name))


def export_run(run_dir: str, out_path: str) -> dict:
    """Export a run directory written by policies.train (model.zip, vecnormalize.pkl, run.json, summary.json)."""
    # heavy, and only here: report.py imports this module for its card helpers
    from stable_baselines3 import PPO  # noqa: PLC0415

    with open(os.path.join(run_dir, "run.json")) as f:
        run = json.load(f)
    summary = {}
    if os.path.exists(os.path.join(run_dir, "summary.json")):
        with open(os.path.join(run_dir, "summary.json")) as f:
            summary = json.load(f)
    model = PPO.load(os.path.join(run_dir, "model.zip"), device="cpu")
    vecnormalize = None
    if os.path.exists(os.path.join(run_dir, "vecnormalize.pkl")):  # the statistics only, no environment
        with open(os.path.join(run_dir, "vecnormalize.pkl"), "rb") as f:
            vecnormalize = pickle.load(f)
    cfg = run_config(run, int(model.observation_space.shape[0]))
    training = {
        "timesteps": summary.get("timesteps", run["timesteps"]), "seed": run["seed"],
        "commit": run.get("commit", git_commit()), "export_commit": git_commit(),
        "hyperparameters": run["hyperparameters"], "log_std_init": run.get("log_std_init"),
        "n_envs": run["n_envs"], "task_sampler": run.get("task_sampler"), "start": run.get("start"),
        "config_overrides": run.get("config_overrides", []), "vec": run.get("vec"),
        "steps_per_s": summary.get("steps_per_s"), "wall_s": summary.get("wall_s_total"),
        "episodes": summary.get("episodes"),
    }
    return export_model(model, vecnormalize, run["method"], out_path, cfg, training, run.get("residual_authority_rad"))


def _onnx_out(text: str) -> str:
    """--out: an .onnx file name in a directory that exists (found out before the export, not after)."""
    folder = os.path.dirname(os.path.abspath(text))
    if not text.endswith(".onnx") or os.path.isdir(text):
        raise argparse.ArgumentTypeError(f"expected a file name ending in .onnx, got {text!r}")
    if not os.path.isdir(folder):
        raise argparse.ArgumentTypeError(f"the folder {folder} does not exist")
    return text


def _run_method(run_dir: str) -> str:
    """The method a training run directory was trained with, checked before anything heavy is loaded."""
    run = read_json(os.path.join(run_dir, "run.json"), "the run.json policies.train writes")
    method = run.get("method") if isinstance(run, dict) else None
    if not isinstance(method, str) or method not in METHODS:
        raise InputError(f"{os.path.join(run_dir, 'run.json')}: method: expected one of {', '.join(METHODS)}, "
                         f"got {method!r}")
    if not os.path.isfile(os.path.join(run_dir, "model.zip")):
        raise InputError(f"{os.path.join(run_dir, 'model.zip')}: missing (expected the trained model)")
    return method


@exits_on_input_error
def main(argv=None) -> int:
    p = OneLineParser(prog="python -m policies.export", description=__doc__.split("\n")[0])
    p.add_argument("--run", required=True, type=existing_dir, help="run directory written by policies.train")
    p.add_argument("--out", default=None, type=_onnx_out, help="ONNX file (default policies/<method>.onnx)")
    args = p.parse_args(argv)
    method = _run_method(args.run)
    out = args.out or os.path.join(POLICIES_DIR, f"{method}.onnx")
    try:
        card = export_run(args.run, out)
    except (zipfile.BadZipFile, pickle.UnpicklingError, EOFError, KeyError) as exc:  # a damaged run directory
        raise InputError(f"{args.run}: model.zip or vecnormalize.pkl unreadable ({type(exc).__name__}: {exc})") from None
    print(f"{out}: {card['method']}, {card['training'].get('timesteps')} steps, action {card['action']['kind']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

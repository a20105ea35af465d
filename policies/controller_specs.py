"""The controllers the evaluation runs, from a `--controller` spec: the config's LOS, LOS with other gains, an ONNX
policy through the robot's runtime (its card checked against the config), or a training run's sampled policy."""
from __future__ import annotations

import dataclasses
import math
import os
import pickle

import numpy as np

from firmware_py.config import Config
from firmware_py.controllers.base import ControlInput, Controller, ControlOutput
from firmware_py.controllers.onnx_policy import OnnxPolicy, PolicyLoadError
from firmware_py.daemon.factory import build_controller, policy_expectation
from policies.cli_checks import InputError, read_json
from policies.common import METHODS, action_limits, load_harness_config


class StochasticSB3(Controller):
    """A training run's *stochastic* policy (SB3 model + VecNormalize statistics, actions sampled, seeded).

    Not the robot's runtime: only to show what the training returns were made of (the end-to-end policy moves
    by its exploration noise; its deterministic ONNX actor hardly moves). `stochastic:RUN_DIR` on the CLI.
    """

    def __init__(self, run_dir: str, seed: int = 0):
        # heavy (train extra): only this evaluation of a training run needs them, not the suite's other controllers
        import torch  # noqa: PLC0415
        from stable_baselines3 import PPO  # noqa: PLC0415

        run = read_json(os.path.join(run_dir, "run.json"), "the run.json policies.train writes")
        if not isinstance(run, dict) or run.get("method") not in METHODS:
            raise InputError(f"{os.path.join(run_dir, 'run.json')}: method: expected one of {', '.join(METHODS)}")
        self.method = run["method"]
        self.model = PPO.load(os.path.join(run_dir, "model.zip"), device="cpu")
        with open(os.path.join(run_dir, "vecnormalize.pkl"), "rb") as f:
            self.vecnormalize = pickle.load(f)
        self.limit, _ = action_limits(self.method, load_harness_config())
        self.mode = METHODS[self.method].mode
        self.seed = seed
        torch.manual_seed(seed)

    def reset(self) -> None:
        import torch  # noqa: PLC0415 - heavy (train extra), see __init__

        torch.manual_seed(self.seed)

    def act(self, inp: ControlInput) -> ControlOutput:
        obs = self.vecnormalize.normalize_obs(inp.observation[None, :].astype(np.float32))
        a, _ = self.model.predict(obs, deterministic=False)  # sampled and clipped to [−1, 1]
        a = np.asarray(a, dtype=float).reshape(-1) * self.limit
        if self.mode == "hierarchical":
            return ControlOutput(gait_offset_rad=float(a[0]))
        return ControlOutput(joint_angles_rad=a)


TEXTBOOK_LOS = {"lookahead_m": 1.0, "kp": 0.2}  # Δ ≈ one body length: the second baseline row


def _los_gains(name: str, spec: str) -> tuple[float, float]:
    """LOOKAHEAD_M, KP of a 'los:LOOKAHEAD_M,KP' spec: two finite numbers > 0."""
    try:
        la, kp = (float(v) for v in spec[4:].split(","))
    except ValueError:
        la = kp = math.nan
    if not (math.isfinite(la) and math.isfinite(kp) and la > 0 and kp > 0):
        raise InputError(f"--controller {name}={spec}: expected los:LOOKAHEAD_M,KP (two finite numbers > 0)")
    return la, kp


def load_controller(name: str, spec: str, cfg: Config):
    """(controller, env mode) for 'los' (the config's tuned LOS), 'los_textbook' (Δ 1 m, kp 0.2),
    'los:LOOKAHEAD_M,KP', 'stochastic:RUN_DIR' or an ONNX file (card checked against the config).
    A spec that cannot be used raises InputError naming it."""
    if spec == "los":
        return build_controller(cfg, "los"), "hierarchical"
    if spec == "los_textbook" or spec.startswith("los:"):
        la, kp = ((TEXTBOOK_LOS["lookahead_m"], TEXTBOOK_LOS["kp"]) if spec == "los_textbook"
                  else _los_gains(name, spec))
        los = dataclasses.replace(cfg.controller.los, lookahead_m=la, kp=kp)
        return build_controller(cfg.replace(controller=dataclasses.replace(cfg.controller, los=los)), "los"), \
            "hierarchical"
    if spec.startswith("stochastic:"):
        run_dir = spec.split(":", 1)[1]
        for needed in ("model.zip", "vecnormalize.pkl"):
            if not os.path.isfile(os.path.join(run_dir, needed)):
                raise InputError(f"--controller {name}={spec}: {os.path.join(run_dir, needed)} missing "
                                 f"(expected a finished policies.train run directory)")
        try:
            controller = StochasticSB3(run_dir)
        except InputError:
            raise
        except Exception as exc:  # noqa: BLE001 (unpickling raises anything; the run's files are what is wrong)
            raise InputError(f"--controller {name}={spec}: the run's model.zip or vecnormalize.pkl is unreadable "
                             f"({type(exc).__name__}: {str(exc)[:160]})") from None
        return controller, controller.mode
    try:
        policy = OnnxPolicy(spec, policy_expectation(cfg))
    except PolicyLoadError as exc:
        raise InputError(f"--controller {name}={spec}: {exc}") from None
    return policy, ("hierarchical" if policy.action_kind == "gait_offset" else "end_to_end")

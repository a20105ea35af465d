"""The learned policy through onnxruntime: input `obs` float32 [N, size of the card's layout], output `action` float32 [N, 1] (φ_o in
radians, scaled and clipped inside the graph) or [N, 8] (joint angles). One intra-op thread: the control
loop owns the core, and a 64-32-32 MLP gains nothing from threads."""
from __future__ import annotations

import json
import os

import numpy as np

from firmware_py.controllers.base import ControlInput, Controller, ControllerFault, ControlOutput
from firmware_py.controllers.policy_card import (
    ACTION_KINDS,
    CARD_METADATA_KEY,
    Expectation,
    card_layout,
    check_card,
)
from firmware_py.observation import LAYOUTS


class PolicyLoadError(ValueError):
    """The policy file is missing, unreadable, of the wrong shape or disagrees with the config."""


def _session(path: str):
    import onnxruntime as ort  # noqa: PLC0415 - imported here so `import firmware_py` stays light

    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    opts.inter_op_num_threads = 1
    opts.log_severity_level = 3
    try:
        return ort.InferenceSession(path, sess_options=opts, providers=["CPUExecutionProvider"])
    # broad on purpose: for a bad file onnxruntime raises a dozen unrelated pybind types (Fail, InvalidProtobuf,
    # NoSuchFile, …: each a direct subclass of Exception, no common base, the set changes between releases)
    except Exception as exc:  # noqa: BLE001
        raise PolicyLoadError(f"{path}: not a readable ONNX model ({type(exc).__name__}: {str(exc)[:120]})") from None


def load_card(path: str, session=None) -> dict:
    session = session or _session(path)
    meta = session.get_modelmeta().custom_metadata_map
    if CARD_METADATA_KEY not in meta:
        raise PolicyLoadError(f"{path}: no model card in the ONNX metadata (key {CARD_METADATA_KEY!r})")
    try:
        return json.loads(meta[CARD_METADATA_KEY])
    except json.JSONDecodeError as exc:
        raise PolicyLoadError(f"{path}: model card is not valid JSON ({exc})") from None


class OnnxPolicy(Controller):
    name = "policy"

    def __init__(self, path: str, expected: Expectation | None = None):
        if not os.path.isfile(path):
            raise PolicyLoadError(f"{path}: policy file not found")
        self.path = path
        self.session = _session(path)
        inputs, outputs = self.session.get_inputs(), self.session.get_outputs()
        self.card = load_card(path, self.session)
        self.obs_layout = card_layout(self.card)
        if self.obs_layout not in LAYOUTS:
            raise PolicyLoadError(f"{path}: the card's observation layout {self.obs_layout!r} is not one this "
                                  f"firmware builds ({sorted(LAYOUTS)})")
        size = LAYOUTS[self.obs_layout].size
        if [i.name for i in inputs] != ["obs"] or inputs[0].shape[-1] != size:
            got = [(i.name, i.shape) for i in inputs]
            raise PolicyLoadError(f"{path}: input must be obs [N, {size}] (layout {self.obs_layout}), "
                                  f"the model has {got}")
        out_size = outputs[0].shape[-1]
        if outputs[0].name != "action" or out_size not in ACTION_KINDS.values():
            got = [(o.name, o.shape) for o in outputs]
            raise PolicyLoadError(f"{path}: output must be action [N, 1] or [N, 8], the model has {got}")
        if expected is not None:
            try:
                check_card(self.card, expected, path)
            except ValueError as exc:
                raise PolicyLoadError(str(exc)) from None
        kind = self.card.get("action", {}).get("kind")
        if ACTION_KINDS.get(kind) != out_size:
            raise PolicyLoadError(f"{path}: card says action {kind!r} but the graph outputs {out_size} values")
        self.action_kind = kind
        self._feed = np.zeros((1, size), dtype=np.float32)

    def infer(self, obs: np.ndarray) -> np.ndarray:
        self._feed[0] = obs
        return self.session.run(["action"], {"obs": self._feed})[0][0]

    def act(self, inp: ControlInput) -> ControlOutput:
        action = self.infer(inp.observation)
        if not np.all(np.isfinite(action)):
            raise ControllerFault(f"policy output is not finite: {action.tolist()}")
        if self.action_kind == "gait_offset":
            return ControlOutput(gait_offset_rad=float(action[0]))
        return ControlOutput(joint_angles_rad=action.astype(float))

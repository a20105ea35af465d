"""The residual on LOS (`method: residual_los`): φ_o = sat(φ_LOS + ρ·a), written once.

a ∈ [−1, 1] is the policy's output, ρ (`authority_rad`, in the model card) how far the policy may move the
offset away from the LOS law's own, φ_LOS the offset of firmware_py.controllers.los for the same estimate (the
observation's `los_offset_rad`), sat the gait's offset limit. The shipped ONNX graph computes exactly this from
its input (policies/export.py builds it; tests/test_residual.py checks the two agree); the training
environment applies it to PPO's action. With a = 0 it is LOS.
"""
from __future__ import annotations

import numpy as np


def residual_offset(los_offset_rad, unit_action, authority_rad: float, offset_limit_rad: float) -> np.ndarray:
    """φ_o for arrays of φ_LOS and policy outputs a (clipped to [−1, 1] first, as PPO's actions are)."""
    a = np.clip(np.asarray(unit_action, dtype=float), -1.0, 1.0)
    return np.clip(np.asarray(los_offset_rad, dtype=float) + authority_rad * a, -offset_limit_rad, offset_limit_rad)

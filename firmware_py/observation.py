"""The policy's observation, written once for the robot, the environments and evaluation.

Two layouts (the model card names the one a policy was trained with; the daemon builds that one):

- `paper` (§2.2.2, the reproduction), 10 float32:
      [d_p, d_e, φ¹_{t−1}, …, φ⁸_{t−1}]
- `heading_preview`, 14 float32: the paper's, plus what a policy needs to tell approaching the path from
  leaving it and to see a bend coming:
      [d_p, d_e, sin(θ̄ − ψ), cos(θ̄ − ψ), Δψ(0.5 m), Δψ(1.0 m), φ¹_{t−1}, …, φ⁸_{t−1}]
  θ̄ is the mean link yaw (from the head yaw and the joint commands: firmware_py.gait.mean_link_yaw), ψ the
  path's tangent at the closest point, Δψ(L) = ψ(s + L) − ψ(s) the tangent's turn over the next L metres of
  path (0 on a line, L/R on a circle), wrapped to (−π, π].
- `residual_los`, 15 float32: `heading_preview` plus φ_LOS, the offset the one LOS law
  (firmware_py/controllers/los.py) chooses from the same estimate this step:
      [d_p, d_e, sin, cos, Δψ(0.5 m), Δψ(1.0 m), φ_LOS, φ¹_{t−1}, …, φ⁸_{t−1}]
  The residual policy's graph adds its correction to this feature (φ_o = sat(φ_LOS + ρ·a)), so the daemon and
  the environments each run their own LineOfSight on what they know and feed it here.

φ_{t−1} are the joint commands most recently sent to the servos when the policy step starts. d_e is clipped
to `d_e_clip_m` so that a long task (a whole circle) shows the policy the same numbers as training did.
`build_observations` is the form for N robots at once; `build_observation` is it for one.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from firmware_py.angles import wrap_angle
from firmware_py.gait import mean_link_yaw

PREVIEW_M = (0.5, 1.0)  # look-ahead arc lengths of the heading_preview layout


@dataclass(frozen=True)
class Layout:
    name: str
    fields: tuple[str, ...]

    @property
    def size(self) -> int:
        return len(self.fields)

    @property
    def needs_heading(self) -> bool:
        return "sin_heading_err" in self.fields

    @property
    def needs_los(self) -> bool:
        return LOS_FIELD in self.fields

    @property
    def los_index(self) -> int:
        return self.fields.index(LOS_FIELD)


_JOINTS = tuple(f"phi{i}_prev_rad" for i in range(1, 9))
LOS_FIELD = "los_offset_rad"
_HEADING_PREVIEW = ("d_p_m", "d_e_m", "sin_heading_err", "cos_heading_err", "turn_ahead_0p5m_rad",
                    "turn_ahead_1p0m_rad")
LAYOUTS = {
    "paper": Layout("paper", ("d_p_m", "d_e_m") + _JOINTS),
    "heading_preview": Layout("heading_preview", _HEADING_PREVIEW + _JOINTS),
    "residual_los": Layout("residual_los", _HEADING_PREVIEW + (LOS_FIELD,) + _JOINTS),
}
DEFAULT_LAYOUT = "paper"
OBS_SIZE = LAYOUTS["paper"].size  # the paper's layout (kept for old callers)
OBS_LAYOUT = list(LAYOUTS["paper"].fields)


class UnknownLayout(ValueError):
    """A layout name this firmware cannot build (e.g. a model card from a newer version)."""


def layout(name: str) -> Layout:
    if name not in LAYOUTS:
        raise UnknownLayout(f"observation layout {name!r} is not one this firmware builds; known: {sorted(LAYOUTS)}")
    return LAYOUTS[name]


def build_observations(layout_name: str, d_p_m, d_e_m, prev_joint_cmd_rad, d_e_clip_m: float,
                       head_yaw_rad=None, tangent_yaw_rad=None, tangent_ahead_rad=None,
                       los_offset_rad=None) -> np.ndarray:
    """Observations [N, size] of N robots: d_p_m, d_e_m, head_yaw_rad, tangent_yaw_rad [N], the joint
    commands [N, 8], tangent_ahead_rad [N, len(PREVIEW_M)] (the path's tangent at s + PREVIEW_M),
    los_offset_rad [N] (φ_LOS). The heading and LOS inputs are needed only by layouts that use them."""
    lay = layout(layout_name)
    q = np.asarray(prev_joint_cmd_rad, dtype=float)
    n = q.shape[0]
    obs = np.empty((n, lay.size), dtype=np.float32)
    obs[:, 0] = d_p_m
    obs[:, 1] = np.minimum(np.maximum(d_e_m, 0.0), d_e_clip_m)
    if lay.needs_heading:
        err = mean_link_yaw(np.asarray(head_yaw_rad, dtype=float), q) - np.asarray(tangent_yaw_rad, dtype=float)
        obs[:, 2] = np.sin(err)
        obs[:, 3] = np.cos(err)
        obs[:, 4:6] = wrap_angle(np.asarray(tangent_ahead_rad, dtype=float) - np.asarray(tangent_yaw_rad)[:, None])
    if lay.needs_los:
        obs[:, lay.los_index] = los_offset_rad
    obs[:, lay.size - q.shape[1]:] = q
    return obs


def build_observation(d_p_m: float, d_e_m: float, prev_joint_cmd_rad: np.ndarray, d_e_clip_m: float,
                      layout_name: str = DEFAULT_LAYOUT, head_yaw_rad: float = 0.0, tangent_yaw_rad: float = 0.0,
                      tangent_ahead_rad=(0.0, 0.0), los_offset_rad: float = 0.0) -> np.ndarray:
    """One robot's observation (the daemon): `build_observations` for N = 1."""
    return build_observations(layout_name, np.array([d_p_m]), np.array([d_e_m]),
                              np.asarray(prev_joint_cmd_rad, dtype=float)[None, :], d_e_clip_m,
                              np.array([head_yaw_rad]), np.array([tangent_yaw_rad]),
                              np.asarray(tangent_ahead_rad, dtype=float)[None, :], np.array([los_offset_rad]))[0]


def tangent_ahead(path, s_m: float) -> np.ndarray:
    """The path's tangent yaw at s + PREVIEW_M (one robot; the batched env uses PathBatch.points_at)."""
    return np.array([path.tangent_yaw_at(s_m + d) for d in PREVIEW_M])

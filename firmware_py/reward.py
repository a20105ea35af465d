"""The reward (paper eqs. 9–12), written once; every constant comes from the config's `reward` section.

    r = r_p + r_e − p_h
    r_p = c_p                              if |d_p| < d1
          c_p·exp((d1 − |d_p|)/λ)          if d1 ≤ |d_p| ≤ d2      (the paper has λ = 1 m)
          0                                if |d_p| > d2
    r_e = c_e·(d_e,t − d_e,t+1)            progress towards the target point, along the path (the goal
                                           rule's: path followed within the join band, firmware_py/paths.py)
    p_h = c_h  if |φ¹_{t+1} − φ¹_t| ≥ φ*, else 0

The paper calls c_h "a negative constant" and subtracts p_h, which would reward head swings; we take
c_h ≥ 0 so that p_h is the penalty the text describes.

Two additions close the loophole of eq. 10 (standing still on the path pays every step) when their constants
are set: r_p paid in proportion to the speed along the path (`r_p_full_speed_m_s`), and a target bonus
(`c_target`). A third, a narrow second kernel in r_p (`c_p_fine`, `decay_fine_m`), pays for tracking within a
few centimetres, which the broad kernel (λ = 0.5 m: 0.96 at 2 cm, 0.82 at 10 cm) hardly distinguishes. With
all three 0 this is the paper's reward.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from firmware_py.schema import spec


@dataclass(frozen=True)
class RewardParams:
    """The config's `reward` section."""

    c_p: float = spec(0.0, 100.0)
    d1_m: float = spec(0.0, 10.0)
    d2_m: float = spec(0.0, 10.0)  # ≥ d1_m (the loader checks)
    decay_m: float = spec(1e-3, 10.0)  # λ above
    c_e: float = spec(0.0, 1000.0)  # per metre of progress
    c_h: float = spec(0.0, 100.0)  # ≥ 0; 0 disables the head-stabilisation term (the paper's ablation)
    phi_star_rad: float = spec(0.0, 3.0)
    # Beyond the paper (0 and 0 give eqs. 9–12 exactly; docs/training.md says why):
    # > 0: r_p is paid in proportion to the speed along the path, in full at this speed and above, nothing
    # standing still or going backwards
    r_p_full_speed_m_s: float = spec(0.0, 10.0, default=0.0)
    c_target: float = spec(0.0, 10000.0, default=0.0)  # one-off bonus on reaching the target point
    # > 0: a second, narrow r_p kernel c_p_fine·exp(−|d_p|/decay_fine_m) for precision
    c_p_fine: float = spec(0.0, 100.0, default=0.0)
    decay_fine_m: float = spec(1e-3, 10.0, default=0.05)


@dataclass(frozen=True)
class RewardTerms:
    r_p: float
    r_e: float
    p_h: float
    r_target: float = 0.0

    @property
    def total(self) -> float:
        return self.r_p + self.r_e - self.p_h + self.r_target

    def as_info(self) -> dict[str, float]:
        return {"r_p": self.r_p, "r_e": self.r_e, "p_h": self.p_h, "r_target": self.r_target,
                "reward": self.total}


def path_reward(params: RewardParams, d_p_next_m):
    """r_p of eq. 10 (plus the narrow precision kernel when c_p_fine > 0) for one |d_p| or an array of them."""
    d = np.abs(np.asarray(d_p_next_m, dtype=float))
    r = np.where(d < params.d1_m, params.c_p,
                 np.where(d <= params.d2_m, params.c_p * np.exp((params.d1_m - d) / params.decay_m), 0.0))
    if params.c_p_fine > 0:
        r = r + params.c_p_fine * np.exp(-d / params.decay_fine_m)
    return float(r) if r.ndim == 0 else r


def reward_terms_batch(params: RewardParams, d_p_next_m, d_e_m, d_e_next_m, head_cmd_rad, head_cmd_next_rad,
                       step_s: float = 0.1, reached=False) -> dict[str, np.ndarray]:
    """Every term for N robots at once (arrays [N]); `reward` is their sum. The progress d_e − d_e′ is the
    goal rule's (path followed within the join band), so before the join neither r_e nor the speed-gated r_p
    pays: the way to earn is to join the path, then follow it."""
    progress = np.asarray(d_e_m, dtype=float) - np.asarray(d_e_next_m, dtype=float)
    r_p = path_reward(params, np.asarray(d_p_next_m, dtype=float))
    if params.r_p_full_speed_m_s > 0:  # no pay for standing on the path: the loophole of eq. 10
        r_p = r_p * np.clip(progress / (params.r_p_full_speed_m_s * step_s), 0.0, 1.0)
    swing = np.abs(np.asarray(head_cmd_next_rad, dtype=float) - np.asarray(head_cmd_rad, dtype=float))
    shape = progress.shape  # r_p of a scalar kernel and a scalar `reached` broadcast to every robot
    terms = {"r_p": np.broadcast_to(r_p, shape).astype(float), "r_e": params.c_e * progress,
             "p_h": np.where(swing >= params.phi_star_rad, params.c_h, 0.0),
             "r_target": np.broadcast_to(np.where(reached, params.c_target, 0.0), shape).astype(float)}
    terms["reward"] = terms["r_p"] + terms["r_e"] - terms["p_h"] + terms["r_target"]
    return terms


def reward_terms(
    params: RewardParams,
    d_p_next_m: float,
    d_e_m: float,
    d_e_next_m: float,
    head_cmd_rad: float,
    head_cmd_next_rad: float,
    step_s: float = 0.1,
    reached: bool = False,
) -> RewardTerms:
    """One robot's terms: `reward_terms_batch` for N = 1."""
    t = reward_terms_batch(params, np.array([d_p_next_m]), np.array([d_e_m]), np.array([d_e_next_m]),
                           np.array([head_cmd_rad]), np.array([head_cmd_next_rad]), step_s, np.array([reached]))
    return RewardTerms(float(t["r_p"][0]), float(t["r_e"][0]), float(t["p_h"][0]), float(t["r_target"][0]))

"""The lateral-undulation gait (paper eq. 7), written once for the robot, the simulator and training.

    φ_i(t) = α sin(ωt + (i−1)δ) + φ_o,   i = 1…n   (joint 1 is nearest the head)

Sign convention (docs/conventions.md): a positive joint angle turns the module behind the joint clockwise
relative to the module in front of it, i.e. the head points to the *left* of the body behind it. A constant
positive offset φ_o therefore bends the body into a counter-clockwise arc and the robot turns left (+yaw).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike

from firmware_py.schema import spec


@dataclass(frozen=True)
class GaitParams:
    """The config's `gait` section; the joint limit and count are the robot's, copied in by the loader."""

    amplitude_rad: float = spec(0.0, 1.5)  # α
    frequency_hz: float = spec(0.05, 5.0)  # ω = 2π·frequency_hz
    phase_lag_rad: float = spec(-3.15, 3.15)  # δ, phase step from one joint to the next (towards the tail)
    offset_limit_rad: float = spec(0.0, 1.0)  # |φ_o| is clipped to this
    # every joint command is clipped to ±this (mechanical limit with margin)
    joint_limit_rad: float = spec(copied_from="robot.joint_limit_rad")
    n_joints: int = spec(default=8, copied_from="robot.n_joints")

    @cached_property
    def omega_rad_s(self) -> float:
        return 2.0 * math.pi * self.frequency_hz

    @cached_property
    def phases_rad(self) -> np.ndarray:
        """(i−1)·δ for i = 1…n, computed once (the gait runs at the servo rate in the training loop)."""
        return np.arange(self.n_joints) * self.phase_lag_rad

    @property
    def period_s(self) -> float:
        return 1.0 / self.frequency_hz


def gait_angles(params: GaitParams, t_s: float, offset_rad: float, amplitude_scale: float = 1.0) -> np.ndarray:
    """Joint commands (rad, shape [n_joints]) at time t_s for gait offset φ_o.

    `amplitude_scale` in [0, 1] lets the daemon slow the gait (e.g. ageing localisation) without a second
    formula; 0 gives the straight body plus offset. `t_s` (and `amplitude_scale`) may also be arrays of k
    instants, giving shape [k, n_joints]. This is `gait_angles_batch` for one robot.
    """
    lim = params.offset_limit_rad
    offset = min(lim, max(-lim, float(offset_rad)))
    return gait_angles_batch(params, t_s, offset, amplitude_scale)


def gait_angles_batch(params: GaitParams, t_s: ArrayLike, offset_rad: ArrayLike,
                      amplitude_scale: ArrayLike = 1.0) -> np.ndarray:
    """Eq. 7 for any array shape S of instants: t_s, offset_rad (clipped to ±offset_limit_rad) and
    amplitude_scale broadcast to S, the result is S + (n_joints,). The batched environment computes N robots ×
    k ticks in one call ([N, k] times, [N, 1] offsets); `gait_angles` is the one-robot form."""
    lim = params.offset_limit_rad
    offset = np.minimum(np.maximum(np.asarray(offset_rad, dtype=float), -lim), lim)
    t = np.asarray(t_s, dtype=float)
    phi = np.sin(params.phases_rad + params.omega_rad_s * t[..., None])
    phi *= np.asarray(amplitude_scale, dtype=float)[..., None] * params.amplitude_rad
    phi += offset[..., None]
    jl = params.joint_limit_rad
    return np.minimum(np.maximum(phi, -jl, out=phi), jl, out=phi)  # ufuncs: np.clip costs 4× more here


def clip_joint_angles(params: GaitParams, angles_rad: np.ndarray) -> np.ndarray:
    """Joint limits for commands that do not come from the gait (end-to-end policies)."""
    return np.clip(np.asarray(angles_rad, dtype=float), -params.joint_limit_rad, params.joint_limit_rad)


def link_yaws(head_yaw_rad: ArrayLike, joint_angles_rad: np.ndarray) -> np.ndarray:
    """World yaw of each of the n+1 modules, head first, from the head's yaw and the joint angles.

    With the convention above, module k+1 has yaw(module k) − φ_k. Batched: head_yaw_rad [N] and
    joint_angles_rad [N, n] give [N, n+1].
    """
    q = np.asarray(joint_angles_rad, dtype=float)
    head = np.asarray(head_yaw_rad, dtype=float)[..., None]
    zero = np.zeros(q.shape[:-1] + (1,))
    return head - np.concatenate([zero, np.cumsum(q, axis=-1)], axis=-1)


def mean_link_yaw(head_yaw_rad: ArrayLike, joint_angles_rad: np.ndarray) -> float | np.ndarray:
    """θ̄, the mean of the module yaws: the robot's heading for line-of-sight guidance and the observation.
    A float for one robot, an [N] array for head_yaw_rad [N] and joint_angles_rad [N, n]."""
    theta = np.mean(link_yaws(head_yaw_rad, joint_angles_rad), axis=-1)
    return float(theta) if np.ndim(theta) == 0 else theta


def start_ramp(params: GaitParams, t_since_start_s: float | np.ndarray) -> float | np.ndarray:
    """Amplitude scale 0→1 over one gait period after the gait starts, so no joint jumps from straight into
    the wave. The daemon and the training environments both use it, so the policy sees the same start.
    An array of times gives an array of scales."""
    if np.ndim(t_since_start_s) == 0:
        return min(1.0, max(0.0, t_since_start_s / params.period_s))
    return np.clip(np.asarray(t_since_start_s, dtype=float) / params.period_s, 0.0, 1.0)

"""Line-of-sight path following (Liljebäck et al. 2011), the model-based baseline.

    θ_ref = ψ_path − arctan(e/Δ)                    (e = d_p, + left of the path; Δ the look-ahead)
    φ_o   = sat(−k_p·(θ̄ − θ_ref) − k_d·(dθ̄/dt − dθ_ref/dt))

θ̄ is the mean link yaw, computed from the head yaw and the joint commands (firmware_py.gait). Taking θ_ref
relative to the path tangent ψ_path at the closest point makes the law work on curves as well as lines.

Beyond the textbook law: with the heading error near ±π (the robot facing backwards) its sign flips with the
gait's own sway, and the law dithers between full left and full right instead of turning round (measured:
started backwards on a line, LOS drifted 2.8 m the wrong way along it until it left the track). Above
`commit_turn_rad` of error it keeps turning the way it last turned, at full offset.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from firmware_py.angles import wrap_angle
from firmware_py.controllers.base import ControlInput, Controller, ControlOutput
from firmware_py.gait import mean_link_yaw
from firmware_py.schema import spec


@dataclass(frozen=True)
class LosParams:
    """The config's `controller.los` section; the offset limit is the gait's, copied in by the loader."""

    lookahead_m: float = spec(0.05, 10.0)  # Δ, about one body length
    kp: float = spec(0.0, 20.0)
    kd_s: float = spec(0.0, 20.0)
    offset_limit_rad: float = spec(copied_from="gait.offset_limit_rad")
    # |error| above this: keep turning the way it last turned (≈ 137°)
    commit_turn_rad: float = spec(1.6, 3.1416, default=2.4)


class LosBatch:
    """The law for N robots at once, with each robot's state (the previous step for the derivative, the sign of
    its last turn for the committed turn) in arrays [N]: the environments' form (per-robot state, updated only
    for the rows asked for). `LineOfSight` is this for one robot."""

    def __init__(self, params: LosParams, n: int):
        self.params, self.n = params, n
        self.prev_t_s, self.prev_theta_bar, self.prev_theta_ref = np.zeros(n), np.zeros(n), np.zeros(n)
        self.has_prev = np.zeros(n, dtype=bool)
        self.turn_sign = np.zeros(n)  # sign of the last nonzero offset: + left

    def reset(self, rows=None) -> None:
        rows = slice(None) if rows is None else rows
        self.has_prev[rows], self.turn_sign[rows] = False, 0.0

    def act(self, rows, t_s, d_p_m, tangent_yaw_rad, head_yaw_rad, joint_cmd_rad) -> np.ndarray:
        """φ_o [K] of the robots `rows` (an index array, K of them) from their time, path state, head yaw and
        last joint commands [K, 8]; their state moves on one step."""
        p, rows = self.params, np.asarray(rows)
        t = np.asarray(t_s, dtype=float)
        theta_ref = np.asarray(tangent_yaw_rad, dtype=float) - np.arctan2(np.asarray(d_p_m, dtype=float), p.lookahead_m)
        theta_bar = np.asarray(mean_link_yaw(np.asarray(head_yaw_rad, dtype=float), np.asarray(joint_cmd_rad)))
        error = wrap_angle(theta_bar - theta_ref)
        dt = t - self.prev_t_s[rows]
        with_rate = self.has_prev[rows] & (dt > 0)
        rate = np.where(with_rate, (wrap_angle(theta_bar - self.prev_theta_bar[rows])
                                    - wrap_angle(theta_ref - self.prev_theta_ref[rows])) / np.where(with_rate, dt, 1.0), 0.0)
        self.prev_t_s[rows], self.prev_theta_bar[rows], self.prev_theta_ref[rows] = t, theta_bar, theta_ref
        self.has_prev[rows] = True
        sign = self.turn_sign[rows]
        committed = np.where(sign != 0.0, sign, -np.copysign(1.0, error)) * p.offset_limit_rad
        offset = np.where(np.abs(error) > p.commit_turn_rad, committed, -p.kp * error - p.kd_s * rate)
        self.turn_sign[rows] = np.where(offset != 0.0, np.copysign(1.0, offset), sign)
        return np.clip(offset, -p.offset_limit_rad, p.offset_limit_rad)


class LineOfSight(Controller):
    name = "los"

    def __init__(self, params: LosParams):
        self.params = params
        self._batch = LosBatch(params, 1)

    def reset(self) -> None:
        self._batch.reset()

    def act(self, inp: ControlInput) -> ControlOutput:
        offset = self._batch.act(np.array([0]), np.array([inp.t_s]), np.array([inp.path.d_p_m]),
                                 np.array([inp.path.tangent_yaw_rad]), np.array([inp.head_yaw_rad]),
                                 np.asarray(inp.joint_cmd_rad, dtype=float)[None, :])
        return ControlOutput(gait_offset_rad=float(offset[0]))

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

import math
from dataclasses import dataclass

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


class LineOfSight(Controller):
    name = "los"

    def __init__(self, params: LosParams):
        self.params = params
        self.reset()

    def reset(self) -> None:
        self._prev: tuple[float, float, float] | None = None  # (t, θ̄, θ_ref)
        self._turn_sign = 0.0  # sign of the last nonzero offset: + left

    def act(self, inp: ControlInput) -> ControlOutput:
        p = self.params
        theta_ref = inp.path.tangent_yaw_rad - math.atan2(inp.path.d_p_m, p.lookahead_m)
        theta_bar = mean_link_yaw(inp.head_yaw_rad, inp.joint_cmd_rad)
        error = wrap_angle(theta_bar - theta_ref)
        rate = 0.0
        if self._prev is not None and inp.t_s > self._prev[0]:
            dt = inp.t_s - self._prev[0]
            rate = (wrap_angle(theta_bar - self._prev[1]) - wrap_angle(theta_ref - self._prev[2])) / dt
        self._prev = (inp.t_s, theta_bar, theta_ref)
        if abs(error) > p.commit_turn_rad:
            offset = (self._turn_sign or -math.copysign(1.0, error)) * p.offset_limit_rad
        else:
            offset = -p.kp * error - p.kd_s * rate
        if offset:
            self._turn_sign = math.copysign(1.0, offset)
        return ControlOutput(gait_offset_rad=max(-p.offset_limit_rad, min(p.offset_limit_rad, offset)))

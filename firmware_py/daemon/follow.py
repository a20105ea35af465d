"""What the FOLLOW state runs on: the path task (where the head is along the path, the target point), the
controller's latest output, and the gait's clock since following began (the gait is a function of it)."""
from __future__ import annotations

import numpy as np

from firmware_py.config import Config
from firmware_py.controllers.base import ControlInput, Controller, ControlOutput
from firmware_py.controllers.los import LineOfSight
from firmware_py.daemon.head_track import STILL, GaitInput
from firmware_py.gait import start_ramp
from firmware_py.observation import build_observation, layout, tangent_ahead
from firmware_py.path_tracker import PathState, PathTracker
from firmware_py.paths import parse_path


class PathFollower:
    def __init__(self, cfg: Config):
        self.cfg, self.gait = cfg, cfg.gait
        self.ticks_per_policy = cfg.ticks_per_policy_step
        self.tracker = PathTracker(parse_path(cfg.task.path), cfg.task.target_distance_m, cfg.task.join_band_m)
        self.started = False  # the task starts where the robot first knows where it is
        self.output = ControlOutput(gait_offset_rad=0.0)
        self.path_state: PathState | None = None
        self.t0_s, self.tick0 = 0.0, 0
        # the daemon's own LOS on its own estimate: the φ_LOS feature of a residual policy's observation
        self.los = LineOfSight(cfg.controller.los) if cfg.controller.los is not None else None

    def start(self, t_s: float, tick: int, head_xy_m: np.ndarray, controller: Controller) -> None:
        """(Re)enter FOLLOW: the gait's clock restarts, the task only the first time."""
        if not self.started:
            self.tracker.reset(np.asarray(head_xy_m, dtype=float))
            self.started = True
        controller.reset()
        if self.los is not None:
            self.los.reset()
        self.t0_s, self.tick0 = t_s, tick

    def policy_due(self, tick: int) -> bool:
        """Every policy period, counted from the first FOLLOW tick."""
        return (tick - self.tick0) % self.ticks_per_policy == 0

    def advance(self, head_xy_m: np.ndarray) -> PathState:
        """Move the path task on to the head's position (the policy step's path state)."""
        self.path_state = self.tracker.update(head_xy_m)
        return self.path_state

    def goal_reached(self, head_xy_m: np.ndarray) -> bool:
        """Is the target point reached, by the path state of the last `advance`? Only asks."""
        return self.path_state is not None and self.tracker.reached(head_xy_m, self.path_state,
                                                                    self.cfg.task.goal_tolerance_m)

    def act(self, t_s: float, controller: Controller, head_yaw_rad: float, joint_cmd_rad: np.ndarray) -> None:
        """One policy step: the observation of the path state, the controller's output (checked finite)."""
        ps = self.path_state
        los_rad = 0.0
        if layout(controller.obs_layout).needs_los:
            los_inp = ControlInput(t_s - self.t0_s, np.zeros(0, np.float32), ps, head_yaw_rad, joint_cmd_rad.copy())
            los_rad = self.los.act(los_inp).gait_offset_rad
        obs = build_observation(ps.d_p_m, ps.d_e_m, joint_cmd_rad, self.cfg.observation.d_e_clip_m,
                                controller.obs_layout, head_yaw_rad, ps.tangent_yaw_rad,
                                tangent_ahead(self.tracker.path, ps.s_m), los_rad)
        inp = ControlInput(t_s - self.t0_s, obs, ps, head_yaw_rad, joint_cmd_rad.copy())
        self.output = controller.act(inp).check_finite()

    def joint_command(self, t_s: float, amplitude_scale: float) -> np.ndarray:
        """The gait's joint angles for this instant, ramped in after a start."""
        ramp = start_ramp(self.gait, t_s - self.t0_s)
        return self.output.joint_command(self.gait, t_s - self.t0_s, amplitude_scale * ramp)

    def gait_input(self, t_s: float, amplitude_scale: float) -> GaitInput:
        """What `joint_command` commands at t_s, for the head estimator: the gait's phase, amplitude (ramp and
        slow-down in), frequency and offset; STILL for a controller that sends joint angles (no gait to model)."""
        if self.output.gait_offset_rad is None:
            return STILL
        g, dt = self.gait, t_s - self.t0_s
        offset = float(np.clip(self.output.gait_offset_rad, -g.offset_limit_rad, g.offset_limit_rad))
        return GaitInput(g.omega_rad_s * dt, g.amplitude_rad * amplitude_scale * start_ramp(g, dt), g.frequency_hz, offset)

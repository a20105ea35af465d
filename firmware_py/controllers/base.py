"""The controller interface shared by the robot and the simulator.

A controller runs once per policy period. It sees the observation and the path state and returns either a
gait offset φ_o (hierarchical: the gait equation makes the joint angles) or eight joint angles (end-to-end).
"""
from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from firmware_py.gait import GaitParams, clip_joint_angles, gait_angles
from firmware_py.path_tracker import PathState


class ControllerFault(RuntimeError):
    """The controller produced something unusable (NaN, inf, wrong shape): the daemon goes to safe state."""


@dataclass(frozen=True)
class ControlInput:
    t_s: float
    observation: np.ndarray  # float32, in the controller's `obs_layout` (firmware_py.observation)
    path: PathState
    head_yaw_rad: float
    joint_cmd_rad: np.ndarray  # the commands last sent (φ_{t−1})


@dataclass(frozen=True)
class ControlOutput:
    gait_offset_rad: float | None = None
    joint_angles_rad: np.ndarray | None = None

    def check_finite(self) -> ControlOutput:
        if self.gait_offset_rad is not None:
            values = [self.gait_offset_rad]
        else:
            values = [] if self.joint_angles_rad is None else list(self.joint_angles_rad)
        if not all(math.isfinite(float(v)) for v in values):
            raise ControllerFault(f"controller output is not finite: {values}")
        return self

    def joint_command(self, gait: GaitParams, t_s, amplitude_scale=1.0) -> np.ndarray:
        """The joint angles to send at time t_s: the gait with this offset, or the held joint angles. With an
        array of k times (and scales), one row per instant."""
        if self.joint_angles_rad is not None:
            q = clip_joint_angles(gait, self.joint_angles_rad)
            return q if np.ndim(t_s) == 0 else np.broadcast_to(q, (len(t_s), q.shape[0]))
        return gait_angles(gait, t_s, self.gait_offset_rad or 0.0, amplitude_scale)


class Controller(ABC):
    name: str = "controller"
    obs_layout: str = "paper"  # the observation it reads (a policy: the one its model card names)

    def reset(self) -> None:
        """Forget any internal state (new run or new episode)."""
        return  # a concrete no-op, deliberately not abstract: a stateless controller has nothing to forget

    @abstractmethod
    def act(self, inp: ControlInput) -> ControlOutput: ...

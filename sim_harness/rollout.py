"""Run any firmware_py controller (ONNX policy, LOS, plain gait) in an environment, exactly as the daemon
would call it: same ControlInput, same ControlOutput, once per policy period. Used by tests and evaluation."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from firmware_py.controllers.base import ControlInput, Controller


@dataclass
class Trajectory:
    path: str
    t_s: list = field(default_factory=list)
    xy: list = field(default_factory=list)
    d_p_m: list = field(default_factory=list)
    progress_along_m: list = field(default_factory=list)  # arc length since the start, at each sample
    head_cmd_rad: list = field(default_factory=list)  # φ¹ at each policy step
    offsets_rad: list = field(default_factory=list)
    rewards: list = field(default_factory=list)
    head_yaw_rad: list = field(default_factory=list)  # true head yaw at each sample (like xy)
    p_h: list = field(default_factory=list)  # head-stabilisation penalty of each step
    start: tuple = ()  # (x_m, y_m, yaw_rad) the episode started from
    target_distance_m: float = 0.0
    success: bool = False
    boards_lost: bool = False  # ended because no board was keepable for fix_stop_after_s
    progress_m: float = 0.0

    @property
    def episode_return(self) -> float:
        return float(np.sum(self.rewards))


def controller_view(base, info: dict):
    """The path state and head yaw the daemon would hand the controller: from the modelled estimate when the
    environment builds its observation from it (a camera knob set), else the truth. Without this, a controller
    that reads ControlInput.path (LOS) would steer on the true pose while a policy sees the estimate."""
    batch = getattr(base, "batch", None)
    if batch is not None and getattr(batch, "perturbable", False) and bool(batch.use_estimate[0]):
        return batch.est_track.of(0), float(batch.estimate[0, 2])
    return base.state, info["head_yaw_rad"]


def rollout(env, controller: Controller, seed: int = 0, options: dict | None = None) -> Trajectory:
    base = env.unwrapped
    obs, info = env.reset(seed=seed, options=options)
    controller.reset()
    traj = Trajectory(info["path"], start=tuple(base.task.start), target_distance_m=base.task.target_distance_m)
    traj.t_s.append(0.0)
    traj.head_yaw_rad.append(info["head_yaw_rad"])
    traj.xy.append((info["head_x_m"], info["head_y_m"]))
    traj.d_p_m.append(info["d_p_m"])
    traj.progress_along_m.append(info["progress_m"])
    traj.head_cmd_rad.append(float(base.joint_cmd[0]))
    done = False
    while not done:
        own = obs if controller.obs_layout == base.batch.layout.name else base.observation_for(controller.obs_layout)
        path_state, head_yaw_rad = controller_view(base, info)
        inp = ControlInput(base.t_s, own, path_state, head_yaw_rad, base.joint_cmd.copy())
        out = controller.act(inp).check_finite()
        if base.mode == "hierarchical":
            action = np.array([out.gait_offset_rad], dtype=np.float32)
        else:
            action = np.asarray(out.joint_angles_rad, dtype=np.float32)
        obs, reward, term, trunc, info = env.step(action)
        done = term or trunc
        traj.t_s.append(info["t_s"])
        traj.xy.append((info["head_x_m"], info["head_y_m"]))
        traj.d_p_m.append(info["d_p_m"])
        traj.progress_along_m.append(info["progress_m"])
        traj.head_cmd_rad.append(float(base.joint_cmd[0]))
        traj.offsets_rad.append(out.gait_offset_rad)
        traj.rewards.append(reward)
        traj.head_yaw_rad.append(info["head_yaw_rad"])
        traj.p_h.append(info["p_h"])
    traj.success = bool(info.get("is_success", False))
    traj.boards_lost = bool(info.get("boards_lost", False))
    traj.progress_m = float(info["progress_m"])
    return traj

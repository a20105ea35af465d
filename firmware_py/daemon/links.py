"""The daemon's devices, each behind its link supervisor (firmware_py.devices.supervision) built from the
config's recovery section."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from firmware_py.config import Config
from firmware_py.devices.base import Camera, JointBus, PanAxis
from firmware_py.devices.frame_screen import FrameScreen
from firmware_py.devices.supervision import DeviceHealth, JointBusSupervisor, PanSupervisor, SupervisionSink


@dataclass
class Devices:
    camera: Camera
    pan: PanAxis
    joints: JointBus

    def open_all(self) -> None:
        self.camera.open()
        self.pan.open()
        self.joints.open()

    def send_safe_pose(self, n_joints: int, pan_speed_rad_s: float, log: Any) -> None:
        """Joints straight, pan centred: straight to the drivers (not through the supervisors' backoff), each
        device on its own: the one that failed may be the one we need, and a bug in one driver must not keep
        the other's pose back."""
        for device, send in (("joints", lambda: self.joints.send_angles(np.zeros(n_joints))),
                             ("pan", lambda: self.pan.set_goal(0.0, pan_speed_rad_s))):
            try:
                send()
            except Exception as exc:  # noqa: BLE001 - log and carry on: the other device, then the exit
                log.error("safe_pose_not_sent", device=device, error=f"{type(exc).__name__}: {exc}")

    def close_all(self) -> None:
        for dev in (self.camera, self.pan, self.joints):
            try:
                dev.close()
            # best effort on the way out: a device that fails to close must not stop the others being
            # closed, nor replace the error that brought us here
            except Exception:  # noqa: BLE001, S110
                pass


@dataclass
class Links:
    frames: FrameScreen
    pan: PanSupervisor
    joints: JointBusSupervisor


def supervise(cfg: Config, devices: Devices, sink: SupervisionSink) -> Links:
    rc = cfg.recovery
    pan_health = DeviceHealth("pan", rc.retry_backoff_min_s, rc.retry_backoff_max_s, rc.pan_fault_after_s)
    joint_health = DeviceHealth("joints", rc.retry_backoff_min_s, rc.retry_backoff_max_s, rc.joint_bus_fault_after_s)
    return Links(
        frames=FrameScreen(cfg.devices.camera.fps, rc.frozen_camera_detect, sink),
        pan=PanSupervisor(devices.pan, pan_health, sink),
        joints=JointBusSupervisor(devices.joints, joint_health, sink, rc.joint_heartbeat_s,
                                  cfg.devices.joints.timeout_s),
    )

"""Config → the objects the daemon is made of. The only place that knows which class serves which `kind`."""
from __future__ import annotations

from firmware_py.config import Config, ConfigError
from firmware_py.controllers.base import Controller
from firmware_py.controllers.gait_only import PlainGait
from firmware_py.controllers.los import LineOfSight
from firmware_py.controllers.onnx_policy import OnnxPolicy
from firmware_py.controllers.policy_card import expectation_from
from firmware_py.daemon.links import Devices
from firmware_py.devices.camera_v4l2 import V4l2Camera
from firmware_py.devices.dynamixel import Ax12aPanAxis
from firmware_py.devices.maestro import MaestroJointBus
from firmware_py.localization.localizer import build_localizer as build_localizer_from_files


def policy_expectation(cfg: Config):
    return expectation_from(cfg.gait, cfg.rates.tick_hz, cfg.rates.policy_period_s,
                            cfg.observation.d_e_clip_m, cfg.controller.los)


def build_controller(cfg: Config, kind: str | None = None, policy_file: str | None = None) -> Controller:
    kind = kind or cfg.controller.kind
    if kind == "policy":
        return OnnxPolicy(policy_file or cfg.controller.policy_file, policy_expectation(cfg))
    if kind == "los":
        if cfg.controller.los is None:
            raise ConfigError(f"{cfg.source}: controller.los: missing (needed for the LOS controller)")
        return LineOfSight(cfg.controller.los)
    if kind == "gait":
        return PlainGait(cfg.controller.gait_offset_rad)
    raise ConfigError(f"{cfg.source}: controller.kind: expected one of policy, los, gait, got {kind!r}")


def build_pan(cfg: Config, port: str | None = None):
    p = cfg.devices.pan
    return Ax12aPanAxis(
        port or p.port, baud=p.baud, servo_id=p.id,
        calibration=p,  # devices.pan is a PanCalibration
        min_angle_rad=-cfg.pan.limit_rad, max_angle_rad=cfg.pan.limit_rad, reply_timeout_s=p.timeout_s,
    )


def build_joints(cfg: Config, port: str | None = None):
    j = cfg.devices.joints
    return MaestroJointBus(port or j.port, j.channels, baud=j.baud, reply_timeout_s=j.timeout_s, crc=j.crc)


def build_camera(cfg: Config, clock):
    c = cfg.devices.camera
    if c.kind == "harness":
        raise ConfigError(f"{cfg.source}: devices.camera.kind: 'harness' exists only under "
                          "`python -m sim_harness run`; use v4l2 on the robot")
    device = int(c.device) if c.device.isdigit() else c.device  # an index or a /dev/video path
    return V4l2Camera(device, width=c.width, height=c.height, fps=c.fps, fourcc=c.fourcc, clock=clock)


def build_devices(cfg: Config, clock, camera=None, pan_port: str | None = None,
                  joints_port: str | None = None) -> Devices:
    """Real drivers for every device; the harness passes its camera and the twins' pty paths."""
    return Devices(
        camera=camera if camera is not None else build_camera(cfg, clock),
        pan=build_pan(cfg, pan_port),
        joints=build_joints(cfg, joints_port),
    )


def build_localizer(cfg: Config):
    loc = cfg.localization
    return build_localizer_from_files(loc.intrinsics_file, loc.marker_map_file,
                                      cfg.robot.camera_ahead_of_pan_axis_m, cfg.robot.camera_height_m,
                                      cfg.pan.limit_rad, loc.decimate, loc.roi_tracking, cfg.pan.aim,
                                      loc.estimator)

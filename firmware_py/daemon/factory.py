"""Config → the objects the daemon is made of. The only place that knows which class serves which `kind`."""
from __future__ import annotations

from collections.abc import Callable
from typing import Any

from firmware_py.config import Config, ConfigError
from firmware_py.controllers.base import Controller
from firmware_py.controllers.gait_only import PlainGait
from firmware_py.controllers.los import LineOfSight
from firmware_py.controllers.onnx_policy import OnnxPolicy
from firmware_py.controllers.policy_card import Expectation, expectation_from
from firmware_py.daemon.links import Devices
from firmware_py.devices.base import Camera
from firmware_py.devices.camera_v4l2 import V4l2Camera
from firmware_py.devices.dynamixel import Ax12aPanAxis
from firmware_py.devices.maestro import MaestroJointBus
from firmware_py.devices.realsense import RealsenseCamera
from firmware_py.localization.localizer import Localizer
from firmware_py.localization.localizer import build_localizer as build_localizer_from_files
from firmware_py.localization.worker import LocalizationWorker


def policy_expectation(cfg: Config) -> Expectation:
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


def build_pan(cfg: Config, port: str | None = None) -> Ax12aPanAxis:
    p = cfg.devices.pan
    return Ax12aPanAxis(
        port or p.port, baud=p.baud, servo_id=p.id,
        calibration=p,  # devices.pan is a PanCalibration
        min_angle_rad=-cfg.pan.limit_rad, max_angle_rad=cfg.pan.limit_rad, reply_timeout_s=p.timeout_s,
    )


def build_joints(cfg: Config, port: str | None = None) -> MaestroJointBus:
    j = cfg.devices.joints
    return MaestroJointBus(port or j.port, j.channels, baud=j.baud, reply_timeout_s=j.timeout_s, crc=j.crc)


def build_camera(cfg: Config, clock: Callable[[], float], **realsense_seams: Any) -> Camera:
    """The configured camera's driver. `realsense_seams` (the harness's software device): `devices=`, where the
    driver finds cameras, and `system_clock=`, the clock librealsense's global timestamps are on. Either driver
    reconnects with the config's recovery.retry_backoff_* (as the servo links do)."""
    c, rc = cfg.devices.camera, cfg.recovery
    if c.kind == "harness":
        raise ConfigError(f"{cfg.source}: devices.camera.kind: 'harness' exists only under "
                          "`python -m sim_harness run`; use realsense or v4l2 on the robot")
    if c.kind == "realsense":
        return RealsenseCamera(c.device, width=c.width, height=c.height, fps=c.fps, exposure_ms=c.exposure_ms,
                               gain=c.gain, gyro_hz=c.gyro_hz, clock=clock, silence_timeout_s=c.timeout_s,
                               reconnect_backoff_s=(rc.retry_backoff_min_s, rc.retry_backoff_max_s),
                               **realsense_seams)
    device = int(c.device) if c.device.isdigit() else c.device  # an index or a /dev/video path
    return V4l2Camera(device, width=c.width, height=c.height, fps=c.fps, fourcc=c.fourcc, clock=clock,
                      reconnect_backoff_s=(rc.retry_backoff_min_s, rc.retry_backoff_max_s))


def build_devices(cfg: Config, clock: Callable[[], float], camera: Camera | None = None, pan_port: str | None = None,
                  joints_port: str | None = None) -> Devices:
    """Real drivers for every device; the harness passes its camera and the twins' pty paths."""
    return Devices(
        camera=camera if camera is not None else build_camera(cfg, clock),
        pan=build_pan(cfg, pan_port),
        joints=build_joints(cfg, joints_port),
    )


def build_localizer(cfg: Config) -> Localizer:
    """The localiser itself (detector, estimator, the pan's owner): inline in the loop, or inside the worker."""
    loc = cfg.localization
    return build_localizer_from_files(loc.intrinsics_file, loc.marker_map_file,
                                      cfg.robot.camera_ahead_of_pan_axis_m, cfg.robot.camera_height_m,
                                      cfg.pan.limit_rad, loc.decimate, loc.roi_tracking, cfg.pan.aim,
                                      loc.estimator, loc.detector_threads)


def build_localisation(cfg: Config, clock_now, compute_scale: float = 1.0) -> Localizer | LocalizationWorker:
    """What the daemon localises with: the worker beside the tick (`localization.worker: thread`, on
    localization.worker_cpus, its stages stretched `compute_scale`×) or the localiser inline."""
    localizer = build_localizer(cfg)
    if cfg.localization.worker == "inline":
        return localizer
    return LocalizationWorker(localizer, clock_now, compute_scale, cfg.localization.worker_cpus)

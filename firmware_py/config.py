"""One YAML schema for the robot and the harness, loaded into typed objects and validated at start-up.

A section that a domain module consumes *is* that module's dataclass (gait: firmware_py.gait.GaitParams,
reward: RewardParams, controller.los: LosParams, localization.estimator: EstimatorTuning,
devices.joints.channels: JointCalibration, devices.pan: a PanCalibration with the link settings); the
sections only the daemon reads are declared here, and the rules across sections. Every field's range and
choices are its `firmware_py.schema.spec` metadata, which the generic loader (firmware_py.config_loader) checks.

The sections only the harness and the training environments read (`sim`, `harness`) are not the robot's: they
are declared in sim_harness/config.py, which adds them to the schema when sim_harness is imported
(`extend_schema`). Without it, a config that holds them is refused (an unknown key); the robot's configs do not.

Every error is one line naming the file, the key and what was expected (ConfigError); the CLI prints it and
exits with code 2. Every relative path in a config (the schema's path fields: `spec(relpath=True)` or
`spec(file=True)`) is relative to the folder of the file that names it.

A config may hold only what it changes over another: `extends: PATH` (relative to its folder) names the base,
whose keys it overlays, a mapping merged key by key, anything else (a value, a list) replaced. The harness's
config is robot.yaml's with the device endpoints and the harness's own sections (sim_harness/configs/
harness.yaml). The merged mapping goes through the one validation, and so does a config changed in code
(`with_changes`).
"""
from __future__ import annotations

import dataclasses
import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Self

from firmware_py.config_loader import ConfigError, SchemaLoader, as_dict, expand, read_tree
from firmware_py.controllers.los import LosParams
from firmware_py.devices.dynamixel.pan_mount import PanCalibration
from firmware_py.devices.maestro.channels import JointCalibration
from firmware_py.gait import GaitParams
from firmware_py.localization.estimator import EstimatorTuning
from firmware_py.paths import PathSpecError, parse_path
from firmware_py.reward import RewardParams
from firmware_py.schema import FieldError
from firmware_py.schema import spec as _f
from firmware_py.telemetry.live import LIVE_ADDRESS_FORMAT, parse_live_address


@dataclass(frozen=True, kw_only=True)
class RobotCfg:
    n_joints: int = _f(8, 8)
    # the MuJoCo model is built with these (sim_harness.model.build_model): joint to joint, and each
    # module's whole mass (head: body, pan servo and camera; the others: body and wheels)
    module_length_m: float = _f(0.1, 0.5)  # the body boxes are 0.09 m long
    module_mass_kg: float = _f(0.25, 5.0)  # the head module's servo, camera and wheels alone are 0.22 kg
    joint_limit_rad: float = _f(0.1, 1.6)  # commands are clipped to ±this
    camera_ahead_of_pan_axis_m: float = _f(-0.2, 0.2)  # optical centre ahead of the pan axis
    camera_height_m: float = _f(0.0, 1.0)


@dataclass(frozen=True, kw_only=True)
class RatesCfg:
    tick_hz: float = _f(1.0, 1000.0)  # control loop and servo stream rate
    policy_period_s: float = _f(0.005, 5.0)  # a whole number of ticks
    physics_step_s: float = _f(1e-4, 0.05)  # harness and training only
    # the last stretch before each tick is waited out polling the clock (TickPacer): a sleeping thread wakes
    # late now and then — on this VM under load p99 1.8 ms for a process doing nothing else
    tick_spin_ms: float = _f(0.0, 10.0, default=0.0)
    # mlockall at start-up: no page of the loop's process is paged out and faulted back in mid-tick (a soak
    # here stalled ~100 ms every 120 s, the period of this VM's proactive reclaim); needs LimitMEMLOCK or root
    lock_memory: bool = _f(default=False)
    # the cores the loop's thread may run on ([]: any); systemd's CPUAffinity must include them (docs/operations.md)
    loop_cpus: list[int] = _f(0, 1023, default=[])
    # the GIL's switch interval (sys.setswitchinterval): a tick waits up to this for the localisation worker's
    # Python to hand the GIL back (docs/performance.md, "The GIL")
    gil_switch_ms: float = _f(0.1, 10.0, default=5.0)


@dataclass(frozen=True, kw_only=True)
class LocalizationCfg:
    intrinsics_file: str = _f(file=True)
    marker_map_file: str = _f(file=True)
    decimate: float = _f(1.0, 4.0)  # AprilTag quad decimation
    roi_tracking: bool = _f(default=True)  # search around the last marker first, full frame on a miss
    fix_slow_after_s: float = _f(0.0, 60.0)  # no fix for this long: slow the gait
    fix_stop_after_s: float = _f(0.0, 120.0)  # no fix for this long: stop safely
    slow_amplitude_scale: float = _f(0.0, 1.0)
    # detection and the pose beside the tick on a thread (firmware_py/localization/worker.py), or in the tick
    worker: str = _f(choices=("thread", "inline"), default="thread")
    worker_cpus: list[int] = _f(0, 1023, default=[])  # the cores the worker may use ([]: any); see loop_cpus
    detector_threads: int = _f(1, 16, default=1)  # pupil-apriltags' own threads (nthreads), on the worker's cores
    # the camera's gyro in the head estimate (firmware_py/daemon/head_track.py): kalman | complementary | off
    # (ignored); a camera without an IMU gives no samples and the yaw comes from the gait model either way
    gyro_filter: str = _f(choices=("kalman", "complementary", "off"), default="kalman")
    estimator: EstimatorTuning = field(default_factory=EstimatorTuning)  # the pose solver's and pan aim's tuning


@dataclass(frozen=True, kw_only=True)
class PanCfg:
    limit_rad: float = _f(0.0, 2.4435)  # AX-12A used within ±140°
    speed_rad_s: float = _f(0.1, 12.0)
    acquire_sweep_rad_s: float = _f(0.05, 6.0)
    aim: str = _f(choices=("marker", "square"), default="marker")  # look at the board, or square to it (paper)


@dataclass(frozen=True, kw_only=True)
class ControllerCfg:
    kind: str = _f(choices=("policy", "los", "gait"))
    policy_file: str = _f(relpath=True, default="")  # must exist when kind is policy
    los: LosParams = None  # type: ignore[assignment]
    gait_offset_rad: float = _f(-1.0, 1.0, default=0.0)  # the plain gait's constant offset


@dataclass(frozen=True, kw_only=True)
class TaskCfg:
    path: str = _f()  # e.g. line:y=0.8, sine:a=0.6,w=2.5,phi=-0.4, circle:r=2.2
    # arc length from the start's closest point to the target; up to 100 km: a soak or a replay run drives on a
    # target it never reaches (sim_harness/soak.py, sim_harness/localization_vs_baseline.py)
    target_distance_m: float = _f(0.1, 100_000.0)
    goal_tolerance_m: float = _f(0.0, 5.0)
    # the goal rule (firmware_py/paths.py): the robot joins the path within this of it, and only path followed
    # within it counts towards the target distance
    join_band_m: float = _f(0.02, 2.0, default=0.2)


@dataclass(frozen=True, kw_only=True)
class ObservationCfg:
    d_e_clip_m: float = _f(0.1, 100.0)
    layout: str = _f(choices=("paper", "heading_preview", "residual_los"), default="paper")  # what the envs train with


@dataclass(frozen=True, kw_only=True)
class StartupCfg:
    straighten_time_s: float = _f(0.0, 30.0)
    acquire_timeout_s: float = _f(0.0, 600.0)


@dataclass(frozen=True, kw_only=True)
class CameraDevCfg:
    # realsense: the D435i through librealsense (the optional extra `realsense`: exposure, hardware stamps,
    # gyro); v4l2: any UVC camera through OpenCV; harness: the simulated camera (`sim_harness run` only)
    kind: str = _f(choices=("v4l2", "realsense", "harness"))
    device: str = _f(default="")  # v4l2: /dev/videoN or an index; realsense: the serial number, "" = the first
    width: int = _f(16, 4096)
    height: int = _f(16, 4096)
    fps: float = _f(1.0, 120.0)
    fourcc: str = _f(default="YUYV")  # v4l2 only
    timeout_s: float = _f(0.01, 10.0)  # realsense: no frame for this long = unplugged, reopened
    # realsense only: manual exposure and gain (auto exposure off: a swinging head needs a short, fixed one)
    exposure_ms: float = _f(0.1, 100.0, default=5.0)  # ≤ the frame period; docs/localization.md
    gain: float = _f(0.0, 128.0, default=64.0)  # the colour sensor's gain option (D435i: 0..128)
    gyro_hz: int = _f(choices=(0, 200, 400), default=200)  # the gyro stream's rate; 0 = no gyro


@dataclass(frozen=True, kw_only=True)
class PanDevCfg(PanCalibration):
    """The pan servo's link, plus its mounting (zero_ticks, direction: PanCalibration's fields), so the
    section is the calibration the driver and the twin take."""

    kind: str = _f(choices=("ax12",))
    port: str = _f()  # serial device; "twin" in a harness config (the harness puts its pty here)
    baud: int = _f(9600, 3_000_000)
    id: int = _f(0, 253)
    timeout_s: float = _f(0.001, 5.0)


@dataclass(frozen=True, kw_only=True)
class JointBusDevCfg:
    kind: str = _f(choices=("maestro",))
    port: str = _f()
    baud: int = _f(1200, 3_000_000)
    timeout_s: float = _f(0.001, 5.0)
    crc: bool = _f(default=False)  # CRC-7 byte on every command; must match the board's "Enable CRC"
    channels: list[JointCalibration] = _f()


@dataclass(frozen=True, kw_only=True)
class DevicesCfg:
    camera: CameraDevCfg = None  # type: ignore[assignment]
    pan: PanDevCfg = None  # type: ignore[assignment]
    joints: JointBusDevCfg = None  # type: ignore[assignment]


@dataclass(frozen=True, kw_only=True)
class LoggingCfg:
    run_root_dir: str = _f(relpath=True)  # relative: from the config file's folder
    keep_runs: int = _f(1, 100000)
    max_total_mb: float = _f(1.0, 1e7)  # every run's files together, camera frames included
    flush_period_s: float = _f(0.01, 1.0)
    # live view over the Foxglove WebSocket protocol: "HOST:PORT" ("" = off, ":PORT" = loopback); any address
    # but loopback lets anyone on that network watch the run (docs/operations.md)
    live: str = _f(default="")
    camera_every_n: int = _f(0, 100000, default=0)  # every N-th camera frame to /camera as JPEG; 0 = off
    camera_ring_s: float = _f(0.0, 30.0, default=2.0)  # frames kept in memory, written when the fix is lost
    camera_jpeg_quality: int = _f(10, 100, default=80)  # of the recorded frames (disk: docs/operations.md)

    def __post_init__(self) -> None:
        if self.live:
            try:
                parse_live_address(self.live)
            except ValueError:
                raise FieldError("live", LIVE_ADDRESS_FORMAT, self.live) from None


@dataclass(frozen=True, kw_only=True)
class RecoveryCfg:
    """What the daemon does about device and loop faults (docs/faults.md has the whole matrix)."""

    retry_backoff_min_s: float = _f(0.01, 10.0, default=0.1)  # first retry of a failed device after this
    retry_backoff_max_s: float = _f(0.01, 60.0, default=1.0)  # doubling up to this
    pan_fault_after_s: float = _f(0.0, 60.0, default=1.0)  # pan axis failing this long: stop safely
    joint_bus_fault_after_s: float = _f(0.0, 60.0, default=1.5)  # joint bus lost this long: stop safely
    joint_heartbeat_s: float = _f(0.02, 10.0, default=0.2)  # Get Errors this often (link check)
    overrun_fault_after_s: float = _f(0.0, 60.0, default=1.0)  # every tick late this long: stop safely
    frozen_camera_detect: bool = _f(default=True)  # identical consecutive frames are no new frame


@dataclass(frozen=True, kw_only=True)
class Config:
    robot: RobotCfg
    gait: GaitParams
    rates: RatesCfg
    localization: LocalizationCfg
    pan: PanCfg
    controller: ControllerCfg
    task: TaskCfg
    observation: ObservationCfg
    reward: RewardParams
    startup: StartupCfg
    devices: DevicesCfg
    logging: LoggingCfg
    recovery: RecoveryCfg = field(default_factory=RecoveryCfg)
    source: str = field(default="", metadata={"not_a_key": True})  # the file it came from

    @property
    def ticks_per_policy_step(self) -> int:
        return round(self.rates.policy_period_s * self.rates.tick_hz)

    def replace(self, **sections: object) -> Self:
        return dataclasses.replace(self, **sections)  # type: ignore[arg-type]  # the names are checked at run time




# The rules across sections a package adds, run after the robot's own (sim_harness.config's `sim` and `harness`).
SectionCheck = Callable[[Any, SchemaLoader], None]


@dataclass
class _Schema:
    root: type[Config] = Config
    checks: tuple[SectionCheck, ...] = ()


_schema = _Schema()


def extend_schema(root: type[Config], check: SectionCheck) -> None:
    """Sections the robot's package does not know (sim_harness's `sim` and `harness`, declared in sim_harness/
    config.py): `root`, a subclass of Config with them as fields, is what every config loads into from then on,
    and `check(cfg, loader)` runs after the robot's own rules (it reports through `loader.fail`). Calling it
    again with the same root does nothing. Without it a config holding those sections is refused (unknown key)."""
    if root is _schema.root:
        return
    if not issubclass(root, _schema.root):
        raise TypeError(f"{root.__name__} must extend {_schema.root.__name__}, the config schema so far")
    _schema.root, _schema.checks = root, (*_schema.checks, check)


def schema_root() -> type[Config]:
    """The dataclass a config loads into: Config, or the subclass a package registered (extend_schema)."""
    return _schema.root


def _cross_checks(cfg: Config, ld: SchemaLoader) -> None:
    _check_rates_task_controller(cfg, ld)
    _check_ordered_limits(cfg, ld)
    if len(cfg.devices.joints.channels) != cfg.robot.n_joints:
        ld.fail("devices.joints.channels", f"{cfg.robot.n_joints} channels, one per joint",
                f"{len(cfg.devices.joints.channels)} channels")
    for check in _schema.checks:
        check(cfg, ld)


def _check_rates_task_controller(cfg: Config, ld: SchemaLoader) -> None:
    ticks = cfg.rates.policy_period_s * cfg.rates.tick_hz
    if abs(ticks - round(ticks)) > 1e-6 or round(ticks) < 1:
        ld.fail("rates.policy_period_s", f"a whole number of ticks at {cfg.rates.tick_hz} Hz", cfg.rates.policy_period_s)
    try:
        parse_path(cfg.task.path)
    except PathSpecError as exc:
        raise ConfigError(f"{ld.label}: task.path: {exc}") from None
    if cfg.controller.kind == "policy" and ld.require_files and not os.path.isfile(cfg.controller.policy_file or ""):
        raise ConfigError(f"{ld.label}: controller.policy_file: file not found: {cfg.controller.policy_file!r}"
                          " (needed when controller.kind is policy)")
    if cfg.controller.kind == "los" and cfg.controller.los is None:
        raise ConfigError(f"{ld.label}: controller.los: missing (expected lookahead_m, kp, kd_s)")


def _check_ordered_limits(cfg: Config, ld: SchemaLoader) -> None:
    """Pairs of limits in their order, and the camera's exposure within its frame."""
    if cfg.reward.d2_m < cfg.reward.d1_m:
        ld.fail("reward.d2_m", f"≥ reward.d1_m = {cfg.reward.d1_m}", cfg.reward.d2_m)
    _check_camera(cfg.devices.camera, ld)
    if cfg.recovery.retry_backoff_max_s < cfg.recovery.retry_backoff_min_s:
        ld.fail("recovery.retry_backoff_max_s", "≥ recovery.retry_backoff_min_s", cfg.recovery.retry_backoff_max_s)
    if cfg.localization.fix_stop_after_s < cfg.localization.fix_slow_after_s:
        ld.fail("localization.fix_stop_after_s", "≥ localization.fix_slow_after_s", cfg.localization.fix_stop_after_s)
    if cfg.gait.amplitude_rad + cfg.gait.offset_limit_rad > cfg.robot.joint_limit_rad + 1e-9:
        ld.fail("gait.offset_limit_rad", "≤ robot.joint_limit_rad − gait.amplitude_rad", cfg.gait.offset_limit_rad)


def _check_camera(cam: CameraDevCfg, ld: SchemaLoader) -> None:
    """A realsense exposure must fit in one frame period (the sensor would lower the frame rate instead)."""
    if cam.kind == "realsense" and cam.exposure_ms > 1000.0 / cam.fps:
        ld.fail("devices.camera.exposure_ms", f"≤ the frame period {1000.0 / cam.fps:g} ms", cam.exposure_ms)


def load_config_dict(data: dict, source: str = "<dict>", require_files: bool = True) -> Config:
    """Validate a config mapping as if read from the file `source` (its relative paths from that file's folder,
    its `extends` applied)."""
    tree, files = expand(data, source, _schema.root, (os.path.abspath(source),))
    return _validated(tree, source, require_files, _label(files))


def load_config(path: str, require_files: bool = True) -> Config:
    """Read and validate a config file (over the one it `extends`, if any); raise ConfigError with a one-line
    message on any problem.

    require_files=False skips only the checks that the files it names exist (calibration writes some of them)."""
    data, files = read_tree(path, _schema.root)
    return _validated(data, path, require_files, _label(files))


def read_config_tree(path: str) -> dict:
    """The whole mapping a config file describes, as load_config validates it: its keys over those of the file it
    `extends` (and so on), every relative path made absolute from the folder of the file that names it."""
    data, _ = read_tree(path, _schema.root)
    return data  # type: ignore[return-value]  # a mapping, or what load_config refuses in one line


def with_changes(cfg: Config, changes: Mapping[str, object], why: str = "overrides") -> Config:
    """`cfg` with dotted keys set (e.g. {"task.path": "line:y=1", "harness.duration_s": 30}), through the one
    validation: a value out of its range is the same one-line ConfigError a file would give, naming the
    config's file and `why`. Paths in `changes`: absolute, or relative to the working directory."""
    data = config_to_dict(cfg)
    for dotted, value in changes.items():
        *sections, name = dotted.split(".")
        node: object = data
        for section in sections:
            node = node.setdefault(section, {}) if isinstance(node, dict) else None
        if not isinstance(node, dict):
            raise ConfigError(f"{cfg.source} with {why}: {dotted}: expected a key of the config")
        node[name] = value
    return _validated(data, cfg.source, True, f"{cfg.source} with {why}")


def _validated(data: object, source: str, require_files: bool, label: str) -> Config:
    ld = SchemaLoader(source, require_files, label)
    cfg = ld.build(_schema.root, data, "")
    cfg = dataclasses.replace(cfg, source=source)
    _cross_checks(cfg, ld)
    return cfg


def _label(files: list[str]) -> str:
    """How messages name a config: its file, and the files it extends (their keys may be the bad ones)."""
    return files[0] if len(files) == 1 else f"{files[0]} (over {', '.join(files[1:])})"


def config_to_dict(cfg: Config) -> dict:
    """The YAML mapping `load_config_dict` reads back (copied fields are left out: their section owns them)."""
    return {k: v for k, v in as_dict(cfg).items() if v is not None}

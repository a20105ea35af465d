"""One YAML schema for the robot and the harness, loaded into typed objects and validated at start-up.

A section that a domain module consumes *is* that module's dataclass (gait: firmware_py.gait.GaitParams,
reward: RewardParams, controller.los: LosParams, localization.estimator: EstimatorTuning,
devices.joints.channels: JointCalibration, devices.pan: a PanCalibration with the link settings); the
sections only the daemon and the harness read are declared here. Every field's range and choices are its
`firmware_py.schema.spec` metadata, which the loader below checks.

Every error is one line naming the file, the key and what was expected (ConfigError); the CLI prints it and
exits with code 2. Relative file paths in the config are relative to the config file's folder.
"""
from __future__ import annotations

import dataclasses
import math
import os
import types
import typing
from dataclasses import dataclass, field, fields

from firmware_py.controllers.los import LosParams
from firmware_py.devices.dynamixel.pan_mount import PanCalibration
from firmware_py.devices.maestro.channels import JointCalibration
from firmware_py.gait import GaitParams
from firmware_py.localization.estimator import EstimatorTuning
from firmware_py.paths import PathSpecError, parse_path
from firmware_py.reward import RewardParams
from firmware_py.schema import FieldError, describe, out_of_spec
from firmware_py.schema import spec as _f
from firmware_py.yaml_file import read_yaml_file


class ConfigError(ValueError):
    """A bad config: the message is the one line the user sees."""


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


@dataclass(frozen=True, kw_only=True)
class LocalizationCfg:
    intrinsics_file: str = _f(file=True)
    marker_map_file: str = _f(file=True)
    decimate: float = _f(1.0, 4.0)  # AprilTag quad decimation
    roi_tracking: bool = _f(default=True)  # search around the last marker first, full frame on a miss
    fix_slow_after_s: float = _f(0.0, 60.0)  # no fix for this long: slow the gait
    fix_stop_after_s: float = _f(0.0, 120.0)  # no fix for this long: stop safely
    slow_amplitude_scale: float = _f(0.0, 1.0)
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
    target_distance_m: float = _f(0.1, 1000.0)  # arc length from the start's closest point to the target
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
    kind: str = _f(choices=("v4l2", "harness"))
    device: str = _f(default="")  # /dev/videoN or an index; the harness ignores it
    width: int = _f(16, 4096)
    height: int = _f(16, 4096)
    fps: float = _f(1.0, 120.0)
    fourcc: str = _f(default="YUYV")
    timeout_s: float = _f(0.01, 10.0)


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
    run_root_dir: str = _f()
    keep_runs: int = _f(1, 100000)
    max_total_mb: float = _f(1.0, 1e7)
    flush_period_s: float = _f(0.01, 1.0)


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
class RandomizationCfg:
    """Training only: each perturbation knob (sim_harness/perturb.py) is drawn per episode uniformly
    from [low, high]. The field's lo/hi is the knob's physically allowed range, which every value (a range here,
    a `--perturb` value in the harness) must lie in; sim_harness.perturb reads it from here, so it is written
    once. Scales are 1 = nominal."""

    enabled: bool = _f(default=False)
    lateral_friction: list[float] = _f(0.05, 3.0, default=[1.0, 1.0])  # × sideways wheel μ (1.0)
    axial_friction: list[float] = _f(0.1, 10.0, default=[1.0, 1.0])  # × rolling μ along the module (0.02)
    mass: list[float] = _f(0.25, 4.0, default=[1.0, 1.0])  # × every module's mass (and inertia)
    servo_speed: list[float] = _f(0.1, 3.0, default=[1.0, 1.0])  # × joint servo no-load speed (7.5 rad/s)
    servo_torque: list[float] = _f(0.1, 3.0, default=[1.0, 1.0])  # × joint servo stall torque (1.6 N·m)
    joint_zero_error_rad: list[float] = _f(0.0, 0.3, default=[0.0, 0.0])  # largest |true − commanded zero|
    camera_latency_s: list[float] = _f(0.0, 0.5, default=[0.0, 0.0])  # exposure to arrival at the daemon
    camera_fps: list[float] = _f(1.0, 60.0, default=[10.0, 10.0])  # frames per second
    pose_noise_m: list[float] = _f(0.0, 0.2, default=[0.0, 0.0])  # σ of each fix's head x and y


@dataclass(frozen=True, kw_only=True)
class SimCfg:
    """Training and harness only: episodes and the paper's path ranges (section 3.1)."""

    episode_max_s: float = _f(1.0, 3600.0)
    off_track_m: float = _f(0.1, 100.0)  # an episode ends when |d_p| exceeds this
    line_y_m: list[float] = _f(default=[-1.5, 1.5])
    sine_a_m: list[float] = _f(default=[0.2, 1.0])
    sine_w_rad_m: list[float] = _f(default=[1.5708, 3.1416])
    sine_phi_m: list[float] = _f(default=[-1.5, 1.5])
    circle_r_m: list[float] = _f(default=[1.5, 3.0])
    target_distance_m: list[float] = _f(default=[4.0, 5.0])
    # Where episodes start (sim_harness/envs/tasks.py): "paper" = (0, 0) heading +x (circles: near the path,
    # their centre has no closest point); "around_path" = start_offset_m to the side of the path's point near
    # x = 0, heading start_heading_rad off its tangent.
    start: str = _f(choices=("paper", "around_path"), default="paper")
    start_offset_m: list[float] = _f(default=[-2.0, 2.0])
    start_heading_rad: list[float] = _f(default=[-3.1416, 3.1416])
    # the camera's boards in training (firmware_py/localization/board_view.py): episodes start where a board is
    # keepable, and end (a failure, as the daemon stops) after localization.fix_stop_after_s without one
    boards_in_view: bool = _f(default=True)
    randomization: RandomizationCfg = field(default_factory=RandomizationCfg)  # per-episode perturbations


@dataclass(frozen=True, kw_only=True)
class MaestroBoardCfg:
    """Harness only: the simulated Maestro's Control Center settings (the twin's defaults are the factory's)."""

    channel_min_us: float = _f(500.0, 2500.0, default=992.0)  # every channel's Min; factory 992
    channel_max_us: float = _f(500.0, 2500.0, default=2000.0)  # every channel's Max; factory 2000
    on_error: str = _f(choices=("off", "ignore", "go_to"), default="off")  # "On startup or error"; factory off
    home_us: float = _f(500.0, 2500.0, default=1500.0)  # the "go_to" position


@dataclass(frozen=True, kw_only=True)
class HarnessCfg:
    start: list[float] = _f(default=[0.0, 0.0, 0.0])  # x_m, y_m, yaw_rad of the head
    duration_s: float = _f(0.1, 36000.0)
    seed: int = _f(0, 2**31 - 1)
    faults: str = _f(default="")
    perturb: str = _f(default="")  # perturbation knobs KEY=VALUE,... (sim_harness/perturb.py); "" = nominal
    maestro_board: MaestroBoardCfg | None = None  # None: the factory settings (992..2000 µs, off on error)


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
    sim: SimCfg | None = None
    harness: HarnessCfg | None = None
    source: str = ""  # the file it came from

    @property
    def ticks_per_policy_step(self) -> int:
        return round(self.rates.policy_period_s * self.rates.tick_hz)

    def replace(self, **sections) -> Config:
        return dataclasses.replace(self, **sections)


class _Loader:
    def __init__(self, source: str, require_files: bool = True):
        self.source = source
        self.require_files = require_files
        self.base_dir = os.path.dirname(os.path.abspath(source)) if source else os.getcwd()
        self.loaded: dict[str, object] = {}  # dotted key → value, for the fields copied from another section

    def fail(self, key: str, expected: str, got) -> typing.NoReturn:
        raise ConfigError(f"{self.source}: {key}: expected {expected}, got {got!r}")

    def build(self, cls, data, prefix: str):
        if not isinstance(data, dict):
            self.fail(prefix or "(top level)", f"a mapping of {cls.__name__}", data)
        hints = typing.get_type_hints(cls)
        own = [f for f in fields(cls) if f.name != "source" and not f.metadata.get("copied_from")]
        names = {f.name for f in own}
        unknown = sorted(set(data) - names, key=str)  # YAML keys may be numbers too
        if unknown:
            self.fail(f"{prefix}{unknown[0]}", f"one of the keys {', '.join(sorted(names))}", unknown[0])
        values = {f.name: self.loaded[f.metadata["copied_from"]]
                  for f in fields(cls) if f.metadata.get("copied_from")}
        for f in own:
            values[f.name] = self.field_value(f, hints[f.name], data, prefix)
            self.loaded[prefix + f.name] = values[f.name]
        try:
            return cls(**values)
        except FieldError as exc:  # a rule across fields of a domain dataclass (its __post_init__)
            self.fail(prefix + exc.name, exc.expected, exc.got)

    def field_value(self, f: dataclasses.Field, typ, data: dict, prefix: str):
        key = f"{prefix}{f.name}"
        if f.name in data:
            return self.value(typ, f.metadata, data[f.name], key)
        if not f.metadata.get("required"):
            optional = type(None) in typing.get_args(typ)
            if f.default is not dataclasses.MISSING and (f.default is not None or optional):
                return f.default
            if f.default_factory is not dataclasses.MISSING:
                return f.default_factory()
        raise ConfigError(f"{self.source}: {key}: missing (expected {describe(f.metadata, typ)})")

    def value(self, typ, meta, raw, key):
        origin = typing.get_origin(typ)
        if origin in (typing.Union, types.UnionType):
            inner = next(a for a in typing.get_args(typ) if a is not type(None))
            return None if raw is None else self.value(inner, meta, raw, key)
        if dataclasses.is_dataclass(typ):
            return self.build(typ, raw, key + ".")
        if origin is list:
            (item,) = typing.get_args(typ)
            if not isinstance(raw, list):
                self.fail(key, "a list", raw)
            return [self.value(item, meta if not dataclasses.is_dataclass(item) else {}, v, f"{key}[{i}]")
                    for i, v in enumerate(raw)]
        return self.scalar(typ, meta or {}, raw, key)

    def scalar(self, typ, meta, raw, key):
        if typ is bool:
            if not isinstance(raw, bool):
                self.fail(key, "true or false", raw)
            return raw
        if typ in (int, float):
            val = self.number(typ, meta, raw, key)
        elif typ is str:
            if not isinstance(raw, (str, int)):
                self.fail(key, "a string", raw)
            val = str(raw)
        else:  # pragma: no cover - schema bug
            raise TypeError(typ)
        if out_of_spec(meta, val):
            self.fail(key, describe(meta, typ), raw)
        if meta.get("relpath") and val:
            val = val if os.path.isabs(val) else os.path.normpath(os.path.join(self.base_dir, val))
            if meta.get("file") and self.require_files and not os.path.isfile(val):
                raise ConfigError(f"{self.source}: {key}: file not found: {val}")
        return val

    def number(self, typ, meta, raw, key):
        ok = isinstance(raw, (int, float)) and not isinstance(raw, bool) and (typ is float or isinstance(raw, int))
        if not ok:
            self.fail(key, describe(meta, typ), raw)
        try:
            val = typ(raw)
        except OverflowError:  # an integer too large for a float
            self.fail(key, describe(meta, typ), raw)
        if typ is float and not math.isfinite(val):  # .nan / .inf: no key of the schema means anything by them
            self.fail(key, "a finite " + describe(meta, typ), raw)
        return val


def _cross_checks(cfg: Config, ld: _Loader) -> None:
    ticks = cfg.rates.policy_period_s * cfg.rates.tick_hz
    if abs(ticks - round(ticks)) > 1e-6 or round(ticks) < 1:
        ld.fail("rates.policy_period_s", f"a whole number of ticks at {cfg.rates.tick_hz} Hz", cfg.rates.policy_period_s)
    try:
        parse_path(cfg.task.path)
    except PathSpecError as exc:
        raise ConfigError(f"{ld.source}: task.path: {exc}") from None
    if cfg.controller.kind == "policy" and ld.require_files and not os.path.isfile(cfg.controller.policy_file or ""):
        raise ConfigError(f"{ld.source}: controller.policy_file: file not found: {cfg.controller.policy_file!r}"
                          " (needed when controller.kind is policy)")
    if cfg.controller.kind == "los" and cfg.controller.los is None:
        raise ConfigError(f"{ld.source}: controller.los: missing (expected lookahead_m, kp, kd_s)")
    if cfg.reward.d2_m < cfg.reward.d1_m:
        ld.fail("reward.d2_m", f"≥ reward.d1_m = {cfg.reward.d1_m}", cfg.reward.d2_m)
    if cfg.recovery.retry_backoff_max_s < cfg.recovery.retry_backoff_min_s:
        ld.fail("recovery.retry_backoff_max_s", "≥ recovery.retry_backoff_min_s", cfg.recovery.retry_backoff_max_s)
    if cfg.localization.fix_stop_after_s < cfg.localization.fix_slow_after_s:
        ld.fail("localization.fix_stop_after_s", "≥ localization.fix_slow_after_s", cfg.localization.fix_stop_after_s)
    if cfg.gait.amplitude_rad + cfg.gait.offset_limit_rad > cfg.robot.joint_limit_rad + 1e-9:
        ld.fail("gait.offset_limit_rad", "≤ robot.joint_limit_rad − gait.amplitude_rad", cfg.gait.offset_limit_rad)
    chans = cfg.devices.joints.channels
    if len(chans) != cfg.robot.n_joints:
        ld.fail("devices.joints.channels", f"{cfg.robot.n_joints} channels, one per joint", f"{len(chans)} channels")
    if cfg.harness is not None and len(cfg.harness.start) != 3:
        ld.fail("harness.start", "[x_m, y_m, yaw_rad]", cfg.harness.start)
    for i, (lo, hi) in enumerate(_ranges(cfg.sim, ld.source)):
        if lo > hi:
            ld.fail(f"sim.{_RANGE_KEYS[i]}", "[low, high] with low ≤ high", [lo, hi])
    _check_randomization(cfg.sim, ld)


_RANGE_KEYS = ("line_y_m", "sine_a_m", "sine_w_rad_m", "sine_phi_m", "circle_r_m", "target_distance_m")


def _ranges(sim: SimCfg | None, sim_source: str = "<config>"):
    if sim is None:
        return []
    out = []
    for key in _RANGE_KEYS:
        pair = getattr(sim, key)
        if len(pair) != 2:
            raise ConfigError(f"{sim_source}: sim.{key}: expected [low, high], got {pair!r}")
        out.append(tuple(pair))
    return out


RANDOMIZATION_KEYS = tuple(f.name for f in fields(RandomizationCfg) if f.name != "enabled")


def allowed_range(knob: str) -> tuple[float, float]:
    """The physically allowed [lo, hi] of a perturbation knob (the RandomizationCfg field's limits)."""
    meta = {f.name: f.metadata for f in fields(RandomizationCfg)}[knob]
    return float(meta["lo"]), float(meta["hi"])


def _check_randomization(sim: SimCfg | None, ld: _Loader) -> None:
    """Each knob's range is [low, high] with low ≤ high (each end is already checked against the allowed range)."""
    if sim is None:
        return
    for key in RANDOMIZATION_KEYS:
        pair = getattr(sim.randomization, key)
        if len(pair) != 2 or pair[0] > pair[1]:
            ld.fail(f"sim.randomization.{key}", "[low, high] with low ≤ high", pair)


def load_config_dict(data: dict, source: str = "<dict>", require_files: bool = True) -> Config:
    ld = _Loader(source, require_files)
    cfg = ld.build(Config, data, "")
    cfg = dataclasses.replace(cfg, source=source)
    _cross_checks(cfg, ld)
    return cfg


def load_config(path: str, require_files: bool = True) -> Config:
    """Read and validate a config file; raise ConfigError with a one-line message on any problem.

    require_files=False skips only the checks that the files it names exist (calibration writes some of them)."""
    if not os.path.isfile(path):
        raise ConfigError(f"{path}: config file not found")
    data = read_yaml_file(path, lambda problem: ConfigError(f"{path}: {problem}"), "a YAML config")
    return load_config_dict(data, path, require_files)


def config_to_dict(cfg: Config) -> dict:
    """The YAML mapping `load_config_dict` reads back (copied fields are left out: their section owns them)."""
    data = _as_dict(cfg)
    data.pop("source", None)
    return {k: v for k, v in data.items() if v is not None}


def _as_dict(obj):
    if dataclasses.is_dataclass(obj):
        return {f.name: _as_dict(getattr(obj, f.name)) for f in fields(obj) if not f.metadata.get("copied_from")}
    if isinstance(obj, list):
        return [_as_dict(v) for v in obj]
    return obj

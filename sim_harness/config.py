"""The config sections only the harness and the training environments read, outside the robot's package.

`sim` (SimCfg: training episodes, the paper's path ranges, where episodes start, the per-episode perturbations
RandomizationCfg) and `harness` (HarnessCfg: a harness run's start, duration, seed, faults, perturbations and
the simulated Maestro board's settings) are fields of HarnessConfig, a subclass of firmware_py.config.Config.
Importing sim_harness registers it (firmware_py.config.extend_schema): from then on every config loads into it,
through the one validation, these sections checked by `check_sections` after the robot's rules. A robot config
(firmware_py/configs/robot.yaml) has neither section and loads the same with or without sim_harness.
"""
from __future__ import annotations

from dataclasses import dataclass, field, fields

from firmware_py.config import Config, extend_schema
from firmware_py.config_loader import SchemaLoader
from firmware_py.schema import spec as _f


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
    # every stage's compute stretched to K× (firmware_py/compute_scale.py): a slower robot computer
    compute_scale: float = _f(1.0, 50.0, default=1.0)
    maestro_board: MaestroBoardCfg | None = None  # None: the factory settings (992..2000 µs, off on error)


@dataclass(frozen=True, kw_only=True)
class HarnessConfig(Config):
    """A config with the harness's sections; None where a config leaves them out (robot.yaml)."""

    sim: SimCfg | None = None
    harness: HarnessCfg | None = None


RANGE_KEYS = ("line_y_m", "sine_a_m", "sine_w_rad_m", "sine_phi_m", "circle_r_m", "target_distance_m")
RANDOMIZATION_KEYS = tuple(f.name for f in fields(RandomizationCfg) if f.name != "enabled")


def allowed_range(knob: str) -> tuple[float, float]:
    """The physically allowed [lo, hi] of a perturbation knob (the RandomizationCfg field's limits)."""
    meta = {f.name: f.metadata for f in fields(RandomizationCfg)}[knob]
    return float(meta["lo"]), float(meta["hi"])


def check_sections(cfg: HarnessConfig, ld: SchemaLoader) -> None:
    """The rules across the fields of `sim` and `harness`: every range [low, high] with low ≤ high, the start
    a pose (each end of a knob's range is already checked against its allowed range)."""
    if cfg.harness is not None and len(cfg.harness.start) != 3:
        ld.fail("harness.start", "[x_m, y_m, yaw_rad]", cfg.harness.start)
    if cfg.sim is None:
        return
    for key in RANGE_KEYS:
        pair = getattr(cfg.sim, key)
        if len(pair) != 2:
            ld.fail(f"sim.{key}", "[low, high]", pair)
        if pair[0] > pair[1]:
            ld.fail(f"sim.{key}", "[low, high] with low ≤ high", pair)
    for key in RANDOMIZATION_KEYS:
        pair = getattr(cfg.sim.randomization, key)
        if len(pair) != 2 or pair[0] > pair[1]:
            ld.fail(f"sim.randomization.{key}", "[low, high] with low ≤ high", pair)


extend_schema(HarnessConfig, check_sections)

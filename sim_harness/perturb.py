"""Perturbation knobs: the ways the real robot may differ from the nominal model.

The same knobs are drawn per episode in training (`sample_knobs`, ranges in `sim.randomization` of the
config) and given as fixed values to the harness (`python -m sim_harness run --perturb mass=1.2,...`).

What each knob changes:
- `lateral_friction`, `axial_friction`, `mass`, `servo_speed`, `servo_torque`: the MjModel
  (`apply_physics`, `perturbed_model`), written into the compiled model's arrays from a snapshot of the
  nominal ones (no XML recompile; `NominalPhysics`).
- `joint_zero_error_rad`: where each joint servo really goes for a commanded angle (`joint_zero_errors_rad`:
  a fixed seeded pattern, added to the commanded angle on the way to the MuJoCo actuator).
- `camera_latency_s`, `camera_fps`, `pose_noise_m`: what the head pose estimate is built from
  (sim_harness/sensing.py in training, the camera twin in the harness).
- `exposure_ms` (HARNESS_KNOBS, the harness only: not a training range, since the environments render no
  frames): the camera twin blurs each frame along its image motion over this exposure.

A knob's physically allowed range is the limit of its field in sim_harness.config.RandomizationCfg (one
place: the config validates its ranges against it, `parse_perturb` validates values against it).
"""
from __future__ import annotations

import copy
import math
from collections.abc import Mapping
from dataclasses import dataclass, fields

import mujoco
import numpy as np

from firmware_py.config import CameraDevCfg, ConfigError
from sim_harness import model as sim
from sim_harness.config import RANDOMIZATION_KEYS, allowed_range


class PerturbError(ConfigError):
    """A bad perturbation spec or value (a ValueError): the message is the one line the user sees; the CLIs
    print it and exit with code 2, as for any bad config input."""


@dataclass(frozen=True)
class Knob:
    name: str
    nominal: float | None  # the value that changes nothing (None: the config's own value, e.g. its camera rate)
    lo: float  # physically allowed range, inclusive
    hi: float
    unit: str
    meaning: str

    def describe(self) -> str:
        return f"a number in [{self.lo:g}, {self.hi:g}] {self.unit} ({self.meaning})"


def _knob(name: str, nominal: float | None, unit: str, meaning: str) -> Knob:
    lo, hi = allowed_range(name)
    return Knob(name, nominal, lo, hi, unit, meaning)


KNOBS: dict[str, Knob] = {k.name: k for k in (
    _knob("lateral_friction", 1.0, "×", "scale of the wheels' sideways friction μ 1.0"),
    _knob("axial_friction", 1.0, "×", "scale of the rolling friction μ 0.02 along each module"),
    _knob("mass", 1.0, "×", "scale of every module's mass and inertia"),
    _knob("servo_speed", 1.0, "×", "scale of the joint servos' no-load speed 7.5 rad/s"),
    _knob("servo_torque", 1.0, "×", "scale of the joint servos' stall torque 1.6 N·m"),
    _knob("joint_zero_error_rad", 0.0, "rad", "largest offset of a joint's true zero, fixed seeded pattern"),
    _knob("camera_latency_s", 0.0, "s", "camera exposure to arrival at the daemon"),
    _knob("camera_fps", None, "fps", "camera frame rate; default the config's"),
    _knob("pose_noise_m", 0.0, "m", "σ of the noise on each fix's head x and y"),
)}
assert tuple(KNOBS) == RANDOMIZATION_KEYS, "the knob table and config.RandomizationCfg must list the same knobs"


def _camera_knob(name: str, config_field: str, unit: str, meaning: str) -> Knob:
    meta = {f.name: f.metadata for f in fields(CameraDevCfg)}[config_field]
    return Knob(name, None, float(meta["lo"]), float(meta["hi"]), unit, meaning)


# Knobs of the harness's camera twin alone, not training ranges: the environments render no frames, so there is
# nothing for them to randomise (their range is the config's devices.camera field of the same name).
HARNESS_KNOBS: dict[str, Knob] = {k.name: k for k in (
    _camera_knob("exposure_ms", "exposure_ms", "ms", "exposure the frames are motion-blurred over; default sharp"),
)}
ALL_KNOBS: dict[str, Knob] = {**KNOBS, **HARNESS_KNOBS}

# pose_noise_m is σ of a fix's x and y; its yaw gets σ / this. A fix's position comes from the marker's pose seen
# from the camera (eq. 5): a yaw error δθ relative to the board moves the solved head sideways by about the
# distance × δθ, so a fix's position and yaw errors are tied by the distance to the board, ~1-3 m in the arenas.
POSE_NOISE_YAW_LEVER_M = 2.0

PHYSICS_KNOBS = ("lateral_friction", "axial_friction", "mass", "servo_speed", "servo_torque")
SENSING_KNOBS = ("camera_latency_s", "camera_fps", "pose_noise_m")


# ----------------------------------------------------------------------------------------------- parsing
def check_knob(name: str, value) -> float:
    """The value as a float, or PerturbError naming the knob and what was expected."""
    knob = ALL_KNOBS.get(name)
    if knob is None:
        raise PerturbError(f"--perturb: unknown knob {name!r} (expected one of {', '.join(ALL_KNOBS)})")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise PerturbError(f"--perturb: {name}: expected {knob.describe()}, got {value!r}") from None
    if not math.isfinite(v) or not knob.lo <= v <= knob.hi:
        raise PerturbError(f"--perturb: {name}: expected {knob.describe()}, got {value!r}")
    return v


def check_knobs(knobs: Mapping[str, float]) -> dict[str, float]:
    return {name: check_knob(name, v) for name, v in knobs.items()}


def parse_perturb(text: str | None) -> dict[str, float]:
    """'mass=1.2,camera_fps=15' → {'mass': 1.2, 'camera_fps': 15.0}; '' or None → {} (nominal)."""
    out: dict[str, float] = {}
    for item in (text or "").split(","):
        item = item.strip()
        if not item:
            continue
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep:
            raise PerturbError(f"--perturb: expected KEY=VALUE[,KEY=VALUE...], got {item!r}")
        if name in out:
            raise PerturbError(f"--perturb: {name}: given twice")
        out[name] = check_knob(name, value.strip())
    return out


def sample_knobs(rng: np.random.Generator, ranges) -> dict[str, float]:
    """One value per knob, uniform in its [low, high]; `ranges` is a config.RandomizationCfg or a mapping of
    knob → [low, high]. Every knob is returned (a [x, x] range gives x)."""
    get = ranges.get if isinstance(ranges, Mapping) else lambda k: getattr(ranges, k)
    lo = np.array([get(k)[0] for k in KNOBS], dtype=float)
    hi = np.array([get(k)[1] for k in KNOBS], dtype=float)
    return dict(zip(KNOBS, rng.uniform(lo, hi).tolist()))


# ------------------------------------------------------------------------------------------ joint zeros
def joint_zero_errors_rad(knobs: Mapping[str, float], seed: int, n_joints: int = sim.N_JOINTS) -> np.ndarray:
    """Each joint's true zero minus its commanded zero (rad): a servo commanded to q goes to q + error.

    A fixed pattern per seed (signs and relative sizes), scaled so the largest |error| is exactly the knob:
    the edge of a range is really met by one joint, and the pattern does not change with the magnitude."""
    e = float(knobs.get("joint_zero_error_rad", 0.0))
    u = np.random.default_rng([seed, 0x2E50]).uniform(-1.0, 1.0, n_joints)
    return e * u / np.max(np.abs(u))


# --------------------------------------------------------------------------------------------- physics
@dataclass(frozen=True)
class NominalPhysics:
    """The nominal values of every array a physics knob writes, taken once from a freshly compiled model, so
    knobs are always applied to the nominal robot (never on top of a previous episode's)."""

    pair_friction: np.ndarray  # (npair, 5): [0] sideways (the capsule-axis direction), [1] along the module
    robot_bodies: np.ndarray  # the snake's bodies (the head's subtree: modules and pan), not the boards
    body_mass: np.ndarray
    body_inertia: np.ndarray
    joint_act: np.ndarray
    joint_forcerange: np.ndarray  # (8, 2) N·m
    joint_dof: np.ndarray
    joint_damping: np.ndarray  # N·m·s/rad = stall torque / no-load speed

    @classmethod
    def of(cls, model: mujoco.MjModel) -> NominalPhysics:
        idx = sim.SnakeIndex.of(model)
        head = int(idx.module_bodies[0])
        bodies = np.flatnonzero(model.body_rootid == model.body_rootid[head])
        return cls(model.pair_friction.copy(), bodies, model.body_mass[bodies].copy(),
                   model.body_inertia[bodies].copy(), idx.joint_act.copy(),
                   model.actuator_forcerange[idx.joint_act].copy(), idx.joint_dof.copy(),
                   model.dof_damping[idx.joint_dof].copy())


def apply_physics(model: mujoco.MjModel, knobs: Mapping[str, float], nominal: NominalPhysics,
                  scratch: mujoco.MjData | None = None) -> None:
    """Write the physics knobs (nominal where absent) into `model` in place.

    - friction: the wheel–floor pairs' sliding μ, sideways and along the module, scaled;
    - mass: mass and inertia of every body of the snake scaled together (same shape, so the inertia stays
      consistent with the mass);
    - servo: the joint servos are a torque-speed line: stall torque = force range, slope = joint damping =
      stall torque / no-load speed (docs/sim_model.md). servo_torque scales the force range and, at the
      same speed, the damping; servo_speed lowers the damping only.
    Then mj_setConst recomputes what the compiler derived from masses (subtree masses, the constraint
    solver's inverse weights), with `scratch` as work space (made when not given)."""
    k = {name: float(knobs.get(name, KNOBS[name].nominal)) for name in PHYSICS_KNOBS}
    model.pair_friction[:] = nominal.pair_friction
    model.pair_friction[:, 0] *= k["lateral_friction"]
    model.pair_friction[:, 1] *= k["axial_friction"]
    model.body_mass[nominal.robot_bodies] = nominal.body_mass * k["mass"]
    model.body_inertia[nominal.robot_bodies] = nominal.body_inertia * k["mass"]
    model.actuator_forcerange[nominal.joint_act] = nominal.joint_forcerange * k["servo_torque"]
    model.dof_damping[nominal.joint_dof] = nominal.joint_damping * k["servo_torque"] / k["servo_speed"]
    mujoco.mj_setConst(model, scratch if scratch is not None else mujoco.MjData(model))


def perturbed_model(knobs: Mapping[str, float], base: mujoco.MjModel | None = None,
                    nominal: NominalPhysics | None = None, scratch: mujoco.MjData | None = None) -> mujoco.MjModel:
    """A copy of `base` (a nominal compiled model; `sim.build_model()` when None) with the physics knobs
    applied. The base is not changed. For one model per snake, reused across episodes, `apply_physics` on the
    snake's own model costs less (no copy: ~30 µs, against ~0.75 ms here, ~0.5 ms when a `scratch` MjData of
    the same model is given for mj_setConst)."""
    base = sim.build_model() if base is None else base
    nominal = NominalPhysics.of(base) if nominal is None else nominal
    out = copy.copy(base)
    apply_physics(out, knobs, nominal, scratch)
    return out

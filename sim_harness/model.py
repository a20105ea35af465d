"""The snake's MuJoCo model: loads assets/snake.xml, adds marker boards from a marker map, reads true state.

Everything here is ground truth for the simulator (the harness, the twins, the evaluation); the robot's
own estimates come from firmware_py. Geometry and physics choices are explained in docs/sim_model.md.
"""
from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import structlog

from sim_harness import markers

SNAKE_XML = Path(__file__).with_name("assets") / "snake.xml"
N_MODULES = 9
N_JOINTS = 8
WHEEL_RADIUS_M = 0.025  # the root body's origin sits this high when the wheels touch the floor
BOARD_THICKNESS_M = 0.005
_TEX_PX_PER_BIT = 16  # 192 px board texture: crisp at the distances the camera sees it


def _log_mujoco_warning(message: str) -> None:
    """MuJoCo's own handler appends its warnings to MUJOCO_LOG.TXT in the working directory (a file left in
    the user's folder by a run that went unstable); here they go to the run's log instead."""
    structlog.get_logger("mujoco").warning("mujoco_warning", message=message)


mujoco.set_mju_user_warning(_log_mujoco_warning)


@dataclass(frozen=True)
class MarkerBoard:
    id: int
    position_m: tuple[float, float, float]  # tag centre, world frame
    facing_yaw_rad: float  # world yaw the printed face points to


def _field(obj: Any, key: str) -> Any:
    return obj[key] if isinstance(obj, Mapping) else getattr(obj, key)


def parse_marker_map(marker_map: Mapping[str, Any] | Any) -> tuple[list[MarkerBoard], float]:
    """({id, position_m, facing_yaw_rad} list, tag_size_m) from a mapping or an object with those fields."""
    tag_size = float(_field(marker_map, "tag_size_m"))
    if not tag_size > 0:
        raise ValueError(f"marker map: tag_size_m must be > 0, got {tag_size}")
    boards = []
    markers = _field(marker_map, "markers")
    if isinstance(markers, Mapping):  # firmware_py's MarkerMap holds them by id; the YAML as a list
        markers = markers.values()
    for m in markers:
        pos = tuple(float(v) for v in _field(m, "position_m"))
        if len(pos) != 3:
            raise ValueError(f"marker map: position_m must be [x, y, z], got {pos}")
        boards.append(MarkerBoard(int(_field(m, "id")), pos, float(_field(m, "facing_yaw_rad"))))
    return boards, tag_size


def add_marker_boards(spec: mujoco.MjSpec, boards: Iterable[MarkerBoard], tag_size_m: float) -> None:
    """Add one static vertical board per marker: a thin white box whose +x face carries the tag texture.

    The board body's +x axis is the face normal (world yaw = facing_yaw_rad), +z is up. Only the +x face of
    the textured box is visible: a plain backing box covers the rest, so the tag is never seen mirrored.
    """
    side = markers.board_side_m(tag_size_m)
    made: set[int] = set()
    for i, b in enumerate(boards):
        name = f"tag{b.id}"
        if b.id not in made:
            img = markers.tag_image(b.id, _TEX_PX_PER_BIT)
            # MuJoCo puts texture row 0 at the top of a box's +x face seen from +x, unmirrored: the printed
            # image goes in as is (tests/test_sim_model.py renders and detects it to keep that true).
            rgb = np.repeat(img[:, :, None], 3, axis=2)
            tex = spec.add_texture(name=name, type=mujoco.mjtTexture.mjTEXTURE_2D,
                                   width=rgb.shape[1], height=rgb.shape[0], nchannel=3)
            tex.data = rgb.tobytes()
            mat = spec.add_material(name=name)
            mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = name
            made.add(b.id)
        half = b.facing_yaw_rad / 2
        body = spec.worldbody.add_body(name=f"board{i}_tag{b.id}", pos=list(b.position_m),
                                       quat=[np.cos(half), 0, 0, np.sin(half)])
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.0005, side / 2, side / 2], pos=[-0.0005, 0, 0],
                      material=name, contype=0, conaffinity=0, density=0)
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[BOARD_THICKNESS_M / 2, side / 2 + 1e-4, side / 2 + 1e-4],
                      pos=[-0.001 - BOARD_THICKNESS_M / 2, 0, 0], rgba=[0.35, 0.35, 0.35, 1],
                      contype=0, conaffinity=0, density=0)


def set_module_size(spec: mujoco.MjSpec, module_length_m: float, module_mass_kg: float) -> None:
    """Joint spacing and module mass from the config (robot.module_length_m, module_mass_kg): module k+1
    sits one module length behind module k, its joint half a length ahead of its axle, and each module's
    body box takes whatever mass its wheels (and the head's servo and camera) leave. The boxes and wheels
    keep their size, so the config's range starts above the 0.09 m box."""
    for k in range(1, N_MODULES + 1):
        body = spec.body(f"m{k}")
        parts = list(body.geoms) + (list(spec.body("pan").geoms) if k == 1 else [])
        others = sum(g.mass for g in parts if g.name != f"m{k}_body" and not np.isnan(g.mass))
        if module_mass_kg <= others:
            raise ValueError(f"module mass {module_mass_kg} kg: module {k}'s other parts alone weigh {others:.3f} kg")
        spec.geom(f"m{k}_body").mass = module_mass_kg - others
        if k > 1:
            body.pos = [-module_length_m, 0.0, 0.0]
            body.joints[0].pos = [module_length_m / 2, 0.0, 0.0]


def build_model(marker_map: Mapping[str, Any] | Any | None = None, *, timestep_s: float | None = None,
                robot: Any | None = None) -> mujoco.MjModel:
    """Compile the snake, plus marker boards when a marker map is given.

    marker_map: {"tag_size_m": float, "markers": [{"id", "position_m", "facing_yaw_rad"}, ...]} (or an
    object with those attributes). timestep_s overrides the XML's physics step. robot: the config's
    `robot` section (module_length_m, module_mass_kg); None keeps the XML's, which are the shipped configs'
    (tests/test_sim_model.py checks they agree).
    """
    spec = mujoco.MjSpec.from_file(str(SNAKE_XML))
    if robot is not None:
        set_module_size(spec, robot.module_length_m, robot.module_mass_kg)
    if marker_map is not None:
        boards, tag_size = parse_marker_map(marker_map)
        add_marker_boards(spec, boards, tag_size)
    if timestep_s is not None:
        spec.option.timestep = float(timestep_s)
    return spec.compile()


@dataclass(frozen=True)
class SnakeIndex:
    """Addresses into MjModel/MjData, looked up once (name lookups per step would cost more than physics)."""

    root_qpos: int
    joint_qpos: np.ndarray  # [8], joint 1 (nearest the head) first
    joint_dof: np.ndarray
    joint_act: np.ndarray
    pan_qpos: int
    pan_dof: int
    pan_act: int
    head_site: int
    module_bodies: np.ndarray  # [9], head first
    camera: int
    imu_site: int  # the D435i's IMU, in librealsense's axes (x right, y down, z forward)
    gyro_adr: int  # sensordata address of the head_gyro's 3 values (rad/s about the imu site's axes)

    @classmethod
    def of(cls, model: mujoco.MjModel) -> SnakeIndex:
        def jid(name: str) -> int:
            return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)

        def aid(name: str) -> int:
            return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)

        joints = [jid(f"j{i}") for i in range(1, N_JOINTS + 1)]
        return cls(
            root_qpos=int(model.jnt_qposadr[jid("root")]),
            joint_qpos=np.array([model.jnt_qposadr[j] for j in joints]),
            joint_dof=np.array([model.jnt_dofadr[j] for j in joints]),
            joint_act=np.array([aid(f"j{i}") for i in range(1, N_JOINTS + 1)]),
            pan_qpos=int(model.jnt_qposadr[jid("pan")]),
            pan_dof=int(model.jnt_dofadr[jid("pan")]),
            pan_act=aid("pan"),
            head_site=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "head"),
            module_bodies=np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"m{k}")
                                    for k in range(1, N_MODULES + 1)]),
            camera=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, "head_cam"),
            imu_site=mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "imu"),
            gyro_adr=int(model.sensor_adr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, "head_gyro")]),
        )


def _yaw(xmat_rows: np.ndarray) -> np.ndarray:
    """World yaw of body x axes from flattened 3×3 rotation matrices (…, 9)."""
    return np.arctan2(xmat_rows[..., 3], xmat_rows[..., 0])


def module_yaws(data: mujoco.MjData, idx: SnakeIndex) -> np.ndarray:
    """True world yaw (rad) of the nine modules, head first (unwrapped only within (−π, π])."""
    return _yaw(data.xmat[idx.module_bodies])


def head_pose(data: mujoco.MjData, idx: SnakeIndex) -> np.ndarray:
    """True [x, y, yaw] of the head point (site "head", on the pan axis) and of the head module."""
    p = data.site_xpos[idx.head_site]
    return np.array([p[0], p[1], float(_yaw(data.xmat[idx.module_bodies[0]]))])


def joint_angles(data: mujoco.MjData, idx: SnakeIndex) -> np.ndarray:
    """Measured yaw-joint angles φ¹…φ⁸ (rad), firmware_py.gait sign convention."""
    return data.qpos[idx.joint_qpos].copy()


def pan_angle(data: mujoco.MjData, idx: SnakeIndex) -> float:
    """Measured pan angle (rad, + = camera turned counter-clockwise from the head's +x)."""
    return float(data.qpos[idx.pan_qpos])


def camera_yaw(data: mujoco.MjData, idx: SnakeIndex) -> float:
    """World yaw the camera looks along (its −z axis projected on the floor)."""
    r = data.cam_xmat[idx.camera]
    return float(np.arctan2(-r[5], -r[2]))


def camera_gyro(data: mujoco.MjData, idx: SnakeIndex) -> np.ndarray:
    """The camera's true angular velocity (rad/s) in the IMU's axes (x right, y down, z forward), as the
    head_gyro sensor read it at the last mj_forward (in mj_step: the state before the step)."""
    return data.sensordata[idx.gyro_adr:idx.gyro_adr + 3].copy()


def camera_velocity(model: mujoco.MjModel, data: mujoco.MjData, imu_site: int) -> tuple[np.ndarray, np.ndarray]:
    """(angular rad/s, linear m/s) of the camera in the IMU site's axes (x right, y down, z forward)."""
    v = np.empty(6)
    mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_SITE, imu_site, v, 1)
    return v[:3], v[3:]


def set_joint_targets(data: mujoco.MjData, idx: SnakeIndex, angles_rad: Sequence[float]) -> None:
    data.ctrl[idx.joint_act] = angles_rad


def set_pan_target(data: mujoco.MjData, idx: SnakeIndex, angle_rad: float) -> None:
    data.ctrl[idx.pan_act] = angle_rad


def reset(model: mujoco.MjModel, data: mujoco.MjData, idx: SnakeIndex, x_m: float = 0.0, y_m: float = 0.0,
          yaw_rad: float = 0.0, joint_angles_rad: Sequence[float] | None = None) -> None:
    """Put the robot at rest with its head point at (x, y), head yaw `yaw_rad`, wheels on the floor."""
    mujoco.mj_resetData(model, data)
    q = np.zeros(N_JOINTS) if joint_angles_rad is None else np.asarray(joint_angles_rad, dtype=float)
    r = idx.root_qpos
    data.qpos[r:r + 3] = (x_m, y_m, WHEEL_RADIUS_M)
    data.qpos[r + 3:r + 7] = (np.cos(yaw_rad / 2), 0.0, 0.0, np.sin(yaw_rad / 2))
    data.qpos[idx.joint_qpos] = q
    data.ctrl[idx.joint_act] = q
    mujoco.mj_forward(model, data)


def camera_intrinsics(model: mujoco.MjModel, idx: SnakeIndex, width: int, height: int
                      ) -> tuple[float, float, float, float]:
    """Pinhole (fx, fy, cx, cy) in pixels of head_cam rendered at width×height (square pixels, fovy fixed).

    MuJoCo's principal point is the image centre ((w−1)/2, (h−1)/2) in OpenCV's pixel-centre convention
    (measured with a rendered chessboard, docs/calibration.md)."""
    f = focal_px(model, idx.camera, height)
    return f, f, (width - 1) / 2.0, (height - 1) / 2.0


def focal_px(model: mujoco.MjModel, camera_id: int, height: int) -> float:
    """The focal length in pixels of a camera rendered `height` pixels high (fovy is vertical)."""
    return float(0.5 * height / np.tan(np.deg2rad(model.cam_fovy[camera_id]) / 2))


def substeps(model: mujoco.MjModel, period_s: float) -> int:
    """Physics steps per command period (e.g. the 50 Hz servo stream), for mj_step(..., nstep=k)."""
    k = round(period_s / model.opt.timestep)
    if k < 1 or abs(k * model.opt.timestep - period_s) > 1e-9:
        raise ValueError(f"period {period_s} s is not a whole number of {model.opt.timestep} s physics steps")
    return k


def head_poses_from_qpos(model: mujoco.MjModel, idx: SnakeIndex, qpos: np.ndarray) -> np.ndarray:
    """True [x, y, yaw] of the head point for N robots from their qpos rows [N, nq], with no mj_forward:
    the batched env gets states from mujoco.rollout, whose sensordata lag the state by one step. The head
    site sits on the root body (the free joint), so its pose is the root's position and quaternion applied
    to the site's offset; `head_pose` gives the same from MjData (tests/test_batched_env.py)."""
    r = idx.root_qpos
    pos, (w, x, y, z) = qpos[:, r:r + 3], qpos[:, r + 3:r + 7].T
    ox, oy, oz = model.site_pos[idx.head_site]
    # rows 1 and 2 of the rotation matrix of quaternion (w, x, y, z), times the site offset
    hx = pos[:, 0] + (1 - 2 * (y * y + z * z)) * ox + 2 * (x * y - w * z) * oy + 2 * (x * z + w * y) * oz
    hy = pos[:, 1] + 2 * (x * y + w * z) * ox + (1 - 2 * (x * x + z * z)) * oy + 2 * (y * z - w * x) * oz
    yaw = np.arctan2(2 * (x * y + w * z), 1 - 2 * (y * y + z * z))
    return np.stack([hx, hy, yaw], axis=1)

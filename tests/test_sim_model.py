"""The MuJoCo snake: structure, sign conventions, open-loop slithering, marker boards that detect."""
from __future__ import annotations

import dataclasses
import os
import pathlib
from types import SimpleNamespace as NS

# MuJoCo picks its GL backend when first imported; headless machines have only EGL (Makefile sets it too).
os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np
import pytest
import yaml

from firmware_py.config import load_config
from firmware_py.gait import GaitParams, gait_angles, link_yaws, mean_link_yaw
from firmware_py.localization.detector import TagDetector
from firmware_py.localization.intrinsics import CameraIntrinsics
from sim_harness import markers
from sim_harness import model as sm

# The constants measured in docs/sim_model.md (δ < 0: the wave runs head -> tail, so the robot goes head-first).
GAIT = GaitParams(amplitude_rad=0.3, frequency_hz=0.5, phase_lag_rad=-1.2, offset_limit_rad=0.4,
                  joint_limit_rad=1.0)
SERVO_PERIOD_S = 0.02


@pytest.fixture(scope="module")
def snake():
    m = sm.build_model()
    return m, sm.SnakeIndex.of(m)


def run_gait(m, idx, offset, duration_s, params=GAIT):
    d = mujoco.MjData(m)
    sm.reset(m, d, idx)
    k = sm.substeps(m, SERVO_PERIOD_S)
    poses, yaws = [], []
    for i in range(round(duration_s / SERVO_PERIOD_S)):
        sm.set_joint_targets(d, idx, gait_angles(params, i * SERVO_PERIOD_S, offset))
        mujoco.mj_step(m, d, nstep=k)
        pose = sm.head_pose(d, idx)
        poses.append(pose)
        yaws.append(mean_link_yaw(pose[2], sm.joint_angles(d, idx)))
    return d, np.array(poses), np.unwrap(yaws)


def test_structure(snake):
    m, idx = snake
    assert len(idx.module_bodies) == 9 and len(idx.joint_qpos) == 8
    hinge = mujoco.mjtJoint.mjJNT_HINGE
    for j in range(1, 9):
        jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"j{j}")
        assert m.jnt_type[jid] == hinge and m.jnt_limited[jid]
        np.testing.assert_allclose(m.jnt_axis[jid], [0, 0, -1])
        assert m.jnt_bodyid[jid] == idx.module_bodies[j]  # joint j sits between module j and j+1
    pan = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "pan")
    assert m.jnt_limited[pan]
    np.testing.assert_allclose(m.jnt_range[pan], np.deg2rad([-140, 140]), atol=1e-3)
    assert idx.camera >= 0 and idx.head_site >= 0
    assert 42 <= m.cam_fovy[idx.camera] <= 45
    assert m.nu == 9


def test_module_masses(snake):
    m, idx = snake
    sub = m.body_subtreemass[idx.module_bodies]
    own = sub - np.append(sub[1:], 0.0)  # a module's subtree minus the modules behind it
    np.testing.assert_allclose(own, 0.416, atol=1e-9)


def test_camera_height_and_head_site(snake):
    m, idx = snake
    d = mujoco.MjData(m)
    sm.reset(m, d, idx, 1.0, -2.0, 0.7)
    assert 0.10 <= d.cam_xpos[idx.camera][2] <= 0.15
    np.testing.assert_allclose(sm.head_pose(d, idx), [1.0, -2.0, 0.7], atol=1e-9)
    assert sm.camera_yaw(d, idx) == pytest.approx(0.7)


ROBOT_YAML = pathlib.Path(__file__).parents[1] / "firmware_py" / "configs" / "robot.yaml"


def _module_masses(m: mujoco.MjModel) -> list[float]:
    """Each module's mass: its body, and for the head the pan body (servo horn and camera) on it."""
    body = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"m{k}") for k in range(1, 10)]
    pan = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "pan")
    return [float(m.body_mass[b] + (m.body_mass[pan] if k == 0 else 0.0)) for k, b in enumerate(body)]


def _joint_gap_m(m: mujoco.MjModel) -> float:
    d = mujoco.MjData(m)
    sm.reset(m, d, sm.SnakeIndex.of(m))
    j = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, f"j{i}") for i in (1, 2)]
    return float(np.linalg.norm(d.xanchor[j[0]] - d.xanchor[j[1]]))


def test_module_length_and_mass_come_from_the_config(snake):
    """build_model(robot=cfg.robot) sets the joint spacing and module masses; the XML's own (robot=None)
    are the shipped config's, so both give the same model."""
    robot = load_config(str(ROBOT_YAML)).robot
    m_xml, _ = snake
    m_cfg = sm.build_model(robot=robot)
    for m in (m_xml, m_cfg):
        assert _joint_gap_m(m) == pytest.approx(robot.module_length_m, abs=1e-12)
        np.testing.assert_allclose(_module_masses(m), robot.module_mass_kg, atol=1e-12)
    other = sm.build_model(robot=dataclasses.replace(robot, module_length_m=0.15, module_mass_kg=0.5))
    assert _joint_gap_m(other) == pytest.approx(0.15, abs=1e-12)
    np.testing.assert_allclose(_module_masses(other), 0.5, atol=1e-12)
    with pytest.raises(ValueError, match="other parts"):
        sm.build_model(robot=dataclasses.replace(robot, module_mass_kg=0.2))


def test_geometry_agrees_with_robot_config(snake):
    """The model's geometry is the robot's: robot.yaml (the config the localisation uses) must agree."""
    cfg = yaml.safe_load(ROBOT_YAML.read_text())
    m, idx = snake
    d = mujoco.MjData(m)
    sm.reset(m, d, idx)
    robot = cfg["robot"]
    assert d.cam_xpos[idx.camera][2] == pytest.approx(robot["camera_height_m"], abs=1e-6)
    ahead = d.cam_xpos[idx.camera][0] - d.site_xpos[idx.head_site][0]
    assert ahead == pytest.approx(robot["camera_ahead_of_pan_axis_m"], abs=1e-6)
    pan = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "pan")
    assert m.jnt_range[pan][1] == pytest.approx(cfg["pan"]["limit_rad"], abs=1e-3)
    fy = sm.camera_intrinsics(m, idx, 640, 480)[1]
    assert fy == pytest.approx(615.0, abs=0.5)  # nominal D435i 640x480 (intrinsics_d435i_640x480.yaml)


def test_only_wheel_floor_contacts(snake):
    m, idx = snake
    assert not np.any(m.geom_contype) and not np.any(m.geom_conaffinity)  # no dynamic collisions at all
    assert m.npair == 9
    d = mujoco.MjData(m)
    sm.reset(m, d, idx)
    mujoco.mj_step(m, d, nstep=100)
    assert d.ncon == 18  # two wheel contacts per module, at rest


def test_joint_sign_convention(snake):
    """φ¹ > 0 points the head left of module 2: yaw(m2) = yaw(m1) − φ¹ (firmware_py.gait convention)."""
    m, idx = snake
    d = mujoco.MjData(m)
    sm.reset(m, d, idx)
    target = np.zeros(8)
    target[0] = 0.3
    sm.set_joint_targets(d, idx, target)
    mujoco.mj_step(m, d, nstep=100)
    yaws = sm.module_yaws(d, idx)
    assert yaws[0] - yaws[1] == pytest.approx(0.3, abs=0.03)
    np.testing.assert_allclose(yaws, link_yaws(yaws[0], sm.joint_angles(d, idx)), atol=1e-4)


def test_pan_turns_camera_counter_clockwise(snake):
    m, idx = snake
    d = mujoco.MjData(m)
    sm.reset(m, d, idx)
    sm.set_pan_target(d, idx, 0.5)
    mujoco.mj_step(m, d, nstep=100)
    assert sm.pan_angle(d, idx) == pytest.approx(0.5, abs=0.02)
    assert sm.camera_yaw(d, idx) == pytest.approx(sm.head_pose(d, idx)[2] + sm.pan_angle(d, idx), abs=1e-6)


def test_servo_speed_limit(snake):
    """A large step is slewed at about the HS-5585MH's rated 7.5 rad/s, not faster."""
    m, idx = snake
    d = mujoco.MjData(m)
    sm.reset(m, d, idx)
    sm.set_joint_targets(d, idx, np.full(8, 1.0))
    peak = 0.0
    for _ in range(30):
        mujoco.mj_step(m, d)
        peak = max(peak, float(np.abs(d.qvel[idx.joint_dof]).max()))
    assert 3.0 < peak < 8.0


def test_gait_goes_forward_and_straight(snake):
    m, idx = snake
    _, poses, _ = run_gait(m, idx, 0.0, 10.0)
    assert poses[-1, 0] > 2.0  # measured 0.27 m/s: ~2.5 m after the start-up
    assert np.abs(poses[:, 1]).max() < 0.08  # the head's swing is about ±2.5 cm


@pytest.mark.parametrize("offset, sign", [(0.3, +1), (-0.3, -1)])
def test_offset_turns(snake, offset, sign):
    m, idx = snake
    _, _, yaw = run_gait(m, idx, offset, 6.0)
    # mean link yaw: measured ±0.67 rad/s at |φ_o| = 0.3 once the body has bent into its arc (~2 s)
    assert sign * (yaw[-1] - yaw[100]) > 2.0


def test_marker_map_objects_and_substeps(snake):
    m0, _ = snake
    mm = NS(tag_size_m=0.1, markers=[NS(id=1, position_m=(2, 0, 0.13), facing_yaw_rad=np.pi),
                                     NS(id=1, position_m=(0, 2, 0.13), facing_yaw_rad=-np.pi / 2)])
    m = sm.build_model(mm)
    assert m.nbody == m0.nbody + 2 and m.ntex == m0.ntex + 1  # one texture per id
    assert sm.substeps(m, SERVO_PERIOD_S) == 2
    with pytest.raises(ValueError, match="whole number"):
        sm.substeps(m, 0.025)


def test_marker_map_validation():
    with pytest.raises(ValueError, match="tag_size_m"):
        sm.build_model({"tag_size_m": 0, "markers": []})
    with pytest.raises(ValueError, match="id"):
        markers.tag_image(100000)


@pytest.mark.render
@pytest.mark.parametrize("facing_yaw", [np.pi, 2.2])
def test_marker_board_renders_detectably(facing_yaw):
    tag_id, tag_size = 17, 0.12
    centre = np.array([1.0, 0.5, 0.13])
    m = sm.build_model({"tag_size_m": tag_size,
                        "markers": [{"id": tag_id, "position_m": centre.tolist(), "facing_yaw_rad": facing_yaw}]})
    idx = sm.SnakeIndex.of(m)
    d = mujoco.MjData(m)
    # stand 0.8 m in front of the printed face, looking at it
    facing = np.array([np.cos(facing_yaw), np.sin(facing_yaw)])
    x, y = centre[:2] + 0.8 * facing
    sm.reset(m, d, idx, x, y, facing_yaw + np.pi)
    width, height = 640, 480
    with mujoco.Renderer(m, height, width) as r:
        r.update_scene(d, camera="head_cam")
        grey = np.ascontiguousarray(r.render()[:, :, 1])
        fx, fy, cx, cy = sm.camera_intrinsics(m, idx, width, height)
        intr = CameraIntrinsics(fx, fy, cx, cy, (), width, height)
        det = TagDetector(family="tag36h11", quad_decimate=1.0)  # frees pupil's detector safely
        found = det.detect(grey, intr, tag_size)
        assert [f.id for f in found] == [tag_id]
        tag = found[0]
        # upright and unmirrored, AprilTag's canonical orientation: the detector's corners run bottom-left,
        # bottom-right, top-right, top-left of the printed face, on the sheet and in the rendered view alike
        board = markers.tag_image(tag_id)
        printed = det.detect(board, CameraIntrinsics(500.0, 500.0, board.shape[1] / 2, board.shape[0] / 2, (),
                                                     board.shape[1], board.shape[0]), tag_size)[0].corners_px
        for c in (printed, tag.corners_px):
            assert c[0][0] < c[1][0] and c[0][1] > c[3][1] and c[2][1] < c[1][1]
        # the pose estimate agrees with the camera geometry (0.8 m away, up to the camera's offset)
        assert tag.pose_t.ravel()[2] == pytest.approx(0.8 - 0.03, abs=0.03)
        # seen from behind, the board is blank
        sm.reset(m, d, idx, *(centre[:2] - 0.8 * facing), facing_yaw)
        r.update_scene(d, camera="head_cam")
        assert det.detect(np.ascontiguousarray(r.render()[:, :, 1]), intr, tag_size) == []

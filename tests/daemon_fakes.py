"""In-process fakes for the daemon's devices (the wire-level twins are tested elsewhere).

The camera is not a mock of the localiser: it renders real tag36h11 pixels (firmware_py.localization.
synthetic) for a robot standing still at a known pose, so frames go through the real detector and estimator.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from firmware_py.config import load_config
from firmware_py.devices.base import Camera, DeviceTimeout, Frame, JointBus, PanAxis, PanStatus
from firmware_py.localization.intrinsics import CameraIntrinsics, write_intrinsics
from firmware_py.localization.marker_map import load_marker_map
from firmware_py.localization.synthetic import (
    TagPlacement,
    camera_pose_world,
    render_tags,
    tag_pose_in_camera,
)

HARNESS_YAML = "sim_harness/configs/harness.yaml"
INTR = CameraIntrinsics(fx=300.0, fy=300.0, cx=160.0, cy=120.0, width=320, height=240)


def write_scene_files(tmp_path, marker_xy=(1.2, 0.0), tag_size_m=0.16):
    """A marker 1.2 m ahead of the origin, facing the robot, at camera height."""
    (tmp_path / "markers.yaml").write_text(
        f"tag_family: tag36h11\ntag_size_m: {tag_size_m}\nmarkers:\n"
        f"  - {{id: 3, position_m: [{marker_xy[0]}, {marker_xy[1]}, 0.12], facing_yaw_rad: 3.141592653589793}}\n")
    write_intrinsics(str(tmp_path / "intr.yaml"), INTR)
    return str(tmp_path / "markers.yaml"), str(tmp_path / "intr.yaml")


def scene_config(tmp_path, marker_xy=(1.2, 0.0), **task):
    cfg = load_config(HARNESS_YAML)
    marker_map, intr = write_scene_files(tmp_path, marker_xy)
    loc = dataclasses.replace(cfg.localization, marker_map_file=marker_map, intrinsics_file=intr, roi_tracking=False)
    startup = dataclasses.replace(cfg.startup, straighten_time_s=0.2, acquire_timeout_s=1.0)
    return cfg.replace(localization=loc, startup=startup, task=dataclasses.replace(cfg.task, **task))


class FakePan(PanAxis):
    def __init__(self):
        self.angle_rad, self.goals, self.torque_on = 0.0, [], False

    def open(self):
        pass

    def set_goal(self, angle_rad, speed_rad_s=None):
        self.goals.append(angle_rad)
        self.angle_rad = angle_rad  # an ideal servo: there at once

    def read_angle(self):
        return self.angle_rad

    def read_status(self):
        return PanStatus(self.angle_rad, 0.0, 12.0, 30.0)

    def torque(self, on):
        self.torque_on = on

    def close(self):
        pass


class FakeJoints(JointBus):
    def __init__(self):
        self.sent, self.fail_after = [], None

    def open(self):
        pass

    def send_angles(self, angles_rad):
        if self.fail_after is not None and len(self.sent) >= self.fail_after:
            raise DeviceTimeout("joint bus: no answer (fake)")
        self.sent.append(np.array(angles_rad, dtype=float))

    def get_errors(self):
        return 0

    def decode_errors(self, error_bits):
        return tuple(f"bit{i}" for i in range(16) if error_bits >> i & 1)

    def close(self):
        pass


class SceneCamera(Camera):
    """Renders the marker map as a still robot at head pose (x, y, yaw) sees it with the pan at its angle."""

    def __init__(self, cfg, pan: FakePan, clock, head=(0.0, 0.0, 0.0), fps=10.0):
        self.cfg, self.pan, self.clock, self.head, self.period = cfg, pan, clock, head, 1.0 / fps
        self.map = load_marker_map(cfg.localization.marker_map_file)
        self.next_s, self.frame_id, self.blind = 0.0, 0, False
        self.frozen = False  # deliver the last image again, bit for bit (a frozen camera)
        self._rng = np.random.default_rng(0)
        self._last = None

    def open(self):
        pass

    def read_latest(self, timeout_s):
        now = self.clock()
        if now + 1e-9 < self.next_s:
            return None
        self.next_s = now + self.period
        pos, psi = camera_pose_world(self.head[:2], self.head[2], self.pan.angle_rad,
                                     self.cfg.robot.camera_ahead_of_pan_axis_m, self.cfg.robot.camera_height_m)
        placements = []
        for m in self.map.markers.values():
            r, t = tag_pose_in_camera(m.rotation_tag_to_world, m.position_m, pos, psi)
            if t[2] > 0.2 and not self.blind:
                placements.append(TagPlacement(m.id, r, t))
        self.frame_id += 1
        if self.frozen and self._last is not None:
            return Frame(image=self._last, stamp_s=now, frame_id=self.frame_id)
        image = np.repeat(render_tags(INTR, placements, self.map.tag_size_m, supersample=2)[:, :, None], 3, axis=2)
        # sensor noise in the least significant bit: a live camera never repeats a frame bit for bit
        image ^= self._rng.integers(0, 2, size=image.shape, dtype=np.uint8)
        self._last = image
        return Frame(image=image, stamp_s=now, frame_id=self.frame_id)

    def close(self):
        pass

"""The camera twin: MuJoCo renders the head camera's view of the marker boards, so real pixels go through
the real detector.

Like a real camera (whose driver thread holds the newest frame), capture happens outside the control loop:
the harness calls `capture()` before each tick, which renders only when a frame is due at the configured
rate in simulated time (software rendering costs ~15 ms at 640×480 here, so frames nobody reads are never
rendered); `read_latest()` then hands the newest frame over instantly, once.

Sensor noise: a real sensor never delivers two bit-identical frames, even of a still scene, which is what
lets the daemon tell a frozen camera (the same buffer over and over) from a robot standing still. The twin
models it cheaply: the least significant bit of every pixel channel is XOR-ed with one of a few seeded
random planes, a different one each frame.

Fault hooks (plain attributes and methods, flipped by sim_harness.faults between ticks):
    drop_frames = True    every due frame is lost (nothing delivered)
    drop_rate = p         each due frame is lost with probability p (seeded `rng`)
    frozen = True         keep delivering the last image, bit for bit, with new ids and stamps
    occlude(ids=None)     hide the tag faces of these markers (all when None) from the camera; unocclude()
    read_delay_s = s      read_latest() takes this long (an overrunning tick: counts against the loop)

Perturbations (sim_harness/perturb.py, `--perturb`; docs/harness.md):
    latency_s             a frame reaches read_latest() this long after its exposure (simulated time; in real
                          time at least its render time), stamped with the exposure time; frames in transit
                          are held, and of several that have arrived only the newest is handed over
    exposure_ms           frames blurred along their image motion over this exposure (motion_blur.py); 0 (the
                          default) = sharp, as every figure before this knob was measured
    pose_noise_m          each frame is rendered from a camera displaced by Gaussian noise of this σ in world
                          x and y and turned by σ / POSE_NOISE_YAW_LEVER_M about z (as sim_harness.sensing models a fix),
                          so the unchanged localiser solves a noisy head pose from real pixels

The camera's gyro (`gyro_hz` > 0, the config's devices.camera.gyro_hz): the simulated BMI055 (twins/gyro.py) on
the camera's true rate, sampled at each capture() and handed over by read_gyro() in the mount frame, as the
realsense driver delivers it; a frozen or dropping colour stream leaves it running (it is a separate stream).
"""
from __future__ import annotations

import multiprocessing as mp
import os
import random
import re
import time

import mujoco
import numpy as np

from firmware_py.devices.base import Camera, Frame, GyroSample
from firmware_py.devices.realsense.d435i import IMU_TO_MOUNT
from sim_harness import model as sim
from sim_harness.perturb import POSE_NOISE_YAW_LEVER_M
from sim_harness.twins.gyro import CameraRate, GyroTwin
from sim_harness.twins.motion_blur import apply_blur, image_motion_px_s

_BOARD = re.compile(r"^board\d+_tag(\d+)$")
_HIDDEN_GROUP = 5  # MuJoCo's default scene option renders geom groups 0-2 only
_NOISE_PLANES = 4


def noise_planes(width: int, height: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 2, size=(_NOISE_PLANES, height, width, 3), dtype=np.uint8)


def render_bgr(renderer, data, camera_id: int, noise: np.ndarray | None, index: int, out=None,
               jitter: tuple[float, float, float] | None = None,
               smear_px: tuple[float, float] | None = None) -> np.ndarray:
    """One BGR frame (as OpenCV delivers) of `data` through `camera_id`, with noise plane `index` XOR-ed in;
    `jitter` (dx_m, dy_m, dyaw_rad) displaces the camera in the world for this frame only; `smear_px` blurs
    it along that image motion over the exposure (motion_blur.py), before the sensor noise."""
    if jitter is not None:
        with jittered_camera(data, camera_id, *jitter):
            renderer.update_scene(data, camera=camera_id)
    else:
        renderer.update_scene(data, camera=camera_id)
    rgb = renderer.render()
    if out is None:
        out = np.empty_like(rgb)
    out[...] = rgb[:, :, ::-1]
    apply_blur(out, smear_px)
    if noise is not None:
        np.bitwise_xor(out, noise[index % _NOISE_PLANES], out=out)
    return out


class jittered_camera:
    """Within the block the camera's world pose in `data` is moved by (dx, dy) and turned by dyaw about the
    world z axis (what the renderer reads); restored on exit, so the physics never sees it."""

    def __init__(self, data, camera_id: int, dx_m: float, dy_m: float, dyaw_rad: float):
        self.data, self.cam = data, camera_id
        self.shift = np.array([dx_m, dy_m, 0.0])
        c, s = np.cos(dyaw_rad), np.sin(dyaw_rad)
        self.turn = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def __enter__(self):
        self.pos = self.data.cam_xpos[self.cam].copy()
        self.mat = self.data.cam_xmat[self.cam].copy()
        self.data.cam_xpos[self.cam] = self.pos + self.shift
        self.data.cam_xmat[self.cam] = (self.turn @ self.mat.reshape(3, 3)).ravel()
        return self

    def __exit__(self, *exc):
        self.data.cam_xpos[self.cam] = self.pos
        self.data.cam_xmat[self.cam] = self.mat
        return False


class RenderedCamera(Camera):
    def __init__(self, model, data, camera_id: int, width: int, height: int, fps: float, clock,
                 sensor_noise: bool = True, seed: int = 0, latency_s: float = 0.0, pose_noise_m: float = 0.0,
                 exposure_ms: float = 0.0, gyro_hz: int = 0):
        self.model, self.data, self.camera_id = model, data, camera_id
        self.width, self.height, self.period_s, self.clock = width, height, 1.0 / fps, clock
        self._renderer = None
        self._next_s = 0.0
        self._pending: Frame | None = None
        self.frame_id = 0
        self.frames_rendered = 0
        self.frames_dropped = 0
        self.frames_frozen = 0
        self.rng = random.Random(seed)
        self._noise = noise_planes(width, height, seed) if sensor_noise else None
        self.seed = seed
        # the tag face of each marker board (the textured geom), by tag id, with its normal geom group
        self._tag_geoms: dict[int, list[int]] = {}
        for g in range(model.ngeom):
            name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, int(model.geom_bodyid[g])) or ""
            m = _BOARD.match(name)
            if m and model.geom_matid[g] >= 0:
                self._tag_geoms.setdefault(int(m.group(1)), []).append(g)
        self._geom_group = {g: int(model.geom_group[g]) for gs in self._tag_geoms.values() for g in gs}
        # fault hooks
        self.drop_frames = False
        self.drop_rate = 0.0
        self.frozen = False
        self.read_delay_s = 0.0
        self.occluded: frozenset[int] = frozenset()
        self._last_image = None
        # perturbations
        self.latency_s = float(latency_s)
        self._in_transit: list[tuple[float, Frame]] = []  # (arrival time, frame), oldest first
        self.pose_noise_m = float(pose_noise_m)
        self._jitter_rng = np.random.default_rng([seed, 0x9E5E])
        self.exposure_ms = float(exposure_ms)  # > 0: frames blurred over this exposure (motion_blur.py)
        self._imu_site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "imu")
        self._focal_px = sim.focal_px(model, camera_id, height)
        self._tag_geom_ids = np.array(sorted(self._geom_group), dtype=int)
        self.last_smear_px: tuple[float, float] | None = None
        # the plain twin's own gyro (the realsense twin pushes its own into librealsense: RealsenseFeed._gyro)
        self._imu = GyroTwin(gyro_hz, seed) if gyro_hz > 0 else None
        self._imu_rate = CameraRate(sim.SnakeIndex.of(model)) if gyro_hz > 0 else None
        self._imu_samples: list[GyroSample] = []

    @property
    def tag_ids(self) -> list[int]:
        return sorted(self._tag_geoms)

    def occlude(self, ids=None) -> None:
        """Hide these markers' tag faces (all markers when ids is None): the board backing stays."""
        hide = set(self._tag_geoms) if ids is None else set(ids) & set(self._tag_geoms)
        for tag, geoms in self._tag_geoms.items():
            for g in geoms:
                self.model.geom_group[g] = _HIDDEN_GROUP if tag in hide else self._geom_group[g]
        self.occluded = frozenset(hide)

    def unocclude(self) -> None:
        self.occlude(ids=())

    def open(self) -> None:
        self._renderer = mujoco.Renderer(self.model, self.height, self.width)
        self._next_s = self.clock()

    def capture(self) -> None:
        """Expose a frame if one is due (called by the harness, outside the daemon's tick)."""
        if not self._running():
            return
        self._sample_gyro()
        self._collect()
        now = self.clock()
        self._arrive(now)
        if now + 1e-9 < self._next_s:
            return
        self._next_s += self.period_s
        if self._next_s <= now:  # fell behind: keep the rate, never burst
            self._next_s = now + self.period_s
        if self.drop_frames or (self.drop_rate > 0.0 and self.rng.random() < self.drop_rate):
            self.frames_dropped += 1
        elif self.frozen and self._last_image is not None:
            self.frames_frozen += 1
            self._deliver(self._last_image, now)
        else:
            self._expose(now)

    # how a frame is made: here rendered at once; AsyncRenderedCamera overrides these three
    def _running(self) -> bool:
        return self._renderer is not None

    def _collect(self) -> None:
        """Deliver a frame whose rendering has finished (nothing to do when rendering is immediate)."""

    def _expose(self, now: float) -> None:
        self._rendered(render_bgr(self._renderer, self.data, self.camera_id, self._noise, self.frames_rendered,
                                  jitter=self._next_jitter(), smear_px=self._next_smear()), now)

    def _next_smear(self) -> tuple[float, float] | None:
        """This frame's image motion over the exposure (px), None without an exposure to blur over."""
        if self.exposure_ms <= 0.0:
            return None
        omega, velocity = sim.camera_velocity(self.model, self.data, self._imu_site)
        u_px_s, v_px_s = image_motion_px_s(self._focal_px, omega, velocity, self._board_depth_m())
        t = self.exposure_ms * 1e-3
        self.last_smear_px = (u_px_s * t, v_px_s * t)
        return self.last_smear_px

    def _board_depth_m(self) -> float:
        """How far ahead along the optical axis the nearest marker face lies (5 m when none is ahead)."""
        ahead = -self.data.cam_xmat[self.camera_id].reshape(3, 3)[:, 2]  # a MuJoCo camera looks along −z
        rel = self.data.geom_xpos[self._tag_geom_ids] - self.data.cam_xpos[self.camera_id]
        depth = rel @ ahead
        depth = depth[depth > 0.05]
        return float(depth.min()) if depth.size else 5.0

    def _next_jitter(self) -> tuple[float, float, float] | None:
        """This frame's camera displacement (perturbation pose_noise_m), None without one."""
        if self.pose_noise_m <= 0.0:
            return None
        dx, dy, dyaw = self._jitter_rng.standard_normal(3) * self.pose_noise_m
        return float(dx), float(dy), float(dyaw / POSE_NOISE_YAW_LEVER_M)

    def _rendered(self, image: np.ndarray, exposed_s: float) -> None:
        self.frames_rendered += 1
        self._last_image = image
        self._deliver(image, exposed_s)

    def _deliver(self, image: np.ndarray, stamp_s: float) -> None:
        self.frame_id += 1
        frame = Frame(image=image, stamp_s=stamp_s, frame_id=self.frame_id)
        if self.latency_s <= 0.0:
            self._hand_over(frame)
        else:
            self._in_transit.append((stamp_s + self.latency_s, frame))

    def _arrive(self, now: float) -> None:
        """Frames in transit whose latency has passed: the newest becomes the one read_latest hands over."""
        while self._in_transit and self._in_transit[0][0] <= now + 1e-9:
            self._hand_over(self._in_transit.pop(0)[1])

    def _hand_over(self, frame: Frame) -> None:
        """A frame has reached the driver's side (the realsense twin pushes it into librealsense instead)."""
        self._pending = frame

    def _sample_gyro(self) -> None:
        if self._imu is None:
            return
        now = self.clock()
        for t, rate in self._imu.advance(now, self._imu_rate(now, self.data), hold=True):
            mount = IMU_TO_MOUNT @ rate
            self._imu_samples.append(GyroSample(t, float(mount[2]), (float(mount[0]), float(mount[1]), float(mount[2]))))

    def read_gyro(self) -> list[GyroSample]:
        samples, self._imu_samples = self._imu_samples, []
        return samples

    def read_latest(self, timeout_s: float) -> Frame | None:
        if self.read_delay_s > 0.0:
            time.sleep(self.read_delay_s)
        frame, self._pending = self._pending, None
        return frame

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


class AsyncRenderedCamera(RenderedCamera):
    """The camera twin for real-time runs: frames are rendered in a worker process, so the loop's process never
    waits the ~15–65 ms a software-rendered frame takes, and a frame arrives the render time after its
    exposure, stamped with the exposure time — like a real camera, whose frames come with latency.

    The worker has its own copy of the model; each request carries the pose (qpos) at exposure and the tag
    faces' geom groups (occlusion faults). It renders with one llvmpipe thread (LP_NUM_THREADS=1): the
    other core is the loop's. A frame falling due while the previous one is still rendering is dropped, as a
    camera that cannot keep up would drop it (counted in frames_dropped_busy). Fault hooks as in
    RenderedCamera; a frozen camera repeats the last image without rendering.
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._proc = None
        self._conn = None
        self._buffer = None
        self._in_flight: tuple[int, float] | None = None  # (request number, exposure time)
        self._requests = 0
        self.frames_dropped_busy = 0
        self._groups = sorted(self._geom_group)

    def open(self) -> None:
        ctx = mp.get_context("spawn")  # never fork a process that holds a GL context
        shared = ctx.RawArray("B", self.height * self.width * 3)  # the frame, written by the worker
        self._buffer = np.frombuffer(shared, dtype=np.uint8).reshape(self.height, self.width, 3)
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_render_worker, name="camera-twin-render", daemon=True,
                                 args=(child, self.model, self.camera_id, self.width, self.height, shared,
                                       self.seed if self._noise is not None else None))
        self._proc.start()
        child.close()
        if self._conn.recv() != "ready":  # the worker's renderer is up (EGL context, textures uploaded)
            raise RuntimeError("camera twin render worker failed to start")
        self._next_s = self.clock()

    def _running(self) -> bool:
        return self._proc is not None

    def _collect(self) -> None:
        if self._in_flight is not None and self._conn.poll():
            self._conn.recv()
            _, exposed_s = self._in_flight
            self._in_flight = None
            self._rendered(self._buffer.copy(), exposed_s)

    def _expose(self, now: float) -> None:
        if self._in_flight is not None:
            self.frames_dropped_busy += 1
            return
        groups = np.array([self.model.geom_group[g] for g in self._groups], dtype=np.int32)
        self._conn.send((self._requests, self.data.qpos.copy(), self._groups, groups, self._next_jitter(),
                         self._next_smear()))
        self._in_flight = (self._requests, now)
        self._requests += 1

    def close(self) -> None:
        if self._proc is not None:
            try:
                self._conn.send(None)
            except (BrokenPipeError, OSError):
                pass
            self._proc.join(timeout=5.0)
            if self._proc.is_alive():
                self._proc.kill()
            self._conn.close()
            self._proc = None
        self._buffer = None


def _render_worker(conn, model, camera_id: int, width: int, height: int, shared, noise_seed) -> None:
    """Render requests until told to stop or the parent goes away (its end of the pipe closes)."""
    os.environ["LP_NUM_THREADS"] = "1"  # before the GL context exists: llvmpipe reads it at start-up
    out = np.frombuffer(shared, dtype=np.uint8).reshape(height, width, 3)
    noise = noise_planes(width, height, noise_seed) if noise_seed is not None else None
    data = mujoco.MjData(model)
    renderer = mujoco.Renderer(model, height, width)
    try:
        conn.send("ready")
        while True:
            try:
                msg = conn.recv()
            except (EOFError, OSError):
                break
            if msg is None:
                break
            seq, qpos, geoms, groups, jitter, smear = msg
            data.qpos[:] = qpos
            model.geom_group[geoms] = groups
            mujoco.mj_forward(model, data)
            render_bgr(renderer, data, camera_id, noise, seq, out=out, jitter=jitter, smear_px=smear)
            conn.send(seq)
    finally:
        renderer.close()

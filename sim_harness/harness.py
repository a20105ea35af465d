"""Hardware in the loop, in simulation: the unchanged daemon drives MuJoCo through the real drivers, the
wire-level twins on pseudo-terminals and a rendering camera, in lock-step on the simulated clock.

Each tick: the pan twin gets the simulated pan state → the localisation worker does what it would have done by
now (lock-step: sim_harness/lockstep_worker.py, modelled compute times) → daemon.tick() (frame handed over,
newest result taken, pan, controller, gait, bytes on the wire) → the frame it handed over starts if the worker
is free → the twins have processed every byte (sync) → their targets go to the MuJoCo actuators → physics
advances one tick → the clock advances one tick. Deterministic for a given config and seed. Under
`--compute-scale K` every stage of the tick and of the worker is stretched K× (firmware_py/compute_scale.py).
"""
from __future__ import annotations

import dataclasses
import os
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass, field

import mujoco
import numpy as np
import structlog
import yaml

from firmware_py.config import Config, config_to_dict, load_config, with_changes
from firmware_py.daemon.clock import MonotonicClock, SimClock
from firmware_py.daemon.daemon import Daemon
from firmware_py.daemon.factory import (
    build_camera,
    build_controller,
    build_devices,
    build_localisation,
    build_localizer,
)
from firmware_py.daemon.recorder import Recorder
from firmware_py.daemon.session import open_session, start_live
from firmware_py.daemon.states import State
from firmware_py.daemon.timing import TickPacer
from firmware_py.devices.maestro import JointCalibration
from firmware_py.localization.marker_map import load_marker_map
from firmware_py.paths import parse_path
from firmware_py.telemetry import foxglove
from sim_harness import model as sim
from sim_harness.compute_costs import CostModel
from sim_harness.faults import FaultScheduler, parse_faults
from sim_harness.hil import Ax12aWatcher, MaestroWatcher, SerialProxy
from sim_harness.lockstep_worker import LockstepWorker
from sim_harness.metrics import run_summary
from sim_harness.perturb import (
    PHYSICS_KNOBS,
    NominalPhysics,
    apply_physics,
    joint_zero_errors_rad,
    parse_perturb,
)
from sim_harness.twins import Ax12aTwin, MaestroTwin
from sim_harness.twins.camera import AsyncRenderedCamera, RenderedCamera
from sim_harness.twins.realsense_twin import AsyncRealsenseTwinCamera, RealsenseTwinCamera

DEFAULT_CONFIG = os.path.join(os.path.dirname(__file__), "configs", "harness.yaml")


@dataclass
class Truth:
    """What really happened, sampled every tick (the summary is computed from this, not from estimates)."""

    t_s: list = field(default_factory=list)
    xy: list = field(default_factory=list)
    yaw: list = field(default_factory=list)
    pan_rad: list = field(default_factory=list)
    est_xy: list = field(default_factory=list)  # the daemon's estimate at the same tick (None before a fix)
    marker_visible: list = field(default_factory=list)
    head_cmd_rad: list = field(default_factory=list)  # φ¹ at each policy step
    policy_t_s: list = field(default_factory=list)


@dataclass
class HarnessRun:
    cfg: Config
    daemon: Daemon
    truth: Truth
    run_dir: str | None
    wall_s: float
    summary: dict


def with_overrides(cfg: Config, controller: str | None = None, policy: str | None = None, path: str | None = None,
                   start=None, duration: float | None = None, faults: str | None = None,
                   target_distance: float | None = None, perturb: str | None = None, camera: str | None = None,
                   camera_frames: int | None = None, compute_scale: float | None = None) -> Config:
    """The config with the `python -m sim_harness run` flags (and the same keywords from code) set, validated
    as the config file is (firmware_py.config.with_changes): a value out of its range is one ConfigError.
    `camera`: realsense, the twin behind librealsense; harness, the plain twin."""
    changes = {"controller.kind": controller or None,
               "controller.policy_file": os.path.abspath(policy) if policy else None, "task.path": path or None,
               "task.target_distance_m": target_distance,
               "harness.start": None if start is None else [float(v) for v in start], "harness.duration_s": duration,
               "harness.faults": faults, "harness.perturb": perturb,  # "" faults / perturb: none, nominal
               "devices.camera.kind": camera, "logging.camera_every_n": camera_frames,
               "harness.compute_scale": compute_scale}
    given = {k: v for k, v in changes.items() if v is not None}
    if not given:
        return cfg
    return with_changes(cfg, given, "overrides " + ", ".join(sorted(given)))


def maestro_board_settings(cfg: Config) -> dict:
    """The simulated Maestro's Control Center settings from `harness.maestro_board` (absent: the factory's)."""
    board = cfg.harness.maestro_board if cfg.harness is not None else None
    if board is None:
        return {}
    return {"channel_range_us": (board.channel_min_us, board.channel_max_us), "on_error": board.on_error,
            "home_us": board.home_us}


def _sim_calibrations(cfg: Config, zero_errors_rad: np.ndarray) -> list[JointCalibration]:
    """The simulated servos' own calibration: the config's, with each servo's true zero `zero_errors_rad` off
    (perturbation joint_zero_error_rad), so a joint commanded to q goes to q + error."""
    return [dataclasses.replace(c, neutral_us=c.neutral_us - c.direction * c.us_per_rad * float(e))
            for c, e in zip(cfg.devices.joints.channels, zero_errors_rad)]


class Harness:
    def __init__(self, cfg: Config, config_path: str, out_dir: str | None = None, record: bool = True,
                 log_stream=None, realtime: bool = False, hil: dict[str, str] | None = None,
                 live: str | None = None):
        """`realtime`: the loop is paced at the tick rate on the wall clock (TickPacer, as the daemon paces
        itself on the robot) and frames are rendered in a worker process, arriving with the render time as
        latency (AsyncRenderedCamera); otherwise lock-step, as fast as it goes, deterministic.
        `hil`: device name → the real device's serial port (sim_harness.hil): a pass-through proxy instead of
        the twin, the physics following what the device reports; implies real time.
        `live`: HOST:PORT of the live view (telemetry/live.py), else the config's logging.live."""
        if cfg.harness is None:
            raise ValueError(f"{cfg.source}: a harness config needs a `harness` section")
        self.cfg = cfg
        faults = parse_faults(cfg.harness.faults)  # a bad spec fails here, before anything is opened
        self.perturb = parse_perturb(cfg.harness.perturb)  # so does a bad --perturb
        self.live = start_live(cfg, live) if record else None  # so does a live address already taken
        hil = dict(hil or {})
        _refuse_faults_on_real_devices(faults, hil)
        self._build_physics(cfg)
        self.clock = SimClock()
        pan_port, joints_port = self._open_serial_devices(cfg, hil)
        self.joint_zero_errors_rad = joint_zero_errors_rad(self.perturb, seed=cfg.harness.seed)
        self.sim_cals = _sim_calibrations(cfg, self.joint_zero_errors_rad)
        self.realtime = realtime or bool(hil)  # a real device runs at its own pace
        self.camera = self._make_camera(cfg)
        controller = build_controller(cfg)
        devices = build_devices(cfg, self.clock.now, camera=self._daemon_camera(cfg), pan_port=pan_port,
                                joints_port=joints_port)
        rec, log = self._open_session(config_path, controller, record, out_dir, log_stream)
        scale = cfg.harness.compute_scale
        self.daemon = Daemon(cfg, devices, controller, self._localisation(cfg), self.clock, rec, log,
                             compute_scale=scale)
        self.truth = Truth()
        self.truth_writer = getattr(rec, "writer", None)
        self.faults = FaultScheduler(faults, seed=cfg.harness.seed)
        self.faults.attach(self)

    # ------------------------------------------------------------------------------------------ building
    def _build_physics(self, cfg: Config) -> None:
        """The MuJoCo model of the arena and snake (perturbed physics applied), at the configured start."""
        marker_map = load_marker_map(cfg.localization.marker_map_file)  # the daemon's loader: one-line errors
        self.model = sim.build_model(marker_map, timestep_s=cfg.rates.physics_step_s, robot=cfg.robot)
        if any(k in self.perturb for k in PHYSICS_KNOBS):  # friction, mass, servos
            apply_physics(self.model, self.perturb, NominalPhysics.of(self.model))
        self.data = mujoco.MjData(self.model)
        self.idx = sim.SnakeIndex.of(self.model)
        x, y, yaw = cfg.harness.start
        sim.reset(self.model, self.data, self.idx, x, y, yaw)
        self.tick_s = 1.0 / cfg.rates.tick_hz
        self.substeps = sim.substeps(self.model, self.tick_s)

    def _open_serial_devices(self, cfg: Config, hil: dict[str, str]) -> tuple[str, str]:
        """The pan servo's and joint bus's twins, or under --hil a proxy to the real device: their ports."""
        # The drivers open stable links to the twins' ptys (like udev's /dev/serial/by-id names), so a twin can
        # be unplugged and replugged behind the same path.
        self._link_dir = tempfile.mkdtemp(prefix="snake-twins-")
        self.hil = _open_hil_proxies(cfg, hil, self._link_dir)  # device name → SerialProxy
        self.pan_twin = None if "pan" in self.hil else Ax12aTwin(
            servo_id=cfg.devices.pan.id, calibration=cfg.devices.pan,
            link_path=os.path.join(self._link_dir, "ax12a"))
        self.bus_twin = None if "joints" in self.hil else MaestroTwin(
            crc_enabled=cfg.devices.joints.crc, link_path=os.path.join(self._link_dir, "maestro"),
            **maestro_board_settings(cfg))
        pan_port = self.hil.get("pan", self.pan_twin).port_path
        joints_port = self.hil.get("joints", self.bus_twin).port_path
        return pan_port, joints_port

    def _make_camera(self, cfg: Config):
        """The rendering camera twin: at the configured size and rate unless perturbed; behind a librealsense
        software device for devices.camera.kind realsense (`--camera realsense`)."""
        cam = cfg.devices.camera  # the twin renders at the camera's size and rate
        if cam.kind == "realsense":
            camera_cls = AsyncRealsenseTwinCamera if self.realtime else RealsenseTwinCamera
        else:
            camera_cls = AsyncRenderedCamera if self.realtime else RenderedCamera
        # the daemon's config keeps its camera rate: a perturbed camera is one that differs from the config
        # the plain twin delivers the gyro itself (devices.camera.gyro_hz); the realsense twin pushes its own
        gyro = {} if cam.kind == "realsense" else {"gyro_hz": cam.gyro_hz}
        return camera_cls(self.model, self.data, self.idx.camera, cam.width, cam.height,
                          self.perturb.get("camera_fps", cam.fps), self.clock.now, seed=cfg.harness.seed,
                          latency_s=self.perturb.get("camera_latency_s", 0.0),
                          pose_noise_m=self.perturb.get("pose_noise_m", 0.0),
                          exposure_ms=self.perturb.get("exposure_ms", 0.0), **gyro)

    def _localisation(self, cfg: Config):
        """The daemon's localisation: in lock-step the worker on the simulated clock (modelled compute times);
        at real time the robot's own (the worker thread, or inline as the config says)."""
        scale = cfg.harness.compute_scale
        if self.realtime or cfg.localization.worker == "inline":
            return build_localisation(cfg, self.clock.now, scale)
        return LockstepWorker(build_localizer(cfg), self.clock.now, scale, CostModel.load())

    def _advance_worker(self) -> None:
        """Lock-step: the worker's work up to now, done here between ticks (never inside the daemon's tick)."""
        advance = getattr(self.daemon.loc, "advance", None)
        if advance is not None:
            advance(self.clock.now())

    def _daemon_camera(self, cfg: Config):
        """What the daemon reads: the twin itself, or the real librealsense driver on the twin's device."""
        if cfg.devices.camera.kind != "realsense":
            return self.camera
        self.camera.open()  # the twin renders from now on; the daemon opens the driver, which finds its device
        return build_camera(cfg, self.clock.now, devices=self.camera, system_clock=self.camera.system_clock)

    def _open_session(self, config_path: str, controller, record: bool, out_dir: str | None, log_stream):
        """(recorder, log) for the daemon: a run directory's session when recording, else a null recorder."""
        if record:
            card = getattr(controller, "card", None)
            self.session = open_session(self.cfg, self._config_copy(config_path), card, run_root=out_dir,
                                        stream=log_stream or sys.stderr, clock_now=self.clock.now, live=self.live)
        else:
            self.session = None
            self._log = structlog.get_logger("firmware_py")
        log = self.session.log if self.session else self._log
        rec = self.session.recorder if self.session else Recorder(None)
        return rec, log

    def _config_copy(self, config_path: str) -> str:
        """The run directory keeps the config as run, overrides included."""
        fd, path = tempfile.mkstemp(suffix=".yaml")
        with os.fdopen(fd, "w") as fh:
            yaml.safe_dump(config_to_dict(self.cfg), fh, sort_keys=False)
        self._tmp_config = path
        return path

    # ------------------------------------------------------------------------------------------ stepping
    def _feed_pan_state(self) -> None:
        if self.pan_twin is None:
            return  # a real servo reports its own state
        self.pan_twin.set_present(sim.pan_angle(self.data, self.idx),
                                  speed_rad_s=float(self.data.qvel[self.idx.pan_dof]))

    def _apply_commands(self) -> None:
        if self.bus_twin is not None:
            self.bus_twin.sync()
            q = self.bus_twin.angles_rad(self.sim_cals)
        else:  # hardware in the loop: the Maestro's targets, and its reported positions where polled
            q = self.hil["joints"].watcher.angles_rad(self.sim_cals)
        ok = np.isfinite(q)  # a channel that was never set (or switched off) keeps its last target
        self.data.ctrl[self.idx.joint_act[ok]] = q[ok]
        if self.pan_twin is not None:
            self.pan_twin.sync()
            if self.pan_twin.torque_active:  # enabled, and Torque Limit not zeroed by an alarm shutdown
                sim.set_pan_target(self.data, self.idx, self.pan_twin.goal_angle_rad)
        else:  # hardware in the loop: the simulated pan goes where the real servo says it is
            present = self.hil["pan"].watcher.present_angle_rad
            if present is not None:
                sim.set_pan_target(self.data, self.idx, present)

    def _record_truth(self) -> None:
        tr, d = self.truth, self.daemon
        x, y, yaw = sim.head_pose(self.data, self.idx)
        tr.t_s.append(self.clock.now())
        tr.xy.append((float(x), float(y)))
        tr.yaw.append(float(yaw))
        tr.pan_rad.append(sim.pan_angle(self.data, self.idx))
        tr.est_xy.append(None)  # filled by the next tick with the daemon's estimate for this very instant
        tr.marker_visible.append(bool(d.loc.last_detection_ids()) if d.located is not None else None)
        if self.truth_writer is not None:  # ground truth beside the daemon's telemetry, for `make analyze`
            # mono_s: the host's CLOCK_MONOTONIC, so a crash test can relate simulated time to the moment of a kill
            self.truth_writer.write("/truth", tr.t_s[-1], {"t_s": tr.t_s[-1], "x_m": tr.xy[-1][0],
                                                           "y_m": tr.xy[-1][1], "yaw_rad": tr.yaw[-1],
                                                           "pan_rad": tr.pan_rad[-1], "mono_s": time.monotonic()})
            self.truth_writer.write("/truth_pose", tr.t_s[-1], foxglove.pose_in_frame(
                self.truth_writer.wall_ns(tr.t_s[-1]), tr.xy[-1][0], tr.xy[-1][1], tr.yaw[-1]))
            if self.hil:
                self.truth_writer.write("/hil", tr.t_s[-1], {n: p.tick_record() for n, p in self.hil.items()})

    def tick(self) -> None:
        self.faults.apply(self.clock.now(), self)  # fault hooks for this instant, before the daemon sees it
        self._feed_pan_state()
        self.camera.capture()
        t_tick = self.clock.now()
        self._advance_worker()
        self.daemon.tick()
        self._advance_worker()  # the frame just handed over, if the worker was free
        est = self.daemon.head_xy(t_tick)  # what the daemon believed of the head at t_tick, the truth's instant
        self.truth.est_xy[-1] = None if est is None else (float(est[0]), float(est[1]))
        if self.daemon.policy_step_ran:  # the flag its /tick record carries, which analysis reads
            self.truth.head_cmd_rad.append(float(self.daemon.joint_cmd[0]))
            self.truth.policy_t_s.append(self.clock.now())
        self._apply_commands()
        mujoco.mj_step(self.model, self.data, nstep=self.substeps)
        # mj_step leaves positions, the camera and the sensors as its last forward pass saw them, a physics step
        # before the state it returns: the frame rendered next, the gyro and the truth would be 10 ms old while
        # the pan twin reads qpos now (a pan slewing at 6 rad/s: 0.06 rad between image and pan angle)
        mujoco.mj_forward(self.model, self.data)
        self.clock.advance(self.tick_s)
        self._record_truth()

    def run(self, on_tick=None) -> HarnessRun:
        """Until the daemon finishes or the configured duration; `on_tick(harness)` after every tick."""
        wall0 = time.perf_counter()
        self.daemon.open()
        self._record_truth()
        duration = self.cfg.harness.duration_s
        # real time: the same pacer as the daemon's own loop, on the host's monotonic clock
        host = MonotonicClock()
        self.pacer = (TickPacer(self.tick_s, host.now, host.sleep_until, spin_s=self.cfg.rates.tick_spin_ms * 1e-3)
                      if self.realtime else None)
        try:
            if self.pacer is not None:
                self.pacer.start()
            while not self.daemon.finished and self.clock.now() < duration - 1e-9:
                self.tick()
                if on_tick is not None:
                    on_tick(self)
                if self.pacer is not None:
                    self.pacer.wait()
            if not self.daemon.finished:
                self.daemon.go_safe("harness duration reached", code=0)
                self._apply_commands()
        finally:
            summary = harness_summary(self.cfg, self.truth, self.daemon.summary())
            summary["faults_injected"] = self.faults.injected(self)
            summary["perturb"] = self.perturb_applied()
            if self.hil:
                summary["hil"] = self.hil_summary()
            if self.pacer is not None:  # how late each tick started against its 50 Hz schedule
                summary["tick_start_late_p99_ms"] = self.pacer.lateness.percentile(99)
                summary["tick_start_late_max_ms"] = self.pacer.lateness.max_ms
                summary["tick_slots_skipped"] = self.pacer.skipped
            if self.session is not None:
                self.session.finish(summary)
            self.close()
        run_dir = str(self.session.run_dir.path) if self.session and self.session.run_dir else None
        return HarnessRun(self.cfg, self.daemon, self.truth, run_dir, time.perf_counter() - wall0, summary)

    def perturb_applied(self) -> dict:
        """The knobs as applied ({} = nominal), and the per-joint zero errors they made (rad, joint 1 first)."""
        out: dict = dict(self.perturb)
        if self.perturb.get("joint_zero_error_rad"):
            out["joint_zero_errors_rad"] = [float(e) for e in self.joint_zero_errors_rad]
        return out
    def hil_summary(self) -> dict:
        """Per real device: transactions, round trip p50/p99, error flags, command/report disagreements."""
        return {name: proxy.summary() for name, proxy in self.hil.items()}

    def close(self) -> None:
        self.daemon.dev.close_all()  # the camera twin too (its render worker, in real time)
        if self.camera is not self.daemon.dev.camera:  # --camera realsense: the driver above, the twin here
            self.camera.close()
        self.daemon.loc.close()
        for device in (self.pan_twin, self.bus_twin, *self.hil.values()):
            if device is not None:
                device.close()
        shutil.rmtree(self._link_dir, ignore_errors=True)
        if getattr(self, "_tmp_config", None):
            os.unlink(self._tmp_config)
            self._tmp_config = None


def _refuse_faults_on_real_devices(faults, hil: dict[str, str]) -> None:
    prefix = {"pan": "pan_", "joints": "joint_bus_"}
    for f in faults:
        for device in hil:
            if f.kind.startswith(prefix[device]):
                raise ValueError(f"--faults: {f.kind} is injected by the {device} twin, but --hil puts the real "
                                 f"{device} device on {hil[device]}")


def _open_hil_proxies(cfg: Config, hil: dict[str, str], link_dir: str) -> dict:
    proxies = {}
    try:
        if "pan" in hil:
            p = cfg.devices.pan
            watcher = Ax12aWatcher(p.id, p)  # devices.pan is a PanCalibration
            proxies["pan"] = SerialProxy("pan", hil["pan"], p.baud, watcher, link_path=os.path.join(link_dir, "hil-pan"))
        if "joints" in hil:
            j = cfg.devices.joints
            proxies["joints"] = SerialProxy("joints", hil["joints"], j.baud, MaestroWatcher(crc_enabled=j.crc),
                                            link_path=os.path.join(link_dir, "hil-joints"))
    except BaseException:
        for proxy in proxies.values():
            proxy.close()
        raise
    return proxies


def run_harness(config_path: str = DEFAULT_CONFIG, out_dir: str | None = None, record: bool = True,
                realtime: bool = False, log_stream=None, live: str | None = None, **overrides) -> HarnessRun:
    cfg = with_overrides(load_config(config_path), **overrides)
    return Harness(cfg, config_path, out_dir, record, log_stream, realtime, live=live).run()


def harness_summary(cfg: Config, truth: Truth, daemon_summary: dict) -> dict:
    """The --json summary, from the TRUE head positions (sim_harness.metrics.run_summary); the
    daemon's own summary is kept under `daemon`."""
    figures = run_summary(truth.t_s, truth.xy, truth.head_cmd_rad, parse_path(cfg.task.path),
                          cfg.task.target_distance_m, est_xy=truth.est_xy,
                          reached_target=daemon_summary["final_state"] == State.GOAL.value,
                          pan_rad=truth.pan_rad, marker_seen=[v for v in truth.marker_visible if v is not None],
                          join_band_m=cfg.task.join_band_m)
    return {
        "path": cfg.task.path,
        "controller": cfg.controller.kind,
        "duration_s": float(truth.t_s[-1] - truth.t_s[0]) if truth.t_s else 0.0,
        **figures,
        "tick_p99_ms": daemon_summary["tick_p99_ms"],
        "deadline_misses": daemon_summary["deadline_misses"],
        "compute_scale": cfg.harness.compute_scale,
        "pose_age_p50_ms": daemon_summary["pose_age_p50_ms"],
        "pose_age_p99_ms": daemon_summary["pose_age_p99_ms"],
        "final_state": daemon_summary["final_state"],
        "faults": daemon_summary.get("faults", {}),  # the faults that stopped the robot, by kind
        "faults_seen": daemon_summary.get("faults_seen", {}),  # every fault condition the daemon noticed
        "faults_injected": {},  # filled in by Harness.run: what the harness injected, by --faults kind
        "daemon": daemon_summary,
    }

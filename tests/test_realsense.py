"""The RealSense driver through real librealsense: the harness's software-device twin feeds rendered frames
and the simulated gyro into a real pyrealsense2 software device, which the unchanged driver opens, configures
and streams from (skipped where pyrealsense2 does not install)."""
from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import pytest

rs = pytest.importorskip("pyrealsense2", reason="pyrealsense2 (the `realsense` extra) is not installed here")

from firmware_py.config import load_config  # noqa: E402
from firmware_py.daemon.clock import SimClock  # noqa: E402
from firmware_py.devices.base import DeviceConfigError, DeviceNotFound  # noqa: E402
from firmware_py.devices.realsense import RealsenseCamera  # noqa: E402
from firmware_py.devices.realsense.camera import read_factory_intrinsics  # noqa: E402
from sim_harness import model as sim  # noqa: E402
from sim_harness.harness import DEFAULT_CONFIG, Harness, with_overrides  # noqa: E402
from sim_harness.twins.realsense_twin import SERIAL, RealsenseTwinCamera  # noqa: E402

pytestmark = pytest.mark.render
W, H, FPS = 640, 480, 10
TICK_S = 0.02


class Rig:
    """MuJoCo, the clock, the twin and the real driver, stepped in lock-step as the harness does."""

    def __init__(self, gyro_hz: int = 200, latency_s: float = 0.0, exposure_ms: float = 5.0, fps: float = FPS,
                 gyro_noise: bool = True, **driver):
        import mujoco

        self.model = sim.build_model()
        self.data = mujoco.MjData(self.model)
        self.idx = sim.SnakeIndex.of(self.model)
        sim.reset(self.model, self.data, self.idx, -0.25, 2.0, math.pi)
        self.clock = SimClock()
        self.twin = RealsenseTwinCamera(self.model, self.data, self.idx.camera, W, H, FPS, self.clock.now,
                                        seed=3, latency_s=latency_s, gyro_noise=gyro_noise)
        self.twin.open()
        self.cam = RealsenseCamera(driver.pop("serial", ""), width=W, height=H, fps=fps, exposure_ms=exposure_ms,
                                   gain=driver.pop("gain", 32.0), gyro_hz=gyro_hz, clock=self.clock.now,
                                   devices=self.twin, system_clock=self.twin.system_clock, **driver)

    def tick(self, physics: bool = True):
        import mujoco

        self.twin.capture()
        frame = self.cam.read_latest(0.0)
        if physics:
            mujoco.mj_step(self.model, self.data, nstep=2)
        self.clock.advance(TICK_S)
        return frame

    def close(self):
        self.cam.close()
        self.twin.close()


@pytest.fixture
def rig(request):
    r = Rig(**getattr(request, "param", {}))
    r.cam.open()
    yield r
    r.close()


def test_a_software_sensor_delivers_before_on_video_frame_returns(rig):
    """Lock-step runs rely on it: the frame pushed before the tick is the driver's within the same tick."""
    for _ in range(20):
        before = rig.cam.frames_received
        pushed = rig.twin.frames_pushed
        rig.twin.capture()
        assert rig.cam.frames_received - before == rig.twin.frames_pushed - pushed
        rig.clock.advance(TICK_S)


def test_frames_come_at_the_configured_mode_once_each_stamped_at_mid_exposure(rig):
    frames = [f for f in (rig.tick() for _ in range(50)) if f is not None]
    assert len(frames) == pytest.approx(50 * TICK_S * FPS, abs=1)
    assert all(f.image.shape == (H, W, 3) and f.image.dtype == np.uint8 for f in frames)
    ids = [f.frame_id for f in frames]
    assert ids == sorted(set(ids)) and ids[0] == 1
    # the twin renders at the middle of the exposure, every 1/FPS s from 0; the driver maps the device's global
    # timestamp of the readout (exposure/2 later) back to that instant on the daemon's clock
    expected = np.arange(len(frames)) / FPS
    assert np.max(np.abs(np.array([f.stamp_s for f in frames]) - expected)) < 1e-6


@pytest.mark.parametrize("rig", [{"latency_s": 0.06}], indirect=True)
def test_a_late_frame_keeps_its_exposure_stamp(rig):
    """A frame that reaches the host 60 ms after its exposure is stamped with the exposure, not the arrival."""
    got = []
    for _ in range(40):
        f = rig.tick()
        if f is not None:
            got.append((rig.clock.now() - TICK_S, f.stamp_s))
    arrival, stamp = np.array(got).T
    assert np.all(arrival - stamp >= 0.06 - 1e-6) and np.max(np.abs(stamp - np.round(stamp * FPS) / FPS)) < 1e-6


@pytest.mark.parametrize("rig", [{"exposure_ms": 7.3, "gain": 40.0}], indirect=True)
def test_manual_exposure_and_gain_are_written_to_the_colour_sensor(rig):
    color = rig.twin.twin_device.color
    assert color.get_option(rs.option.enable_auto_exposure) == 0
    assert color.get_option(rs.option.exposure) == 73  # 100 µs units
    assert color.get_option(rs.option.gain) == 40
    assert rig.cam.exposure_ms_applied == pytest.approx(7.3)


def test_a_mode_the_camera_lacks_names_what_it_offers():
    r = Rig(fps=30)
    try:
        with pytest.raises(DeviceConfigError, match=r"at 30 fps; the camera offers 640x480@10"):
            r.cam.open()
    finally:
        r.close()


def test_an_exposure_outside_the_sensor_range_is_refused():
    r = Rig(exposure_ms=2000.0)
    try:
        with pytest.raises(DeviceConfigError, match=r"exposure .*20000 outside the sensor's 1\.\.10000"):
            r.cam.open()
    finally:
        r.close()


def test_no_device_with_that_serial_is_device_not_found():
    r = Rig(serial="000000000000")
    try:
        with pytest.raises(DeviceNotFound, match="serial 000000000000"):
            r.cam.open()
    finally:
        r.close()


@pytest.mark.parametrize("rig", [{"gyro_hz": 400, "gyro_noise": False}], indirect=True)
def test_the_gyro_streams_at_its_rate_with_the_camera_yaw_rate(rig):
    """Turning the pan at 1 rad/s on a still head: 400 samples a second, yaw rate +1 rad/s (mount z up)."""
    rig.data.ctrl[rig.idx.pan_act] = 2.0
    samples = []
    for _ in range(60):
        rig.tick()
        samples += rig.cam.read_gyro()
    t = np.array([s.stamp_s for s in samples])
    assert np.allclose(np.diff(t), 1 / 400, atol=1e-6) and len(samples) == round(59 * TICK_S * 400)  # the first capture starts the grid
    true_rate = [rig.data.qvel[rig.idx.pan_dof]]  # the pan's rate now; the head stands still
    assert samples[-1].yaw_rate_rad_s == pytest.approx(true_rate[0], abs=0.05)
    assert samples[-1].rate_xyz_rad_s[2] == samples[-1].yaw_rate_rad_s
    assert max(abs(s.yaw_rate_rad_s) for s in samples) > 0.5


@pytest.mark.parametrize("rig", [{"gyro_hz": 0}], indirect=True)
def test_no_gyro_configured_means_no_samples(rig):
    for _ in range(20):
        rig.tick()
    assert rig.cam.read_gyro() == [] and not rig.cam.has_gyro


def test_the_gyro_noise_is_the_bmi055s_at_rest(rig):
    samples = []
    for _ in range(250):  # 5 s at 200 Hz = 1000 samples of a camera held still (no physics step: true rate 0)
        rig.tick(physics=False)
        samples += rig.cam.read_gyro()
    z = np.array([s.yaw_rate_rad_s for s in samples])
    sigma = math.radians(0.014) * math.sqrt(200 / 2)  # the data sheet's noise density over the Nyquist band
    assert np.std(z) == pytest.approx(sigma, rel=0.15)
    assert abs(np.mean(z)) < math.radians(1.5)  # a turn-on bias, within the data sheet's ±1 °/s (3σ) and drift


def test_unplug_and_replug_reconnects_with_backoff():
    r = Rig(silence_timeout_s=0.3, reconnect_backoff_s=(0.01, 0.05))
    r.cam.open()
    try:
        before = [f for f in (r.tick() for _ in range(10)) if f is not None]
        r.twin.unplug()
        for _ in range(25):  # 0.5 s of simulated time without frames: over the silence timeout
            assert r.tick() is None
        assert not r.cam.connected and isinstance(r.cam.last_error, DeviceNotFound)  # retrying, not there yet
        r.twin.replug()
        deadline = time.monotonic() + 30.0  # the reconnect thread's backoff is wall time; wait for it, bounded
        while r.cam.reconnects == 0 and time.monotonic() < deadline:
            time.sleep(0.01)
        frames = [f for f in (r.tick() for _ in range(20)) if f is not None]
        assert r.cam.connected and r.cam.reconnects == 1 and frames
        assert frames[0].frame_id > before[-1].frame_id  # ids keep increasing across the reconnect
    finally:
        r.close()


def test_factory_intrinsics_are_the_rendered_cameras(rig):
    f = read_factory_intrinsics(SERIAL, width=W, height=H, devices=rig.twin)
    fx, fy, cx, cy = sim.camera_intrinsics(rig.model, rig.idx, W, H)
    assert (f.fx, f.fy, f.cx, f.cy) == pytest.approx((fx, fy, cx, cy), abs=1e-3)
    assert f.serial == SERIAL and f.model == "inverse_brown_conrady"


def test_the_daemon_runs_through_librealsense_in_the_harness():
    """`sim_harness run --camera realsense`: the unchanged daemon localises from the frames the driver got."""
    cfg = with_overrides(load_config(DEFAULT_CONFIG), controller="los", path="circle:r=2",
                         start=(-0.25, 2.0, 3.1416), duration=12.0, camera="realsense")
    h = Harness(cfg, DEFAULT_CONFIG, record=False)
    run = h.run()
    s = run.summary
    assert type(run.daemon.dev.camera).__name__ == "RealsenseCamera"
    assert s["marker_visible_frac"] > 0.9 and s["localization_error_mean_m"] < 0.03
    assert s["faults_seen"].get("camera_frame_late", 0) <= 1 and s["final_state"] == "safe"


def test_realsense_config_checks_exposure_against_the_frame_period():
    from firmware_py.config import ConfigError, config_to_dict, load_config_dict

    data = config_to_dict(load_config(DEFAULT_CONFIG))
    data["devices"]["camera"].update(kind="realsense", fps=30, exposure_ms=40.0)
    with pytest.raises(ConfigError, match=r"devices\.camera\.exposure_ms: expected ≤ the frame period 33\.3333 ms"):
        load_config_dict(data, "robot.yaml", require_files=False)
    data["devices"]["camera"].update(exposure_ms=20.0)
    cfg = load_config_dict(data, "robot.yaml", require_files=False)
    assert dataclasses.asdict(cfg.devices.camera)["exposure_ms"] == 20.0


def _intrinsics_file(tmp_path, fx: float, cx: float):
    from firmware_py.localization.intrinsics import CameraIntrinsics, write_intrinsics

    path = str(tmp_path / "intr.yaml")
    write_intrinsics(path, CameraIntrinsics(fx, fx, cx, 239.5, (0.0,) * 5, W, H, 0.3, "2026-12-22"))
    return path


@pytest.mark.parametrize("fx, cx, ok", [(None, 319.5, True), (0.9, 319.5, False), (None, 340.0, False)])
def test_check_compares_the_configured_intrinsics_with_the_factory_ones(tmp_path, fx, cx, ok):
    from firmware_py.preflight import check_camera

    r = Rig()
    try:
        factory_fx = sim.camera_intrinsics(r.model, r.idx, W, H)[0]
        cfg = load_config(DEFAULT_CONFIG)
        loc = dataclasses.replace(cfg.localization,
                                  intrinsics_file=_intrinsics_file(tmp_path, factory_fx * (fx or 1.0), cx))
        cam = dataclasses.replace(cfg.devices.camera, kind="realsense", exposure_ms=2.0)
        cfg = cfg.replace(localization=loc, devices=dataclasses.replace(cfg.devices, camera=cam))

        def wait(s):  # the twin makes a frame when its clock says one is due
            r.clock.advance(s)
            r.twin.capture()

        row = check_camera(cfg, r.clock.now, wait=wait, devices=r.twin, system_clock=r.twin.system_clock)
        assert row.ok is ok, row.detail
        assert row.figures["has_gyro"] and row.figures["exposure_ms"] == pytest.approx(2.0)
        assert ("another camera's file?" in row.detail) is (not ok)
    finally:
        r.twin.close()


def test_calibration_writes_the_factory_intrinsics_in_our_format(tmp_path, capsys):
    from calibration.__main__ import main
    from firmware_py.localization.intrinsics import camera_info_path, load_intrinsics

    r = Rig()
    try:
        out = str(tmp_path / "factory.yaml")
        assert main(["intrinsics", "--from-device", SERIAL, "--out", out], realsense_devices=r.twin) == 0
        intr = load_intrinsics(out)
        fx, fy, cx, cy = sim.camera_intrinsics(r.model, r.idx, W, H)
        assert (intr.fx, intr.fy, intr.cx, intr.cy, intr.width, intr.height) == pytest.approx((fx, fy, cx, cy, W, H))
        assert load_intrinsics(camera_info_path(out)).fx == pytest.approx(fx)
        assert SERIAL in capsys.readouterr().out
        assert main(["intrinsics", "--from-device", "nope", "--out", out], realsense_devices=r.twin) == 2
    finally:
        r.twin.close()

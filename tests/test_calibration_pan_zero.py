"""Pan zero in the harness: the real AX-12A driver against its twin, whose mounting zero is deliberately off the
config's, the MuJoCo robot square in front of a marker board, frames rendered from head_cam, physics stepped
while the pan moves. The routine must find the twin's zero within 1°, and write it into the config."""

import math
import shutil
import subprocess
import sys
from pathlib import Path

import mujoco
import pytest
import yaml

from calibration.__main__ import main
from calibration.pan_zero import PanSample, PanZeroError, check, fit, measure_pan_zero
from firmware_py.config import load_config
from firmware_py.daemon.factory import build_pan
from firmware_py.devices.dynamixel import Ax12aPanAxis, PanCalibration
from firmware_py.devices.dynamixel.ax12a_table import TICKS_PER_RAD
from firmware_py.localization.detector import TagDetector
from firmware_py.localization.intrinsics import CameraIntrinsics, write_intrinsics
from sim_harness import model as sim
from sim_harness.twins import Ax12aTwin
from sim_harness.twins.camera import RenderedCamera

pytestmark = pytest.mark.render

ROOT = Path(__file__).resolve().parents[1]
W, H = 640, 480
TICK_S = 0.02  # the daemon's 50 Hz
TAG_M = 0.16
# The jig: head point at the origin facing +x, the board 0.8 m ahead on the head's centre line, facing it.
JIG_MAP = {"tag_family": "tag36h11", "tag_size_m": TAG_M,
           "markers": [{"id": 3, "position_m": [0.8, 0.0, 0.14], "facing_yaw_rad": math.pi}]}
CONFIG_ZERO = 512


class SimRig:
    """MuJoCo + the AX twin + a rendering camera; `sleep(dt)` is time passing: physics steps, frames render."""

    def __init__(self, twin_zero_ticks: float, twin_direction: int = 1, head_yaw_rad: float = 0.0, fps: float = 15.0):
        self.model = sim.build_model(JIG_MAP, timestep_s=0.01)
        self.data = mujoco.MjData(self.model)
        self.idx = sim.SnakeIndex.of(self.model)
        sim.reset(self.model, self.data, self.idx, 0.0, 0.0, head_yaw_rad)
        self.t = 0.0
        self.twin = Ax12aTwin(calibration=PanCalibration(twin_zero_ticks, twin_direction))
        self.camera = RenderedCamera(self.model, self.data, self.idx.camera, W, H, fps, self.clock)
        f, _, _, _ = sim.camera_intrinsics(self.model, self.idx, W, H)
        # MuJoCo's principal point is (W − 1)/2, (H − 1)/2 in OpenCV's convention (tests/test_calibration_rendered.py)
        self.intrinsics = CameraIntrinsics(f, f, (W - 1) / 2, (H - 1) / 2, (), W, H)

    def clock(self) -> float:
        return self.t

    def sleep(self, dt: float) -> None:
        for _ in range(max(1, round(dt / TICK_S))):
            self.twin.set_present(sim.pan_angle(self.data, self.idx), speed_rad_s=float(self.data.qvel[self.idx.pan_dof]))
            self.twin.sync()
            if self.twin.torque_active:
                sim.set_pan_target(self.data, self.idx, self.twin.goal_angle_rad)
            mujoco.mj_step(self.model, self.data, nstep=2)
            self.t += TICK_S
            self.camera.capture()

    def close(self) -> None:
        self.camera.close()
        self.twin.close()


@pytest.fixture
def rig_factory():
    rigs = []

    def make(*args, **kw):
        rigs.append(SimRig(*args, **kw))
        return rigs[-1]

    yield make
    for r in rigs:
        r.close()


def pan_driver(cfg, rig: SimRig) -> Ax12aPanAxis:
    """The daemon's driver as the config builds it, on the twin's pty, with a reply timeout that tolerates a
    loaded test machine (the twin answers from a thread that a busy CPU may not run for a while)."""
    p = build_pan(cfg, rig.twin.port_path)
    return Ax12aPanAxis(p.port, baud=p.baud, servo_id=p.servo_id, calibration=p.calibration,
                        min_angle_rad=p.min_angle_rad, max_angle_rad=p.max_angle_rad, reply_timeout_s=0.5)


def config_tree(tmp_path: Path, rig: SimRig, direction: int = 1) -> Path:
    """robot.yaml as shipped, beside intrinsics and a marker map for the simulated camera and jig."""
    d = tmp_path / "firmware_py" / "configs"
    d.mkdir(parents=True)
    text = (ROOT / "firmware_py" / "configs" / "robot.yaml").read_text()
    if direction != 1:
        text = text.replace("zero_ticks: 512, direction: 1,", f"zero_ticks: 512, direction: {direction},")
    (d / "robot.yaml").write_text(text)
    (tmp_path / "policies").mkdir()
    shipped = yaml.safe_load((ROOT / "firmware_py" / "configs" / "robot.yaml").read_text())["controller"]["policy_file"]
    (tmp_path / "policies" / Path(shipped).name).write_bytes(b"")  # the policy robot.yaml names: only its existence is checked
    write_intrinsics(str(d / "intrinsics_d435i_640x480.yaml"), rig.intrinsics)
    (d / "markers_arena.yaml").write_text(yaml.safe_dump(JIG_MAP))
    return d / "robot.yaml"


def true_offset_deg(twin_zero: float) -> float:
    return math.degrees((twin_zero - CONFIG_ZERO) / TICKS_PER_RAD)


def test_cli_recovers_offset_zero_and_writes_it(tmp_path, rig_factory, capsys):
    rig = rig_factory(CONFIG_ZERO + 12)  # the servo horn is 12 ticks (3.5°) off the config's zero
    cfg_path = config_tree(tmp_path, rig)
    before = cfg_path.read_text()
    cfg = load_config(str(cfg_path))
    lines = []
    rc = main(["pan-zero", "--config", str(cfg_path), "--write", "--yes"], pan=pan_driver(cfg, rig),
              camera=rig.camera, sleep=rig.sleep, clock=rig.clock, say=lines.append)
    out = "\n".join(lines)
    assert rc == 0, out + capsys.readouterr().err
    assert "wrote devices.pan.zero_ticks: 512 -> 524" in out
    assert load_config(str(cfg_path)).devices.pan.zero_ticks == 524
    changed = [(a, b) for a, b in zip(before.splitlines(), cfg_path.read_text().splitlines()) if a != b]
    assert changed == [(a, a.replace("zero_ticks: 512", "zero_ticks: 524")) for a, _ in changed] and len(changed) == 1
    # the routine left the pan at the (old) configured zero
    assert abs(rig.twin.goal_ticks - CONFIG_ZERO) <= 1


@pytest.mark.parametrize("offset_ticks,method", [(12, "theta"), (-17, "bearing")])
def test_measurement_within_one_degree(rig_factory, offset_ticks, method):
    rig = rig_factory(CONFIG_ZERO + offset_ticks)
    pan = Ax12aPanAxis(rig.twin.port_path, calibration=PanCalibration(CONFIG_ZERO, 1), reply_timeout_s=0.5)
    det = TagDetector("tag36h11", quad_decimate=1.0)
    rig.camera.open()
    pan.open()
    try:
        pan.torque(True)
        r = measure_pan_zero(pan, rig.camera, det, rig.intrinsics, TAG_M, camera_ahead_m=0.03, method=method,
                             sleep=rig.sleep, clock=rig.clock, say=lambda s: None)
    finally:
        pan.close()
        det.close()
    err = math.degrees(r.offset_rad) - true_offset_deg(CONFIG_ZERO + offset_ticks)
    print(f"pan zero, {method}: offset {offset_ticks} ticks = {true_offset_deg(CONFIG_ZERO + offset_ticks):+.3f}°, "
          f"recovered {math.degrees(r.offset_rad):+.3f}° (error {err:+.3f}°), residual "
          f"{math.degrees(r.residual_rad):.3f}°, slope {r.slope:.3f}, other method "
          f"{math.degrees(r.other_offset_rad):+.3f}°, zero {r.zero_ticks:.2f} ticks")
    assert abs(err) < 1.0
    assert abs(err) < 0.3  # measured: 0.03° (theta), 0.00° (bearing)
    assert r.zero_ticks_int == CONFIG_ZERO + offset_ticks
    assert len(r.samples) == 7 and not r.missed_deg
    check(r, math.radians(140))  # accepted as is


def test_wrong_direction_is_refused_and_nothing_written(tmp_path, rig_factory):
    rig = rig_factory(CONFIG_ZERO)  # the servo turns the camera counter-clockwise for growing ticks...
    cfg_path = config_tree(tmp_path, rig, direction=-1)  # ...but the config says the opposite
    before = cfg_path.read_text()
    cfg = load_config(str(cfg_path))
    lines = []
    rc = main(["pan-zero", "--config", str(cfg_path), "--write", "--yes", "--positions=-10,0,10"],
              pan=pan_driver(cfg, rig), camera=rig.camera, sleep=rig.sleep, clock=rig.clock,
              say=lines.append)
    assert rc == 3
    assert cfg_path.read_text() == before


def test_marker_out_of_view_is_refused(tmp_path, rig_factory, capsys):
    rig = rig_factory(CONFIG_ZERO, head_yaw_rad=math.pi, fps=4.0)  # facing away from the board
    cfg_path = config_tree(tmp_path, rig)
    before = cfg_path.read_text()
    cfg = load_config(str(cfg_path))
    rc = main(["pan-zero", "--config", str(cfg_path), "--write", "--yes", "--positions=-5,0,5", "--frames", "2"],
              pan=pan_driver(cfg, rig), camera=rig.camera, sleep=rig.sleep, clock=rig.clock,
              say=lambda s: None)
    err = capsys.readouterr().err
    assert rc == 3 and "seen at only 0 of 3" in err
    assert cfg_path.read_text() == before


def test_fit_and_checks_on_made_up_samples():
    """The algebra without rendering: δ, slope, and each refusal."""
    cal = PanCalibration(512, 1)
    delta = math.radians(2.0)

    def samples(slope=1.0, noise=0.0, gap=0.0):
        out = []
        for k, deg in enumerate((-15, -5, 5, 15)):
            p = math.radians(deg)
            true = slope * (p - delta)
            n = noise * (-1) ** k
            out.append(PanSample(p, -true + n, 0.0, true + gap, 5, 0, 1.0))
        return out

    r = fit(samples(), cal)
    assert abs(r.offset_rad - delta) < 1e-12 and abs(r.slope - 1) < 1e-12 and r.residual_rad < 1e-12
    assert abs(r.zero_ticks - (512 + delta * TICKS_PER_RAD)) < 1e-9
    check(r, math.radians(140))
    with pytest.raises(PanZeroError, match="wrong sign"):
        check(fit(samples(slope=-1.0), cal), math.radians(140))
    with pytest.raises(PanZeroError, match="residual"):
        check(fit(samples(noise=math.radians(2)), cal), math.radians(140))
    with pytest.raises(PanZeroError, match="disagree"):
        check(fit(samples(gap=math.radians(3)), cal), math.radians(140))
    big = [PanSample(s.pan_rad, s.theta_ac_rad + math.radians(12), 0, s.bearing_rad - math.radians(12), 5, 0, 1)
           for s in samples()]
    with pytest.raises(PanZeroError, match="more than 10°"):
        check(fit(big, cal), math.radians(140))
    big = [PanSample(s.pan_rad, s.theta_ac_rad + math.radians(7), 0, s.bearing_rad - math.radians(7), 5, 0, 1)
           for s in samples()]
    with pytest.raises(PanZeroError, match="pan range"):  # 9° off: a ±150° range no longer fits in 0..1023
        check(fit(big, cal), math.radians(150))


def test_help_lists_the_device_commands():
    for cmd in ("pan-zero", "servo-trim"):
        r = subprocess.run([sys.executable, "-m", "calibration", cmd, "--help"], cwd=ROOT, capture_output=True,
                           text=True, timeout=60, check=False)
        assert r.returncode == 0 and "--config" in r.stdout and "--write" in r.stdout


def test_bad_config_is_exit_2(tmp_path, capsys):
    p = tmp_path / "robot.yaml"
    shutil.copy(ROOT / "firmware_py" / "configs" / "robot.yaml", p)  # its relative files are not beside it
    assert main(["pan-zero", "--config", str(p), "--yes"]) == 2
    assert "--config" in capsys.readouterr().err

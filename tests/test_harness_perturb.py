"""`python -m sim_harness run --perturb`: bad input is one line and exit 2; each knob reaches the harness's
physics, servo twin calibration or camera twin; the summary records what was applied."""
import json

import mujoco
import numpy as np
import pytest

from firmware_py.config import load_config
from firmware_py.daemon.clock import SimClock
from firmware_py.devices.maestro import JointCalibration
from sim_harness import model as sim
from sim_harness.__main__ import main
from sim_harness.harness import DEFAULT_CONFIG, Harness, _sim_calibrations, run_harness, with_overrides
from sim_harness.twins.camera import RenderedCamera, jittered_camera


@pytest.mark.parametrize("spec, words", [
    ("mass=nan", ["mass", "'nan'"]),
    ("friction=0.5", ["unknown knob 'friction'"]),
    ("camera_fps=500", ["camera_fps", "[1, 60]"]),
    ("servo_speed", ["KEY=VALUE"]),
])
def test_bad_perturb_is_one_line_and_exit_2(capsys, tmp_path, spec, words):
    code = main(["run", "--controller", "los", "--duration", "1", "--out", str(tmp_path), "--perturb", spec])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "\n" not in err and err.startswith("error: --perturb")
    for w in words:
        assert w in err
    assert not list(tmp_path.iterdir())  # refused before a run directory was made


def test_json_summary_records_what_was_applied(capsys, tmp_path):
    code = main(["run", "--controller", "los", "--path", "line:y=0.3", "--duration", "2", "--out", str(tmp_path),
                 "--json", "--perturb", "mass=1.2,camera_latency_s=0.06,camera_fps=20,joint_zero_error_rad=0.03"])
    assert code == 0
    summary = json.loads(capsys.readouterr().out)
    p = summary["perturb"]
    assert {k: p[k] for k in ("mass", "camera_latency_s", "camera_fps", "joint_zero_error_rad")} == \
        {"mass": 1.2, "camera_latency_s": 0.06, "camera_fps": 20.0, "joint_zero_error_rad": 0.03}
    assert len(p["joint_zero_errors_rad"]) == 8 and max(map(abs, p["joint_zero_errors_rad"])) == pytest.approx(0.03)
    with open(f"{summary['run_dir']}/summary.json") as fh:
        assert json.load(fh)["perturb"] == p
    assert run_harness(record=False, controller="los", path="line:y=0.3", duration=0.2).summary["perturb"] == {}


def _harness(tmp_path, perturb):
    cfg = with_overrides(load_config(DEFAULT_CONFIG), controller="los", path="line:y=0.3", duration=4.0,
                         perturb=perturb)
    return Harness(cfg, DEFAULT_CONFIG, str(tmp_path), record=False)


def test_physics_knobs_change_the_harness_model(tmp_path):
    nominal = _harness(tmp_path / "a", "")
    h = _harness(tmp_path / "b", "mass=1.3,lateral_friction=0.5,servo_speed=0.6,servo_torque=0.8")
    try:
        head = nominal.idx.module_bodies[0]
        assert h.model.body_subtreemass[head] == pytest.approx(1.3 * nominal.model.body_subtreemass[head])
        assert np.allclose(h.model.pair_friction[:, 0], 0.5)
        j = nominal.idx.joint_dof
        assert np.allclose(h.model.dof_damping[j], nominal.model.dof_damping[j] * 0.8 / 0.6)
        assert np.allclose(h.model.actuator_forcerange[h.idx.joint_act], [[-1.28, 1.28]] * 8)
    finally:
        nominal.close()
        h.close()


def test_joint_zero_error_offsets_the_simulated_servos():
    """The daemon's calibration encodes q; the simulated servo, whose zero is off, goes to q + error."""
    cfg = load_config(DEFAULT_CONFIG)
    errors = np.linspace(-0.05, 0.05, 8)
    sim_cals = _sim_calibrations(cfg, errors)
    for c, cal, e in zip(cfg.devices.joints.channels, sim_cals, errors):
        daemon_cal = JointCalibration(c.channel, c.neutral_us, c.us_per_rad, c.direction, c.min_us, c.max_us)
        for q in (-0.4, 0.0, 0.3):
            assert cal.angle_rad(daemon_cal.pulse_us(q)) == pytest.approx(q + e, abs=1e-12)


@pytest.fixture(scope="module")
def scene():
    m = sim.build_model({"tag_size_m": 0.24, "markers": [{"id": 0, "position_m": [2.0, 0.0, 0.25],
                                                          "facing_yaw_rad": np.pi}]})
    d = mujoco.MjData(m)
    idx = sim.SnakeIndex.of(m)
    sim.reset(m, d, idx)
    return m, d, idx


def test_camera_latency_holds_frames_in_transit(scene):
    m, d, idx = scene
    clock = SimClock()
    cam = RenderedCamera(m, d, idx.camera, 64, 48, 20.0, clock.now, latency_s=0.06)
    cam.open()
    try:
        got = []
        for _ in range(30):  # 0.6 s of 20 ms ticks
            cam.capture()
            f = cam.read_latest(0.0)
            if f is not None:
                got.append((clock.now(), f.stamp_s))
            clock.advance(0.02)
    finally:
        cam.close()
    arrivals, stamps = np.array(got).T
    assert np.allclose(arrivals - stamps, 0.06)  # stamped at exposure, handed over 60 ms later
    # exposures fall on ticks at the 20 fps schedule (0, 0.06, 0.10, 0.16, ...): 50 ms apart on average
    assert np.diff(stamps).mean() == pytest.approx(0.05, abs=0.003) and len(got) == 11


def test_pose_noise_jitters_the_render_camera_only(scene):
    _, d, idx = scene
    pos, mat = d.cam_xpos[idx.camera].copy(), d.cam_xmat[idx.camera].copy()
    with jittered_camera(d, idx.camera, 0.01, -0.02, 0.1):
        assert np.allclose(d.cam_xpos[idx.camera] - pos, [0.01, -0.02, 0.0])
        fwd = -d.cam_xmat[idx.camera].reshape(3, 3)[:, 2]  # a MuJoCo camera looks along its −z
        fwd0 = -mat.reshape(3, 3)[:, 2]
        assert np.arctan2(fwd[1], fwd[0]) - np.arctan2(fwd0[1], fwd0[0]) == pytest.approx(0.1)
    assert np.array_equal(d.cam_xpos[idx.camera], pos) and np.array_equal(d.cam_xmat[idx.camera], mat)


def test_pose_noise_reaches_the_daemons_fixes():
    """The unchanged localiser, fed frames from a jittered camera, holds a noisier head pose."""
    runs = {noise: run_harness(record=False, controller="los", path="line:y=0.3", duration=4.0,
                               perturb=f"pose_noise_m={noise}") for noise in (0.0, 0.02)}
    quiet, noisy = (runs[n].summary["localization_error_mean_m"] for n in (0.0, 0.02))
    assert noisy > quiet + 0.008  # σ 2 cm on x and y: mean error ~2.5 cm on top of the localiser's own

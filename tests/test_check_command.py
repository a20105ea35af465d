"""`python -m firmware_py check`: the pre-flight loads what `run` would use and opens each device with the
real drivers; `--exercise` moves the pan and the joints and reads them back."""
import json
import math
import os

import pytest
import yaml

from firmware_py.cli import main
from firmware_py.config import load_config, read_config_tree
from firmware_py.preflight import ExerciseSettings, check_joints, check_pan
from sim_harness.twins import Ax12aTwin, MaestroTwin
from sim_harness.twins.maestro_twin import ROBOT_BOARD

POLICY = os.path.abspath("policies/hierarchical.onnx")


def _config(tmp_path, pan_port, joints_port, **changes):
    data = read_config_tree("sim_harness/configs/harness.yaml")  # robot.yaml under the harness's changes
    data["devices"]["pan"]["port"] = pan_port
    data["devices"]["pan"]["timeout_s"] = 0.2
    data["devices"]["joints"]["port"] = joints_port
    data["devices"]["camera"] = {"kind": "v4l2", "device": "/dev/video-absent", "width": 640, "height": 480,
                                 "fps": 30, "timeout_s": 0.2}
    data["localization"]["intrinsics_file"] = os.path.abspath("firmware_py/configs/intrinsics_d435i_640x480.yaml")
    data["localization"]["marker_map_file"] = os.path.abspath("firmware_py/configs/markers_arena.yaml")
    data["controller"]["policy_file"] = POLICY
    data["logging"]["run_root_dir"] = str(tmp_path / "runs")
    for dotted, value in changes.items():
        node = data
        *parents, leaf = dotted.split(".")
        for key in parents:
            node = node[key]
        node[leaf] = value
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(data))
    return str(path)


@pytest.fixture
def twins():
    with Ax12aTwin(servo_id=1, moves_itself=True) as pan, MaestroTwin(crc_enabled=True, **ROBOT_BOARD) as bus:
        yield pan, bus


def test_check_reports_every_file_and_device(tmp_path, capsys, twins):
    pan, bus = twins
    path = _config(tmp_path, pan.port_path, bus.port_path, **{"controller.kind": "policy"})
    code = main(["check", "--config", path, "--json"])
    report = json.loads(capsys.readouterr().out)
    assert code == 1  # the camera is missing
    assert report["controller"]["ok"] and report["controller"]["policy_file"] == POLICY
    assert report["intrinsics"]["ok"] and report["intrinsics"]["width"] == 640
    assert report["marker_map"]["ok"] and report["marker_map"]["markers"] >= 1
    assert report["pan"]["ok"] and report["pan"]["voltage_v"] > 0 and report["pan"]["torque_limit"] == 1023
    assert report["joints"]["ok"] and report["joints"]["error_bits"] == 0
    assert not report["camera"]["ok"] and "video-absent" in report["camera"]["detail"]
    assert pan.register("goal_position") == 512 and not pan.torque_enabled  # plain check moved nothing


def test_check_prints_a_table_and_fails_on_a_policy_that_disagrees_with_the_config(tmp_path, capsys, twins):
    pan, bus = twins
    path = _config(tmp_path, pan.port_path, bus.port_path, **{"controller.kind": "policy", "gait.frequency_hz": 0.7})
    assert main(["check", "--config", path]) == 1
    out = capsys.readouterr().out
    line = next(ln for ln in out.splitlines() if ln.startswith("controller"))
    assert "FAIL" in line and "0.7" in line and "0.5" in line  # names both values
    assert "FAILED: controller, camera" in out


def test_check_fails_on_intrinsics_for_another_resolution(tmp_path, capsys, twins):
    pan, bus = twins
    path = _config(tmp_path, pan.port_path, bus.port_path, **{"devices.camera.width": 1280, "devices.camera.height": 720})
    assert main(["check", "--config", path, "--json"]) == 1
    report = json.loads(capsys.readouterr().out)
    assert not report["intrinsics"]["ok"] and "640×480" in report["intrinsics"]["detail"]


def test_check_without_a_config_is_bad_input(tmp_path):
    assert main(["check", "--config", str(tmp_path / "absent.yaml")]) == 2


def test_exercise_moves_the_pan_and_measures_its_round_trip(tmp_path, twins):
    pan, bus = twins
    cfg = load_config(_config(tmp_path, pan.port_path, bus.port_path))
    row = check_pan(cfg, ExerciseSettings())
    assert row.ok, row.detail
    assert 0 < row.figures["rtt_p50_ms"] <= row.figures["rtt_p99_ms"]
    assert set(row.figures["goal_times_s"]) == {"+0.524", "-0.524", "+0.000"}
    assert pan.goal_angle_rad == pytest.approx(0.0, abs=0.01)  # left centred


def test_exercise_flags_a_pan_that_does_not_reach_its_goal(tmp_path, twins):
    pan, bus = twins
    pan.moves_itself = False  # a servo that never moves (blocked, or limp)
    cfg = load_config(_config(tmp_path, pan.port_path, bus.port_path))
    row = check_pan(cfg, ExerciseSettings(pan_speed_rad_s=5.0))
    assert not row.ok and "not reached" in row.detail


def test_exercise_flags_a_channel_whose_range_clamps_the_command(tmp_path):
    quick = ExerciseSettings(joint_stroke_rad=math.radians(45), joint_ramp_s=0.04)
    with Ax12aTwin(servo_id=1) as pan, MaestroTwin(crc_enabled=True) as factory_board:  # 992..2000 µs
        cfg = load_config(_config(tmp_path, pan.port_path, factory_board.port_path))
        row = check_joints(cfg, quick)
    assert not row.ok and len(row.figures["clamped"]) == 16  # every joint, both ends
    assert "joint 1 (channel 0) at 2000 µs for 2070 µs" in row.detail
    with Ax12aTwin(servo_id=1) as pan, MaestroTwin(crc_enabled=True, **ROBOT_BOARD) as robot_board:
        cfg = load_config(_config(tmp_path, pan.port_path, robot_board.port_path))
        row = check_joints(cfg, quick)
        assert row.ok and row.figures["clamped"] == [], row.detail
        assert robot_board.targets_pulse_us()[:8].tolist() == [1500.0] * 8  # left straight


def test_a_small_stroke_says_what_it_did_not_verify(tmp_path, twins):
    pan, bus = twins
    cfg = load_config(_config(tmp_path, pan.port_path, bus.port_path))
    row = check_joints(cfg, ExerciseSettings(joint_ramp_s=0.04))
    assert row.ok and "the gait needs ±0.70 rad" in row.detail

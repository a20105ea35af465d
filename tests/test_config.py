"""Config validation: one line naming the file, the key and what was expected."""
import copy
import os
import subprocess
import sys

import pytest
import yaml

from firmware_py.config import ConfigError, config_to_dict, load_config, load_config_dict
from firmware_py.controllers.los import LosParams
from firmware_py.devices.dynamixel import PanCalibration
from firmware_py.devices.maestro import JointCalibration
from firmware_py.gait import GaitParams
from firmware_py.localization.estimator import EstimatorTuning
from firmware_py.reward import RewardParams
from firmware_py.schema import FieldError

ROBOT_YAML = os.path.join(os.path.dirname(__file__), "..", "firmware_py", "configs", "robot.yaml")


@pytest.fixture
def robot_dict():
    with open(ROBOT_YAML) as fh:
        data = yaml.safe_load(fh)
    data["controller"]["kind"] = "los"  # the shipped policy need not exist for schema tests
    return data


def load(data):
    return load_config_dict(data, ROBOT_YAML)


def test_shipped_robot_config_loads(robot_dict):
    cfg = load(robot_dict)
    assert cfg.ticks_per_policy_step >= 1
    assert cfg.gait.amplitude_rad + cfg.gait.offset_limit_rad <= cfg.robot.joint_limit_rad
    assert os.path.isfile(cfg.localization.intrinsics_file) and os.path.isfile(cfg.localization.marker_map_file)


@pytest.mark.parametrize(
    "edit, key, expected",
    [
        (lambda d: d["gait"].pop("amplitude_rad"), "gait.amplitude_rad", "missing"),
        (lambda d: d["gait"].__setitem__("frequency_hz", "fast"), "gait.frequency_hz", "expected float"),
        (lambda d: d["pan"].__setitem__("limit_rad", 3.5), "pan.limit_rad", "[0.0, 2.4435]"),
        (lambda d: d["devices"]["camera"].__setitem__("kind", "usb"), "devices.camera.kind", "one of v4l2"),
        (lambda d: d["localization"].__setitem__("marker_map_file", "nope.yaml"), "localization.marker_map_file",
         "file not found"),
        (lambda d: d["controller"].__setitem__("kind", "policy") or d["controller"].__setitem__("policy_file", "x.onnx"),
         "controller.policy_file", "file not found"),
        (lambda d: d["rates"].__setitem__("policy_period_s", 0.033), "rates.policy_period_s", "whole number of ticks"),
        (lambda d: d["task"].__setitem__("path", "spiral:r=1"), "task.path", "accepted"),
        (lambda d: d["devices"]["joints"]["channels"].pop(), "devices.joints.channels", "8 channels"),
        (lambda d: d["robot"].__setitem__("wheels", 2), "robot.wheels", "one of the keys"),
        (lambda d: d["pan"].__setitem__("id", True) if False else d["pan"].__setitem__("speed_rad_s", True),
         "pan.speed_rad_s", "expected float"),
        # the domain dataclasses' own rules, through the same one-line message
        (lambda d: d["devices"]["joints"]["channels"][3].__setitem__("neutral_us", 2450),
         "devices.joints.channels[3].neutral_us", "min_us <= neutral_us <= max_us"),
        (lambda d: d["devices"]["joints"]["channels"][2].pop("us_per_rad"), "devices.joints.channels[2].us_per_rad",
         "missing"),  # a default in code, but the config must say
        (lambda d: d["devices"]["pan"].pop("zero_ticks"), "devices.pan.zero_ticks", "missing"),
        (lambda d: d["gait"].__setitem__("joint_limit_rad", 0.5), "gait.joint_limit_rad", "one of the keys"),
        (lambda d: d["localization"]["estimator"].__setitem__("max_reproj_px", 0.0),
         "localization.estimator.max_reproj_px", "[0.01, 100.0]"),
        (lambda d: d["controller"]["los"].__setitem__("commit_turn_rad", 4.0), "controller.los.commit_turn_rad",
         "[1.6, 3.1416]"),
    ],
)
def test_bad_values_get_one_line_naming_file_key_and_expectation(robot_dict, edit, key, expected):
    data = copy.deepcopy(robot_dict)
    edit(data)
    with pytest.raises(ConfigError) as err:
        load(data)
    msg = str(err.value)
    assert "\n" not in msg and ROBOT_YAML in msg and key in msg and expected in msg


def test_missing_and_unparseable_files(tmp_path):
    with pytest.raises(ConfigError, match="config file not found"):
        load_config(str(tmp_path / "absent.yaml"))
    bad = tmp_path / "bad.yaml"
    bad.write_text("robot: [unclosed\n")
    with pytest.raises(ConfigError, match="not valid YAML at line"):
        load_config(str(bad))


def test_firmware_imports_without_sim_or_training_packages():
    """firmware_py runs on the robot: it must import with mujoco, torch, gymnasium and matplotlib absent."""
    code = (
        "import sys\n"
        "class Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] in {'mujoco','torch','gymnasium','matplotlib','stable_baselines3'}:\n"
        "            raise ImportError('blocked ' + name)\n"
        "sys.meta_path.insert(0, Block())\n"
        "import pkgutil, importlib, firmware_py\n"
        "for m in pkgutil.walk_packages(firmware_py.__path__, 'firmware_py.'):\n"
        "    if not m.name.endswith('__main__'):\n"
        "        importlib.import_module(m.name)\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                         check=False)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().endswith("ok")


def test_sections_are_the_domain_dataclasses(robot_dict):
    """No mirrored config classes: each section is what its module consumes, and values another section
    owns (the joint limit, the offset limit) are copied from it, not written twice in the YAML."""
    cfg = load(robot_dict)
    assert type(cfg.gait) is GaitParams and type(cfg.reward) is RewardParams
    assert type(cfg.controller.los) is LosParams and type(cfg.localization.estimator) is EstimatorTuning
    assert isinstance(cfg.devices.pan, PanCalibration)
    assert all(type(c) is JointCalibration for c in cfg.devices.joints.channels)
    assert (cfg.gait.joint_limit_rad, cfg.gait.n_joints) == (cfg.robot.joint_limit_rad, cfg.robot.n_joints)
    assert cfg.controller.los.offset_limit_rad == cfg.gait.offset_limit_rad
    assert cfg.localization.estimator == EstimatorTuning()  # the shipped values are the code's defaults


def test_config_to_dict_round_trips_without_the_copied_fields(robot_dict):
    cfg = load(robot_dict)
    data = config_to_dict(cfg)
    assert "joint_limit_rad" not in data["gait"] and "offset_limit_rad" not in data["controller"]["los"]
    assert load(data) == cfg


def test_domain_objects_built_in_code_obey_the_config_ranges():
    with pytest.raises(FieldError, match="neutral_us: expected float in"):
        JointCalibration(channel=0, neutral_us=3000.0, max_us=2500.0)
    with pytest.raises(FieldError, match="zero_ticks"):
        PanCalibration(zero_ticks=2000)


def test_firmware_imports_without_pyrealsense2_and_a_realsense_camera_says_how_to_get_it():
    """The `realsense` extra is optional: every firmware_py module imports without it, and opening a realsense
    camera then fails with the install hint, not an ImportError traceback."""
    code = (
        "import sys\n"
        "class Block:\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] == 'pyrealsense2':\n"
        "            raise ImportError('blocked ' + name)\n"
        "sys.meta_path.insert(0, Block())\n"
        "import pkgutil, importlib, firmware_py\n"
        "for m in pkgutil.walk_packages(firmware_py.__path__, 'firmware_py.'):\n"
        "    if not m.name.endswith('__main__'):\n"
        "        importlib.import_module(m.name)\n"
        "from firmware_py.devices.realsense import RealsenseCamera\n"
        "from firmware_py.devices.base import DeviceNotFound\n"
        "try:\n"
        "    RealsenseCamera(width=640, height=480, fps=30, exposure_ms=1, gain=64).open()\n"
        "except DeviceNotFound as e:\n"
        "    print('refused:', e)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "refused:" in out.stdout and "pyrealsense2 is not installed" in out.stdout and "kind: v4l2" in out.stdout

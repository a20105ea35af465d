"""Config validation: one line naming the file, the key and what was expected."""
import copy
import os
import subprocess
import sys

import pytest
import yaml

from firmware_py.config import ConfigError, load_config, load_config_dict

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
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().endswith("ok")

"""One robot config: the harness's is robot.yaml with only what the harness changes (`extends`), through the one
validation; changes made in code validate like a file; relative paths are from the folder of the file that
names them, whatever the working directory."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from firmware_py.config import ConfigError, config_to_dict, load_config, read_config_tree, with_changes
from sim_harness.harness import DEFAULT_CONFIG, with_overrides

REPO = Path(__file__).resolve().parents[1]
ROBOT_YAML = REPO / "firmware_py" / "configs" / "robot.yaml"
HARNESS_YAML = Path(DEFAULT_CONFIG).resolve()
ROBOT_ONLY = ("robot", "gait", "pan", "task", "observation", "reward", "startup", "recovery")


def test_the_harness_config_is_robot_yaml_with_only_what_the_harness_changes():
    own = yaml.safe_load(HARNESS_YAML.read_text())
    assert own["extends"] == "../../firmware_py/configs/robot.yaml"
    assert set(own) == {"extends", "rates", "localization", "controller", "devices", "logging", "sim", "harness"}
    assert not set(ROBOT_ONLY) & set(own)  # written once, in robot.yaml
    robot, harness = config_to_dict(load_config(str(ROBOT_YAML))), config_to_dict(load_config(str(HARNESS_YAML)))
    for section in (*ROBOT_ONLY, "localization"):
        if section != "localization":
            assert harness[section] == robot[section], section
    assert harness["localization"]["estimator"] == robot["localization"]["estimator"]
    assert harness["devices"]["joints"]["channels"] == robot["devices"]["joints"]["channels"]
    assert (harness["devices"]["pan"]["port"], harness["devices"]["camera"]["kind"]) == ("twin", "harness")


def _write(path: Path, data: dict) -> str:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(data))
    return str(path)


@pytest.fixture
def base_tree(tmp_path):
    """robot.yaml copied to base/ with its files beside it (relative names), and an overlay in top/."""
    robot = yaml.safe_load(ROBOT_YAML.read_text())
    base = tmp_path / "base"
    base.mkdir()
    for name in ("intrinsics_d435i_640x480.yaml", "markers_arena.yaml"):
        (base / name).write_text((ROBOT_YAML.parent / name).read_text())
    robot["controller"]["policy_file"] = str(REPO / "policies" / "hierarchical.onnx")
    robot["logging"]["run_root_dir"] = "runs"  # relative: base/runs
    return tmp_path, robot, _write(base / "robot.yaml", robot)


def test_an_overlay_changes_only_what_it_names_and_paths_follow_their_own_file(base_tree):
    tmp_path, _, _ = base_tree
    (tmp_path / "top" / "cal").mkdir(parents=True)
    (tmp_path / "top" / "cal" / "mine.yaml").write_text((ROBOT_YAML.parent / "intrinsics_d435i_640x480.yaml").read_text())
    top = _write(tmp_path / "top" / "c.yaml", {"extends": "../base/robot.yaml", "gait": {"amplitude_rad": 0.25},
                                               "localization": {"intrinsics_file": "cal/mine.yaml"}})
    cfg = load_config(top)
    assert cfg.gait.amplitude_rad == 0.25 and cfg.gait.frequency_hz == 0.5  # merged key by key
    assert cfg.localization.intrinsics_file == str(tmp_path / "top" / "cal" / "mine.yaml")  # from top/
    assert cfg.localization.marker_map_file == str(tmp_path / "base" / "markers_arena.yaml")  # from base/
    assert cfg.logging.run_root_dir == str(tmp_path / "base" / "runs")
    assert read_config_tree(top)["gait"]["amplitude_rad"] == 0.25 and "extends" not in read_config_tree(top)


@pytest.mark.parametrize("overlay, says", [
    ({"gait": {"amplitude_rad": 5.0}}, "gait.amplitude_rad: expected float in"),  # the overlay's value
    ({"gait": {"wobble": 1}}, "gait.wobble: expected one of the keys"),
    ({"extends": "../base/nope.yaml"}, "extends: file not found"),
    ({"extends": 3}, "extends: expected the path of the config this one changes"),
])
def test_an_overlay_goes_through_the_one_validation(base_tree, overlay, says):
    tmp_path, _, _ = base_tree
    top = _write(tmp_path / "top" / "c.yaml", {"extends": "../base/robot.yaml", **overlay})
    with pytest.raises(ConfigError) as err:
        load_config(top)
    assert says in str(err.value) and str(tmp_path / "top" / "c.yaml") in str(err.value)


def test_a_bad_value_in_the_base_names_both_files(base_tree):
    tmp_path, robot, base = base_tree
    robot["pan"]["limit_rad"] = 9.0
    _write(Path(base), robot)
    top = _write(tmp_path / "top" / "c.yaml", {"extends": "../base/robot.yaml", "gait": {"amplitude_rad": 0.25}})
    with pytest.raises(ConfigError, match=r"c\.yaml \(over .*base/robot\.yaml\): pan\.limit_rad: expected"):
        load_config(top)


def test_a_loop_of_extends_is_one_line(tmp_path):
    _write(tmp_path / "a.yaml", {"extends": "b.yaml"})
    _write(tmp_path / "b.yaml", {"extends": "a.yaml"})
    with pytest.raises(ConfigError, match="extends this file again"):
        load_config(str(tmp_path / "a.yaml"))


# ------------------------------------------------------------------------------------- changes in code
@pytest.mark.parametrize("flags, says", [
    ({"target_distance": -3.0}, "task.target_distance_m: expected float in [0.1, "),
    ({"duration": 0.0}, "harness.duration_s: expected float in"),
    ({"start": [0.0, 1.0]}, "harness.start: expected [x_m, y_m, yaw_rad]"),
    ({"path": "spiral:r=1"}, "task.path:"),
    ({"controller": "pid"}, "controller.kind: expected one of policy, los, gait"),
    ({"controller": "policy", "policy": "no/such.onnx"}, "controller.policy_file: file not found"),
])
def test_the_harness_overrides_validate_as_the_file_does(flags, says):
    with pytest.raises(ConfigError) as err:
        with_overrides(load_config(DEFAULT_CONFIG), **flags)
    assert says in str(err.value) and "harness.yaml with overrides" in str(err.value)


def test_changes_in_code_keep_the_config_and_its_file():
    cfg = load_config(DEFAULT_CONFIG)
    changed = with_overrides(cfg, path="line:y=0.4", duration=12.0, start=(1, 2, 0.5), faults="")
    assert (changed.task.path, changed.harness.duration_s, changed.harness.start) == ("line:y=0.4", 12.0,
                                                                                      [1.0, 2.0, 0.5])
    assert changed.source == cfg.source and changed.gait == cfg.gait and with_overrides(cfg) is cfg
    with pytest.raises(ConfigError, match=r"rates\.tick_hz: expected float in"):
        with_changes(cfg, {"rates.tick_hz": 5000.0})


# -------------------------------------------------------------------------------- from another folder
def test_the_default_harness_config_writes_its_runs_into_the_checkout():
    assert load_config(DEFAULT_CONFIG).logging.run_root_dir == str(REPO / "runs")


def test_the_cli_resolves_a_configs_paths_from_its_folder_not_the_working_directory(tmp_path):
    """`python -m sim_harness run` started elsewhere: the run goes where the config says, from its folder."""
    conf = _write(tmp_path / "conf" / "sim.yaml", {"extends": str(HARNESS_YAML), "logging": {"run_root_dir": "out"}})
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    env = {**os.environ, "PYTHONPATH": str(REPO), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    r = subprocess.run([sys.executable, "-m", "sim_harness", "run", "--config", conf, "--controller", "gait",
                        "--duration", "0.2", "--json"], cwd=elsewhere, env=env, capture_output=True, text=True,
                       timeout=300, check=False)
    assert r.returncode == 0, r.stderr[-2000:]
    run_dir = Path(json.loads(r.stdout)["run_dir"])
    assert run_dir.parent == tmp_path / "conf" / "out" and (run_dir / "summary.json").is_file()
    assert not any(elsewhere.iterdir())  # nothing written where the command ran

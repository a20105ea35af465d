"""The harness's config sections live in sim_harness: a robot config loads without it, a harness config with it."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from firmware_py.config import Config, ConfigError, extend_schema, load_config, schema_root, with_changes
from sim_harness.config import HarnessCfg, HarnessConfig, RandomizationCfg, SimCfg

REPO = Path(__file__).resolve().parents[1]
ROBOT_YAML = REPO / "firmware_py/configs/robot.yaml"
HARNESS_YAML = REPO / "sim_harness/configs/harness.yaml"

# A fresh interpreter in which sim_harness (and the simulation libraries) cannot be imported: the robot.
WITHOUT_SIM_HARNESS = """
import sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in {'sim_harness', 'mujoco', 'torch', 'gymnasium', 'matplotlib'}:
            raise ImportError('blocked ' + name)
sys.meta_path.insert(0, Block())
from firmware_py.config import ConfigError, load_config
"""


def run_without_sim_harness(code: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", WITHOUT_SIM_HARNESS + code], capture_output=True, text=True,
                          cwd=REPO, timeout=120, check=False)


def test_a_robot_config_loads_without_sim_harness_and_has_no_harness_sections():
    out = run_without_sim_harness(
        f"cfg = load_config({str(ROBOT_YAML)!r})\n"
        "print(type(cfg).__name__, hasattr(cfg, 'sim'), hasattr(cfg, 'harness'), cfg.controller.kind)\n")
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["Config", "False", "False", "policy"]


def test_a_harness_config_without_sim_harness_is_one_line_naming_the_section():
    out = run_without_sim_harness(
        "try:\n"
        f"    load_config({str(HARNESS_YAML)!r})\n"
        "except ConfigError as exc:\n"
        "    print(exc)\n")
    assert out.returncode == 0, out.stderr[-2000:]
    (line,) = out.stdout.splitlines()
    assert line.startswith(f"{HARNESS_YAML} (over ") and ": harness: expected one of the keys " in line, line


def test_a_harness_config_validates_with_sim_harness_into_its_sections():
    cfg = load_config(str(HARNESS_YAML))
    assert isinstance(cfg, HarnessConfig) and schema_root() is HarnessConfig
    assert isinstance(cfg.sim, SimCfg) and isinstance(cfg.sim.randomization, RandomizationCfg)
    assert isinstance(cfg.harness, HarnessCfg) and cfg.harness.maestro_board is not None
    robot = load_config(str(ROBOT_YAML))  # the robot's config, with sim_harness loaded: no harness sections
    assert robot.sim is None and robot.harness is None


@pytest.mark.parametrize("key, value, says", [
    ("sim.line_y_m", [1.0, -1.0], "sim.line_y_m: expected [low, high] with low ≤ high"),
    ("sim.circle_r_m", [1.0], "sim.circle_r_m: expected [low, high], got [1.0]"),
    ("sim.randomization.mass", [1.2, 0.9], "sim.randomization.mass: expected [low, high] with low ≤ high"),
    ("sim.randomization.mass", [0.1, 1.0], "sim.randomization.mass[0]: expected float in [0.25, 4.0]"),
    ("harness.start", [0.0, 1.0], "harness.start: expected [x_m, y_m, yaw_rad]"),
    ("harness.maestro_board.on_error", "explode", "harness.maestro_board.on_error: expected one of off"),
])
def test_the_harness_sections_are_checked_by_the_one_validation(key, value, says):
    with pytest.raises(ConfigError, match=r"^" + str(HARNESS_YAML) + r" with a test: ") as err:
        with_changes(load_config(str(HARNESS_YAML)), {key: value}, "a test")
    assert says in str(err.value) and "\n" not in str(err.value)


def test_only_a_schema_that_extends_the_current_one_can_replace_it():
    extend_schema(HarnessConfig, lambda cfg, ld: None)  # again: nothing changes
    assert schema_root() is HarnessConfig
    with pytest.raises(TypeError, match="must extend HarnessConfig"):
        extend_schema(Config, lambda cfg, ld: None)

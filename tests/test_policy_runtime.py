"""Loading a policy on the robot: every way it can be wrong gives one clear error, never a half-started robot."""
import dataclasses
import json
import subprocess
import sys

import numpy as np
import onnx
import pytest
import yaml
from onnx import TensorProto, helper

from firmware_py.config import load_config, read_config_tree
from firmware_py.controllers.onnx_policy import OnnxPolicy, PolicyLoadError
from firmware_py.controllers.policy_card import CARD_FORMAT
from firmware_py.daemon.factory import policy_expectation

HARNESS_YAML = "sim_harness/configs/harness.yaml"
ROBOT_YAML = "firmware_py/configs/robot.yaml"


def card_for(cfg, kind="gait_offset", **changes):
    card = {
        "format": CARD_FORMAT,
        "observation": {"size": 10, "d_e_clip_m": cfg.observation.d_e_clip_m},
        "rates": {"tick_hz": cfg.rates.tick_hz, "policy_period_s": cfg.rates.policy_period_s},
        "gait": dataclasses.asdict(cfg.gait),
        "action": {"kind": kind},
    }
    for dotted, value in changes.items():
        section, key = dotted.split("__")
        card[section][key] = value
    return card


def write_linear_policy(path, n_in=10, n_out=1, card=None, input_name="obs"):
    w = helper.make_tensor("w", TensorProto.FLOAT, [n_in, n_out], np.full(n_in * n_out, 0.01, np.float32))
    node = helper.make_node("MatMul", [input_name, "w"], ["action"])
    graph = helper.make_graph([node], "policy", [helper.make_tensor_value_info(input_name, TensorProto.FLOAT, ["N", n_in])],
                              [helper.make_tensor_value_info("action", TensorProto.FLOAT, ["N", n_out])], [w])
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    if card is not None:
        helper.set_model_props(model, {"model_card": json.dumps(card)})
    onnx.save(model, str(path))
    return str(path)


@pytest.fixture(scope="module")
def cfg():
    return load_config(HARNESS_YAML)


def test_a_good_policy_loads_and_acts(tmp_path, cfg):
    policy = OnnxPolicy(write_linear_policy(tmp_path / "p.onnx", card=card_for(cfg)), policy_expectation(cfg))
    out = policy.infer(np.ones(10, np.float32))
    assert out.shape == (1,) and out[0] == pytest.approx(0.1)


@pytest.mark.parametrize("case, match", [
    ("missing", "not found"),
    ("corrupt", "not a readable ONNX model"),
    ("wrong_input", "input must be obs"),
    ("wrong_output", "output must be action"),
    ("no_card", "no model card"),
    ("card_gait", "gait.frequency_hz = 0.7, but the config has 0.5"),
    ("card_rate", "rates.policy_period_s = 0.2, but the config has 0.1"),
    ("card_kind", "card says action 'joint_angles' but the graph outputs 1"),
])
def test_bad_policies_are_refused_with_a_message_naming_the_problem(tmp_path, cfg, case, match):
    path = tmp_path / "p.onnx"
    if case == "corrupt":
        path.write_bytes(b"\x08\x07garbage" * 20)
    elif case == "wrong_input":
        write_linear_policy(path, n_in=12, card=card_for(cfg))
    elif case == "wrong_output":
        write_linear_policy(path, n_out=3, card=card_for(cfg))
    elif case == "no_card":
        write_linear_policy(path)
    elif case == "card_gait":
        write_linear_policy(path, card=card_for(cfg, gait__frequency_hz=0.7))
    elif case == "card_rate":
        write_linear_policy(path, card=card_for(cfg, rates__policy_period_s=0.2))
    elif case == "card_kind":
        write_linear_policy(path, card=card_for(cfg, kind="joint_angles"))
    with pytest.raises(PolicyLoadError, match=match) as err:
        OnnxPolicy(str(path), policy_expectation(cfg))
    assert "\n" not in str(err.value)


def run_cli(*args, timeout=60):
    return subprocess.run([sys.executable, "-m", "firmware_py", *args], capture_output=True, text=True, timeout=timeout,
                          check=False)


def test_cli_run_with_a_bad_policy_exits_2_with_one_line(tmp_path, cfg):
    """The robot's config (what `firmware_py run` reads; the harness's sections need sim_harness) with a policy
    whose card disagrees with it: refused before any device is opened."""
    data = read_config_tree(ROBOT_YAML)  # its paths made absolute
    bad = write_linear_policy(tmp_path / "p.onnx", card=card_for(cfg, gait__amplitude_rad=0.9))
    data["controller"].update(kind="policy", policy_file=bad)
    (tmp_path / "c.yaml").write_text(yaml.safe_dump(data))
    out = run_cli("run", "--config", str(tmp_path / "c.yaml"))
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "gait.amplitude_rad = 0.9, but the config has 0.3" in lines[0]
    assert "Traceback" not in out.stderr


def test_cli_run_with_a_bad_config_exits_2_with_one_line(tmp_path):
    (tmp_path / "c.yaml").write_text("robot: {n_joints: 8}\n")
    out = run_cli("run", "--config", str(tmp_path / "c.yaml"))
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1 and "Traceback" not in out.stderr


def test_cli_detect_reads_the_real_photographs():
    from tests.conftest import EXTERNAL_DIR

    img = str(EXTERNAL_DIR / "apriltag-rotation" / "test_image_rotation_30.png")
    out = run_cli("detect", img, "--intrinsics", "329.8729619143081,332.94611303946357,528.0,396.0",
                  "--tag-size", "0.065", "--json")
    assert out.returncode == 0, out.stderr
    tags = json.loads(out.stdout)
    assert [t["id"] for t in tags] == [76]
    assert tags[0]["theta_ac"] == pytest.approx(np.radians(30), abs=np.radians(6))


def test_the_card_names_the_observation_layout_the_daemon_builds(tmp_path, cfg):
    """A heading_preview policy (14 inputs) loads and says so; a layout this firmware cannot build is refused by
    name, before the robot starts; a card whose size disagrees with its layout is refused too."""
    card = card_for(cfg, observation__layout_name="heading_preview", observation__size=14)
    policy = OnnxPolicy(write_linear_policy(tmp_path / "h.onnx", n_in=14, card=card), policy_expectation(cfg))
    assert policy.obs_layout == "heading_preview"
    assert OnnxPolicy(write_linear_policy(tmp_path / "p.onnx", card=card_for(cfg))).obs_layout == "paper"
    future = card_for(cfg, observation__layout_name="lidar_v9", observation__size=14)
    with pytest.raises(PolicyLoadError, match="lidar_v9"):
        OnnxPolicy(write_linear_policy(tmp_path / "f.onnx", n_in=14, card=future), policy_expectation(cfg))
    lying = card_for(cfg, observation__layout_name="heading_preview", observation__size=10)
    with pytest.raises(PolicyLoadError, match="heading_preview"):
        OnnxPolicy(write_linear_policy(tmp_path / "l.onnx", n_in=10, card=lying), policy_expectation(cfg))

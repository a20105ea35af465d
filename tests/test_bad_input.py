"""Every entry point answers bad input in one line naming the file or flag, with exit code 2: never a
traceback, a signal or a silent exit 0 (issue 17). The issue's cases run as real subprocesses; their families
(every numeric flag, every numeric config key) run in-process, where argparse's exit is a SystemExit."""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from firmware_py.config import ConfigError, load_config, load_config_dict, read_config_tree

REPO = Path(__file__).resolve().parents[1]
ROBOT_YAML = REPO / "firmware_py" / "configs" / "robot.yaml"
HARNESS_YAML = REPO / "sim_harness" / "configs" / "harness.yaml"
RANDOM_BYTES = bytes(range(256)) * 4  # 0x80… are not UTF-8: what a config of random bytes looks like


def run_cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.run([sys.executable, "-m", *args], check=False, capture_output=True, text=True,
                          cwd=cwd or REPO,
                          env=env, timeout=120)


def assert_one_line_bad_input(proc: subprocess.CompletedProcess, *names: str) -> None:
    """Exit code 2 (not a signal, not 0), one line on stderr naming every one of `names`, no traceback."""
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-2000:])
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    for name in names:
        assert name in lines[0], (name, lines[0])


def one_line_exit_2(capsys, call) -> str:
    """Run an in-process entry point; it returns 2 or raises SystemExit(2); stderr is one line."""
    try:
        code = call()
    except SystemExit as exc:
        code = exc.code
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2, (code, err)
    assert len(lines) == 1 and "Traceback" not in err, err
    return lines[0]


# ---------------------------------------------------------------------------------------- the cases
def test_config_of_random_bytes_is_one_line(tmp_path):
    bad = tmp_path / "robot.yaml"
    bad.write_bytes(RANDOM_BYTES)
    assert_one_line_bad_input(run_cli("firmware_py", "run", "--config", str(bad)), str(bad), "UTF-8")


def test_detect_on_a_2x2_image_is_bad_input_not_a_segfault(tmp_path):
    img = tmp_path / "tiny.png"
    cv2.imwrite(str(img), np.zeros((2, 2), np.uint8))
    proc = run_cli("firmware_py", "detect", str(img), "--intrinsics", "100,100,1,1", "--tag-size", "0.1")
    assert_one_line_bad_input(proc, str(img), "decimate")


def write_camera_info(path: Path, fx=615.0, fy=616.0, cx=320.0, cy=240.0, dist=(0.1, -0.2, 0.001, 0.002, 0.0)):
    def matrix(rows, cols, data):
        return {"rows": rows, "cols": cols, "data": list(data)}

    path.write_text(yaml.safe_dump({
        "image_width": 640, "image_height": 480, "camera_name": "head",
        "camera_matrix": matrix(3, 3, [fx, 0, cx, 0, fy, cy, 0, 0, 1]), "distortion_model": "plumb_bob",
        "distortion_coefficients": matrix(1, 5, dist), "rectification_matrix": matrix(3, 3, [1, 0, 0, 0, 1, 0, 0, 0, 1]),
        "projection_matrix": matrix(3, 4, [fx, 0, cx, 0, 0, fy, cy, 0, 0, 0, 1, 0])}))
    return path


def config_copy(tmp_path: Path, base: Path = HARNESS_YAML, **edits) -> Path:
    """A copy of a shipped config with dotted keys replaced (files stay resolved against the original)."""
    data = read_config_tree(str(base))  # robot.yaml under the harness's changes, paths resolved
    for section in ("localization",):
        for key in ("intrinsics_file", "marker_map_file"):
            data[section][key] = str((base.parent / data[section][key]).resolve())
    data["controller"]["policy_file"] = str((base.parent / data["controller"]["policy_file"]).resolve())
    data["logging"]["run_root_dir"] = str(tmp_path / "runs")
    for dotted, value in edits.items():
        node = data
        *parents, last = dotted.split(".")
        for p in parents:
            node = node[p]
        node[last] = value
    out = tmp_path / "config.yaml"
    out.write_text(yaml.safe_dump(data))
    return out


def test_firmware_run_reads_ros_camera_info_intrinsics(tmp_path):
    """It used to be a cv2.error traceback; now the daemon loads it, and stops on the missing devices (1)."""
    ros = write_camera_info(tmp_path / "head.camera_info.yaml")
    cfg = config_copy(tmp_path, ROBOT_YAML, **{"localization.intrinsics_file": str(ros),
                                               "controller.kind": "los"})
    proc = run_cli("firmware_py", "run", "--config", str(cfg), "--duration", "1", "--run-root", str(tmp_path / "r"))
    assert proc.returncode == 1 and "Traceback" not in proc.stderr + proc.stdout, proc.stderr[-2000:]
    assert "run_finished" in proc.stdout and "IntrinsicsError" not in proc.stdout + proc.stderr


def test_camera_info_and_opencv_files_load_to_the_same_intrinsics(tmp_path):
    from firmware_py.localization.intrinsics import (
        CameraIntrinsics,
        load_intrinsics,
        write_intrinsics,
    )
    from firmware_py.localization.intrinsics import write_camera_info as write_ros

    intr = CameraIntrinsics(600.5, 601.25, 318.0, 241.5, (0.1, -0.05, 0.001, -0.002, 0.01), 640, 480)
    write_intrinsics(str(tmp_path / "cv.yaml"), intr)
    write_ros(str(tmp_path / "ros.yaml"), intr)
    a, b = load_intrinsics(str(tmp_path / "cv.yaml")), load_intrinsics(str(tmp_path / "ros.yaml"))
    assert a.camera_params == b.camera_params == intr.camera_params
    assert a.dist == b.dist == intr.dist and (b.width, b.height) == (640, 480)
    hand = load_intrinsics(str(write_camera_info(tmp_path / "hand.yaml")))
    assert hand.camera_params == (615.0, 616.0, 320.0, 240.0) and hand.dist[:2] == (0.1, -0.2)


@pytest.mark.parametrize("edit, key", [
    ({"distortion_model": "equidistant"}, "distortion_model"),  # fisheye: another model, not OpenCV's pinhole
    ({"camera_matrix": {"rows": 3, "cols": 3, "data": [1, 0, 0, 0, 1, 0]}}, "camera_matrix"),
    ({"camera_matrix": {"rows": 3, "cols": 3, "data": [".nan", 0, 1, 0, 1, 1, 0, 0, 1]}}, "camera_matrix.data"),
    ({"image_width": -640}, "image_width"),
    ({"distortion_coefficients": {"rows": 1, "cols": 3, "data": [0, 0, 0]}}, "distortion_coefficients"),
    ({"projection_matrix": {"rows": 3, "cols": 3, "data": [0] * 9}}, "projection_matrix"),
])
def test_bad_camera_info_names_the_key(tmp_path, edit, key):
    from firmware_py.localization.intrinsics import IntrinsicsError, load_intrinsics

    path = write_camera_info(tmp_path / "ci.yaml")
    doc = yaml.safe_load(path.read_text())
    doc.update(edit)
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(IntrinsicsError) as err:
        load_intrinsics(str(path))
    assert str(path) in str(err.value) and f"'{key}'" in str(err.value)


def test_sim_harness_with_the_robot_config_is_one_line():
    proc = run_cli("sim_harness", "run", "--config", str(ROBOT_YAML), "--json")
    assert_one_line_bad_input(proc, str(ROBOT_YAML), "harness")


@pytest.mark.parametrize("flag", ["--duration=-5", "--duration=nan", "--start=nan,0,0", "--path="])
def test_sim_harness_nonsense_flags_exit_2_and_leave_no_file(tmp_path, flag):
    proc = run_cli("sim_harness", "run", flag, "--json", "--out", str(tmp_path / "runs"), cwd=tmp_path)
    assert_one_line_bad_input(proc, flag.split("=")[0])
    assert proc.stdout == "" and sorted(os.listdir(tmp_path)) == []  # no summary, no MUJOCO_LOG.TXT


def test_mujoco_warnings_go_to_the_log_not_to_the_working_directory(tmp_path, monkeypatch):
    """MuJoCo's default handler appends to MUJOCO_LOG.TXT in the working directory."""
    import mujoco
    import structlog

    import sim_harness.model  # noqa: F401  (installs the handler)

    monkeypatch.chdir(tmp_path)
    model = mujoco.MjModel.from_xml_string("<mujoco><worldbody><body><freejoint/><geom size='.1'/></body>"
                                           "</worldbody></mujoco>")
    data = mujoco.MjData(model)
    data.qpos[0] = math.nan
    with structlog.testing.capture_logs() as logs:
        mujoco.mj_step(model, data)
    assert os.listdir(tmp_path) == []
    assert any(e["event"] == "mujoco_warning" and "QPOS" in e["message"] for e in logs), logs


def test_summary_json_is_strict_json(tmp_path):
    """Python writes NaN by default, which is not JSON: summary.json carries null instead."""
    from firmware_py.telemetry.rundir import RunDirectory

    run = RunDirectory.create(tmp_path)
    assert run.write_summary({"cross_track_mean_m": math.nan, "p": [1.0, math.inf], "n": np.float64("nan")})

    def refuse(name):
        raise AssertionError(f"{name} in summary.json")

    data = json.loads(run.summary_path.read_text(), parse_constant=refuse)
    assert data == {"cross_track_mean_m": None, "p": [1.0, None], "n": None}


def test_strict_json_turns_non_finite_numbers_into_null():
    from firmware_py import strict_json

    text = strict_json.dumps({"a": [math.nan, -math.inf, 1.5], "arr": np.array([np.nan, 2.0]), "i": np.int64(3)})
    assert json.loads(text) == {"a": [None, None, 1.5], "arr": [None, 2.0], "i": 3}
    assert "NaN" not in text and "Infinity" not in text


# --------------------------------------------------------------------------- every numeric flag: the family
def _firmware(argv):
    from firmware_py.cli import main

    return lambda: main(argv)


def _sim(argv):
    from sim_harness.__main__ import main

    return lambda: main(["run", *argv])


def _detect(argv, image):
    from firmware_py.localization.detect_cli import main

    return lambda: main([str(image), "--intrinsics", "100,100,50,50", "--tag-size", "0.1", *argv])


NONSENSE = ["nan", "inf", "-inf", "abc", ""]


@pytest.mark.parametrize("value", NONSENSE + ["-1", "0"])
def test_firmware_run_duration(capsys, value):
    line = one_line_exit_2(capsys, _firmware(["run", "--config", str(ROBOT_YAML), f"--duration={value}"]))
    assert "--duration" in line


@pytest.mark.parametrize("flag, values", [
    ("--duration", NONSENSE + ["-5", "0", "1e9"]),
    ("--target-distance", NONSENSE + ["-1", "0"]),
    ("--start", ["nan,0,0", "0,inf,0", "1,2", "1,2,3,4", "a,b,c", ""]),
    ("--path", ["", "line:y=nan", "circle:r=-2", "spiral:r=1", "line:y=inf"]),
])
def test_sim_harness_numeric_flags(capsys, flag, values):
    for value in values:
        line = one_line_exit_2(capsys, _sim([f"{flag}={value}"]))
        assert flag in line, (value, line)


@pytest.mark.parametrize("flag, value", [(f, v) for f in ("--tag-size",) for v in NONSENSE + ["0", "-0.1"]]
                         + [("--decimate", v) for v in NONSENSE + ["0", "0.5", "9"]])
def test_detect_numeric_flags(capsys, tmp_path, flag, value):
    img = tmp_path / "grey.png"
    cv2.imwrite(str(img), np.full((64, 64), 128, np.uint8))
    line = one_line_exit_2(capsys, _detect([f"{flag}={value}"], img))
    assert flag in line


@pytest.mark.parametrize("intrinsics", ["nan,1,1,1", "1,inf,1,1", "0,1,1,1", "1,2,3", "a,b,c,d"])
def test_detect_intrinsics_flag(capsys, tmp_path, intrinsics):
    img = tmp_path / "grey.png"
    cv2.imwrite(str(img), np.full((64, 64), 128, np.uint8))
    from firmware_py.localization.detect_cli import main

    line = one_line_exit_2(capsys, lambda: main([str(img), "--intrinsics", intrinsics, "--tag-size", "0.1"]))
    assert "--intrinsics" in line


@pytest.mark.parametrize("shape, decimate", [((2, 2), 1.0), ((3, 100), 1.0), ((7, 7), 2.0), ((100, 12), 4.0)])
def test_detector_refuses_images_too_small_for_its_decimation(shape, decimate):
    """Checked before the C code, which crashes on them (measured: decimated side < 3 px)."""
    from firmware_py.localization.detector import TagDetector
    from firmware_py.localization.intrinsics import CameraIntrinsics

    det = TagDetector(quad_decimate=decimate)
    intr = CameraIntrinsics(100, 100, shape[1] / 2, shape[0] / 2)
    with pytest.raises(ValueError, match="too small"):
        det.detect(np.zeros(shape, np.uint8), intr, 0.1)
    # a crop that small inside a big frame has no tag in it: empty, not a crash
    assert det.detect_roi(np.zeros((480, 640), np.uint8), intr, 0.1, (10, 10, 10 + shape[1], 10 + shape[0])) == []


@pytest.mark.parametrize("decimate", [0.0, 0.5, -1.0, 8.5, math.nan, math.inf])
def test_detector_refuses_decimation_out_of_range(decimate):
    from firmware_py.localization.detector import TagDetector

    with pytest.raises(ValueError, match="decimation"):
        TagDetector(quad_decimate=decimate)


def test_detector_smallest_accepted_image_runs():
    from firmware_py.localization.detector import TagDetector, min_side_px
    from firmware_py.localization.intrinsics import CameraIntrinsics

    for decimate in (1.0, 1.5, 2.0, 3.0, 4.0, 8.0):
        side = min_side_px(decimate)
        TagDetector(quad_decimate=decimate).detect(np.zeros((side, side), np.uint8),
                                                   CameraIntrinsics(100, 100, side / 2, side / 2), 0.1)


@pytest.mark.parametrize("argv, flag", [
    (["--target-distance", "nan"], "--target-distance"), (["--target-distance", "-1"], "--target-distance"),
    (["--path", ""], "--path"), (["--path", "line:y=inf"], "--path"),
])
def test_analyze_flags(capsys, tmp_path, argv, flag):
    from sim_harness.analysis.analyze import main

    assert flag in one_line_exit_2(capsys, lambda: main([str(tmp_path), *argv]))


def test_analyze_refuses_a_telemetry_file_that_is_not_mcap(capsys, tmp_path):
    from sim_harness.analysis.analyze import main

    (tmp_path / "telemetry.mcap").write_bytes(RANDOM_BYTES)
    (tmp_path / "config.yaml").write_bytes(RANDOM_BYTES)
    line = one_line_exit_2(capsys, lambda: main([str(tmp_path), "--no-plots"]))
    assert "telemetry.mcap" in line and "MCAP" in line


def test_fetch_logs_empty_source(capsys, tmp_path):
    from sim_harness.analysis.fetch_logs import main

    assert "SRC" in one_line_exit_2(capsys, lambda: main(["", "--dest", str(tmp_path)]))


@pytest.mark.parametrize("flag, value", [("--max-rms", v) for v in ("inf", "nan", "0", "-1")]
                         + [("--reject-factor", "inf"), ("--min-views", "0"), ("--min-views", "2.5")])
def test_calibration_numeric_flags(capsys, tmp_path, flag, value):
    from calibration.__main__ import main

    argv = ["intrinsics", "--images", str(tmp_path), "--board", "chessboard:9x6:0.025", "--out",
            str(tmp_path / "i.yaml"), f"{flag}={value}"]
    assert flag in one_line_exit_2(capsys, lambda: main(argv))


def test_calibration_config_of_random_bytes(capsys, tmp_path):
    from calibration.__main__ import main

    bad = tmp_path / "robot.yaml"
    bad.write_bytes(RANDOM_BYTES)
    line = one_line_exit_2(capsys, lambda: main(["intrinsics", "--images", str(tmp_path), "--board",
                                                  "chessboard:9x6:0.025", "--config", str(bad)]))
    assert str(bad) in line


@pytest.mark.parametrize("argv, needle", [
    (["--window", "0"], "--window"), (["--window", "nan"], "--window"), (["--runs", "/nonexistent"], "--runs"),
])
def test_policies_curves_flags(capsys, argv, needle):
    from policies.curves import main

    assert needle in one_line_exit_2(capsys, lambda: main(argv))


def test_policies_curves_nan_return_is_one_line(tmp_path):
    (tmp_path / "hierarchical").mkdir()
    (tmp_path / "hierarchical" / "run.json").write_text('{"method": "hierarchical", "seed": 1}')
    (tmp_path / "hierarchical" / "episodes.csv").write_text("timesteps,return\n10,1.0\n20,nan\n")
    proc = run_cli("policies.curves", "--runs", str(tmp_path), "--out", str(tmp_path / "out"))
    assert_one_line_bad_input(proc, "episodes.csv", "return")


@pytest.mark.parametrize("content, needle", [(None, "--run"), (b"\x89garbage", "run.json"),
                                             (b'{"method": ["x"]}', "method"), (b'{"method": "hierarchical"}',
                                                                                 "model.zip")])
def test_policies_export_bad_run_directory(capsys, tmp_path, content, needle):
    from policies.export import main

    run = tmp_path / "run"
    if content is not None:
        run.mkdir()
        (run / "run.json").write_bytes(content)
    assert needle in one_line_exit_2(capsys, lambda: main(["--run", str(run), "--out", str(tmp_path / "p.onnx")]))


def test_policies_report_corrupt_summary(capsys, tmp_path):
    from policies.report import main

    (tmp_path / "learning_summary.json").write_bytes(RANDOM_BYTES)
    proc = run_cli("policies.report", "--reports", str(tmp_path), "--no-cards")
    assert_one_line_bad_input(proc, "learning_summary.json")
    assert "--reports" in one_line_exit_2(capsys, lambda: main(["--reports", str(tmp_path / "none")]))


def test_policies_cli_checks_types():
    import argparse

    from policies import cli_checks as cc

    assert cc.positive_float("2.5") == 2.5 and cc.finite_float("-3") == -3.0 and cc.positive_int("7") == 7
    assert cc.float_in(0.0, 1.0)("1") == 1.0 and cc.non_negative_float("0") == 0.0
    for parse, text in [(cc.positive_float, "0"), (cc.positive_float, "nan"), (cc.finite_float, "inf"),
                        (cc.positive_int, "1e3"), (cc.positive_int, "0"), (cc.float_in(0.0, 1.0), "1.5"),
                        (cc.non_negative_float, "-0.1")]:
        with pytest.raises(argparse.ArgumentTypeError):
            parse(text)


# ---------------------------------------------------------------------- every numeric config key: the family
def _numeric_leaves(node, prefix=""):
    """(dotted key, value) of every number in a config tree, list items included."""
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _numeric_leaves(v, f"{prefix}{k}.")
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _numeric_leaves(v, f"{prefix[:-1]}[{i}].")
    elif isinstance(node, (int, float)) and not isinstance(node, bool):
        yield prefix[:-1], node


def _with(data, dotted: str, value):
    data = json.loads(json.dumps(data))
    node, parts = data, dotted.replace("[", ".[").split(".")
    for p in parts[:-1]:
        node = node[int(p[1:-1])] if p.startswith("[") else node[p]
    last = parts[-1]
    node[int(last[1:-1]) if last.startswith("[") else last] = value
    return data


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, 10**400])
def test_every_numeric_config_key_refuses_non_finite(bad):
    base = read_config_tree(str(HARNESS_YAML))
    source = str(HARNESS_YAML)
    leaves = list(_numeric_leaves(base))
    assert len(leaves) > 80  # the whole schema, list items included
    for key, _ in leaves:
        with pytest.raises(ConfigError) as err:
            load_config_dict(_with(base, key, bad), source)
        assert key.split("[")[0].split(".")[-1] in str(err.value) and source in str(err.value), (key, err.value)


def test_harness_start_needs_three_numbers():
    base = read_config_tree(str(HARNESS_YAML))
    with pytest.raises(ConfigError, match=r"harness\.start"):
        load_config_dict(_with(base, "harness.start", [0.0, 1.0]), str(HARNESS_YAML))


@pytest.mark.parametrize("content, needle", [(RANDOM_BYTES, "UTF-8"), (b"a: [1, 2", "YAML"),
                                             (b"robot: 2026-13-45\n", "YAML cannot build"), (b"", "mapping"),
                                             (b"1: 2\nrobot: {}\n", "expected one of the keys")])
def test_config_file_problems_are_config_errors(tmp_path, content, needle):
    path = tmp_path / "c.yaml"
    path.write_bytes(content)
    with pytest.raises(ConfigError) as err:
        load_config(str(path))
    assert str(path) in str(err.value) and needle in str(err.value)


# ------------------------------------------------------------------------------- journald priority prefixes
def _log_lines(tmp_path, journal: bool) -> list[str]:
    import structlog

    from firmware_py.telemetry.eventlog import configure_logging

    out = tmp_path / "stdout.txt"
    with open(out, "w", encoding="utf-8") as stream:
        st = os.fstat(stream.fileno())
        os.environ["JOURNAL_STREAM"] = f"{st.st_dev}:{st.st_ino}" if journal else "1:1"
        try:
            configure_logging(tmp_path, stream=stream)
            log = structlog.get_logger("daemon")
            log.error("bus_lost", port="/dev/ttyACM0")
            log.warning("slow_frame")
            log.info("run_started", value=math.nan)
        finally:
            configure_logging(None, stream=sys.stderr)
            os.environ.pop("JOURNAL_STREAM", None)
    return out.read_text().splitlines()


def test_journal_lines_start_with_their_syslog_priority(tmp_path):
    """systemd's SyslogLevelPrefix: `<3>` makes a line priority err, so `journalctl -p err` finds it."""
    lines = _log_lines(tmp_path, journal=True)
    assert [ln[:3] for ln in lines] == ["<3>", "<4>", "<6>"]
    assert json.loads(lines[2][3:])["value"] is None  # and each line, after its prefix, is strict JSON
    events = (tmp_path / "events.jsonl").read_text().splitlines()
    assert [json.loads(e)["event"] for e in events] == ["bus_lost", "slow_frame", "run_started"]  # no prefix


def test_no_priority_prefix_when_stdout_is_not_the_journal(tmp_path):
    lines = _log_lines(tmp_path, journal=False)
    assert all(ln.startswith("{") for ln in lines) and len(lines) == 3


# ------------------------------------------------------------------------------------------ Python version
def test_requires_python_is_what_the_code_needs():
    """`typing.Self` and `datetime.UTC` need 3.11: pyproject says so, and ruff checks the code at that target."""
    import tomllib

    meta = tomllib.loads((REPO / "pyproject.toml").read_text())
    floor = meta["project"]["requires-python"].split("#")[0].strip()
    assert floor == ">=3.11"
    assert meta["tool"]["ruff"]["target-version"] == "py311"
    uses_311 = [p for p in (REPO / "firmware_py").rglob("*.py")
                if "import Any, Self" in p.read_text() or "from datetime import UTC" in p.read_text()]
    assert uses_311  # the reason for the floor is still there; drop both together

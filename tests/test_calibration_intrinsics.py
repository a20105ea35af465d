"""Intrinsics from the real photographs, the CLI's failure modes and the output file."""

import os
import shutil
import subprocess
import sys

import cv2
import numpy as np
import pytest
import yaml

from calibration.__main__ import main
from calibration.boards import BoardSpecError, Detection, parse_board
from calibration.capture import ViewCollector, collect_live, frames_from_dir
from calibration.intrinsics import View, calibrate
from firmware_py.localization.intrinsics import load_intrinsics
from tests.conftest import EXTERNAL_DIR

REAL = str(EXTERNAL_DIR / "chessboard-9x6")
BOARD = "chessboard:9x6:0.025"  # square size not recorded; it does not enter the intrinsics
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# what the intrinsics command writes: the keys the issue asks for, and the board and view count
KEYS = ("camera_matrix", "distortion_coefficients", "image_width", "image_height", "rms", "date", "board",
        "views_used")
needs_real = pytest.mark.skipif(not os.path.isdir(REAL), reason="real chessboard photographs not present")


def fs_string(path, key):
    fs = cv2.FileStorage(path, cv2.FILE_STORAGE_READ)
    try:
        return fs.getNode(key).string()
    finally:
        fs.release()


def views_used(path):
    fs = cv2.FileStorage(path, cv2.FILE_STORAGE_READ)
    try:
        return int(fs.getNode("views_used").real())
    finally:
        fs.release()


@pytest.fixture(scope="module")
def real_result(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("real") / "intrinsics.yaml")
    rc = main(["intrinsics", "--images", REAL, "--board", BOARD, "--out", out])
    return rc, out


@needs_real
def test_real_photographs_calibrate_below_one_pixel(real_result, capsys):
    rc, out = real_result
    assert rc == 0
    intr = load_intrinsics(out)  # the daemon's loader
    assert intr.rms_px < 1.0 and (intr.width, intr.height) == (960, 720) and len(intr.dist) == 5
    assert views_used(out) >= 14  # 16 photographs, at most a couple rejected
    fx, fy, cx, cy = intr.camera_params
    assert 900 < fx < 1050 and 900 < fy < 1050 and abs(cx - 480) < 80 and abs(cy - 360) < 80
    # The OpenCV file and its ROS camera_info twin, and no temp file left beside them.
    assert sorted(os.listdir(os.path.dirname(out))) == ["intrinsics.camera_info.yaml", "intrinsics.yaml"]


@needs_real
def test_camera_info_twin_holds_the_same_calibration(real_result):
    """ROS tools read camera_info YAML: the calibration writes one beside the OpenCV file, with the
    camera_calibration_parsers fields, and the daemon's loader reads it back to the same values."""
    _, out = real_result
    ros_path = os.path.join(os.path.dirname(out), "intrinsics.camera_info.yaml")
    with open(ros_path) as fh:
        doc = yaml.safe_load(fh)
    assert {"image_width", "image_height", "camera_name", "camera_matrix", "distortion_model",
            "distortion_coefficients", "rectification_matrix", "projection_matrix"} <= doc.keys()
    assert doc["distortion_model"] == "plumb_bob" and doc["projection_matrix"]["cols"] == 4
    ros, cv = load_intrinsics(ros_path), load_intrinsics(out)
    assert ros.camera_params == pytest.approx(cv.camera_params, abs=1e-9)
    assert ros.dist == pytest.approx(cv.dist, abs=1e-12) and (ros.width, ros.height) == (cv.width, cv.height)


@needs_real
def test_output_read_back_by_filestorage(real_result):
    _, out = real_result
    fs = cv2.FileStorage(out, cv2.FILE_STORAGE_READ)
    for key in KEYS:
        assert not fs.getNode(key).empty(), key
    k = fs.getNode("camera_matrix").mat()
    d = fs.getNode("distortion_coefficients").mat()
    assert k.shape == (3, 3) and k[2, 2] == 1.0 and k[0, 1] == 0.0
    assert d.shape == (1, 5)
    assert int(fs.getNode("image_width").real()) == 960 and int(fs.getNode("image_height").real()) == 720
    assert 0 < fs.getNode("rms").real() < 1.0
    assert fs.getNode("board").string() == BOARD
    assert fs.getNode("date").string()[:2] == "20"
    fs.release()
    intr = load_intrinsics(out)
    np.testing.assert_array_equal(intr.matrix, k)
    assert intr.date == fs_string(out, "date")


@needs_real
def test_too_few_views_fails_and_keeps_existing_file(tmp_path, capsys):
    imgs = tmp_path / "imgs"
    imgs.mkdir()
    for n in ("left1.jpg", "left2.jpg", "left3.jpg", "left4.jpg"):
        shutil.copy(os.path.join(REAL, n), imgs / n)
    out = tmp_path / "K.yaml"
    out.write_text("previous calibration\n")
    rc = main(["intrinsics", "--images", str(imgs), "--board", BOARD, "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 3
    assert "only 4 usable views" in err and "need 10" in err and "capture more views" in err
    assert out.read_text() == "previous calibration\n"
    assert sorted(os.listdir(tmp_path)) == ["K.yaml", "imgs"]


@needs_real
def test_rms_over_limit_fails_and_keeps_existing_file(tmp_path, capsys):
    out = tmp_path / "K.yaml"
    out.write_text("previous\n")
    rc = main(["intrinsics", "--images", REAL, "--board", BOARD, "--out", str(out), "--max-rms", "0.05"])
    assert rc == 3
    assert "above the limit 0.050 px" in capsys.readouterr().err
    assert out.read_text() == "previous\n"


def _run_cli(*args):
    return subprocess.run(
        [sys.executable, "-m", "calibration", *args],
        cwd=ROOT,
        check=False,
        capture_output=True,
        text=True,
        timeout=60,
    )


@pytest.mark.parametrize(
    "spec", ["chessboard:9x6", "chessboard:9by6:0.02", "chessboard:9x6:-1", "hexboard:3x3:1"]
)
def test_bad_board_spec_is_one_line_exit_2(tmp_path, spec):
    r = _run_cli("intrinsics", "--images", str(tmp_path), "--board", spec, "--out", str(tmp_path / "K.yaml"))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "--board" in lines[0] and "COLSxROWS" in lines[0]
    assert "Traceback" not in r.stderr


def test_missing_dir_and_empty_dir_exit_2(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        main(["intrinsics", "--images", str(tmp_path / "nope"), "--board", BOARD, "--out", "K.yaml"])
    assert e.value.code == 2
    assert "--images" in capsys.readouterr().err
    assert main(["intrinsics", "--images", str(tmp_path), "--board", BOARD, "--out", "K.yaml"]) == 2
    assert "no images" in capsys.readouterr().err


def test_help_on_every_command():
    for cmd in ([], ["intrinsics"], ["markers"]):
        r = _run_cli(*cmd, "--help")
        assert r.returncode == 0 and "usage:" in r.stdout


def test_board_spec_parsing():
    b = parse_board("chessboard:9x6:0.025")
    assert (b.kind, b.cols, b.rows, b.square_m) == ("chessboard", 9, 6, 0.025)
    assert parse_board(b.spec) == b
    c = parse_board("charuco:7x5:0.04:0.03")
    assert c.dictionary == "DICT_4X4_50" and parse_board(c.spec) == c
    for bad in ("charuco:7x5:0.04:0.05", "charuco:7x5:0.04:0.03:DICT_NOPE", "chessboard:2x6:0.02", ""):
        with pytest.raises(BoardSpecError):
            parse_board(bad)


@needs_real
def test_live_capture_logic_on_photographs():
    """Each photograph shown for 3 frames (held still), then the whole set again: every pose becomes one
    view, the first frame of each is 'moving', the repeats are 'too close'."""
    board = parse_board(BOARD)
    frames = list(frames_from_dir(REAL))

    def source():
        for name, f in frames + frames:
            for k in range(3):
                yield f"{name}#{k}", f

    col = collect_live(source(), ViewCollector(board), min_views=10)
    assert len(col.views) == len(frames) == 16
    assert [v.name for v in col.views] == [f"{n}#1" for n, _ in frames]
    assert col.coverage_cells().mean() > 0.4
    assert "enough views" in col.status(10)
    assert col.overlay(frames[0][1], 10).shape == frames[0][1].shape
    sol = calibrate(col.views, col.image_size, min_views=10)
    assert sol.rms < 1.0

    # The user finishing (ESC/Enter in show()) stops the loop.
    calls = []

    def show(image, status):
        calls.append(status)
        return len(calls) == 7

    col2 = collect_live(source(), ViewCollector(board), min_views=10, show=show)
    assert len(calls) == 7 and len(col2.views) == 2


@needs_real
def test_bad_view_is_rejected_and_calibration_redone():
    board = parse_board(BOARD)
    detect = board.detector()
    views = [View(n, detect(cv2.cvtColor(f, cv2.COLOR_BGR2GRAY))) for n, f in frames_from_dir(REAL)]
    # A view whose corners are off by ~3 px (as with a board bent or moving during the exposure).
    noisy = views[5].detection.image_points + np.random.default_rng(0).normal(0, 3.0, (54, 1, 2))
    views[5] = View("corrupted", Detection(views[5].detection.object_points, noisy.astype(np.float32)))
    sol = calibrate(views, (960, 720), min_views=10)
    assert [n for n, _ in sol.rejected] == ["corrupted"] and sol.rejected[0][1] > 2.0
    assert len(sol.used) == 15 and sol.rms < 1.0


@needs_real
def test_live_command_end_to_end_on_a_video_file(tmp_path, capsys):
    """--camera takes anything VideoCapture opens; a video of the photographs stands in for the camera."""
    video = str(tmp_path / "session.avi")
    writer = cv2.VideoWriter(video, cv2.VideoWriter_fourcc(*"MJPG"), 10, (960, 720))
    if not writer.isOpened():
        pytest.skip("this OpenCV build cannot write MJPG")
    for _, frame in frames_from_dir(REAL):
        for _ in range(3):
            writer.write(frame)
    writer.release()
    out, saved = tmp_path / "K.yaml", tmp_path / "views"
    args = ["intrinsics", "--camera", video, "--board", BOARD, "--out", str(out), "--save-views", str(saved)]
    assert main(args) == 0
    assert views_used(str(out)) == 16 and load_intrinsics(str(out)).rms_px < 1.0
    assert len(os.listdir(saved)) == 16
    assert capsys.readouterr().err.count("captured") == 16


def _lone_config(tmp_path, camera="width: 960, height: 720"):
    """The robot config alone in a folder: the intrinsics, marker map and policy it names do not exist."""
    with open(os.path.join(ROOT, "firmware_py", "configs", "robot.yaml"), encoding="utf-8") as fh:
        text = fh.read()
    path = tmp_path / "robot.yaml"
    path.write_text(text.replace("width: 640, height: 480", camera))
    return path


@needs_real
def test_config_whose_intrinsics_file_does_not_exist_yet(tmp_path, capsys):
    """A new robot: --config writes the intrinsics file the config names (relative to it) though neither it
    nor the other files the config names exist yet."""
    cfg = _lone_config(tmp_path)
    assert main(["intrinsics", "--images", REAL, "--board", BOARD, "--config", str(cfg)]) == 0
    intr = load_intrinsics(str(tmp_path / "intrinsics_d435i_640x480.yaml"))
    assert (intr.width, intr.height) == (960, 720) and intr.rms_px < 1.0
    assert str(tmp_path / "intrinsics_d435i_640x480.yaml") in capsys.readouterr().out


def test_config_errors_name_the_file_and_the_key(tmp_path, capsys):
    """The config is read by the project's loader: a missing key is one line naming the file and the key."""
    cfg = _lone_config(tmp_path, camera="height: 720")
    assert main(["intrinsics", "--images", str(tmp_path), "--board", BOARD, "--config", str(cfg)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and str(cfg) in lines[0] and "devices.camera.width: missing" in lines[0]

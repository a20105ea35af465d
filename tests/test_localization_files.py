"""Marker-map and intrinsics files: loading, validation errors that name the file and key, round trip."""
import math
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from firmware_py.localization import (
    CameraIntrinsics,
    IntrinsicsError,
    MarkerMapError,
    detect_cli,
    load_intrinsics,
    load_marker_map,
    parse_intrinsics_arg,
    write_intrinsics,
)

GOOD_MAP = """\
tag_family: tag36h11
tag_size_m: 0.30
markers:
  - {id: 0, position_m: [0.0, 3.5, 0.25], facing_yaw_rad: -1.5707963}
  - {id: 7, position_m: [7.5, 0, 0.3], facing_yaw_rad: 3.14159265}
"""


def write(tmp_path, text, name="markers.yaml"):
    p = tmp_path / name
    p.write_text(text)
    return str(p)


def test_marker_map_loads(tmp_path):
    mm = load_marker_map(write(tmp_path, GOOD_MAP))
    assert mm.tag_family == "tag36h11" and mm.tag_size_m == 0.30 and len(mm) == 2
    m = mm.get(0)
    assert m.position_m.tolist() == [0.0, 3.5, 0.25]
    assert m.beta_rad == pytest.approx(math.pi / 2)  # face points −y: the camera looks along +y
    assert mm.get(7).beta_rad == pytest.approx(0.0, abs=1e-7)
    assert 7 in mm and 3 not in mm and mm.get(3) is None
    # R^w_tgt: tag z (into the board) is the viewing direction β, tag y is down
    r = m.rotation_tag_to_world
    assert r[:, 2] == pytest.approx([0.0, 1.0, 0.0], abs=1e-7)
    assert r[:, 1] == pytest.approx([0.0, 0.0, -1.0])


@pytest.mark.parametrize("text, key, words", [
    (GOOD_MAP.replace("id: 7", "id: 0"), "markers[1].id", "duplicate"),
    (GOOD_MAP.replace("tag_size_m: 0.30\n", ""), "tag_size_m", "missing"),
    (GOOD_MAP.replace("tag_size_m: 0.30", "tag_size_m: big"), "tag_size_m", "number"),
    (GOOD_MAP.replace("tag_size_m: 0.30", "tag_size_m: -0.3"), "tag_size_m", "> 0"),
    (GOOD_MAP.replace("tag_family: tag36h11", "tag_family: 36"), "tag_family", "family"),
    (GOOD_MAP.replace(", facing_yaw_rad: 3.14159265", ""), "markers[1].facing_yaw_rad", "missing"),
    (GOOD_MAP.replace("facing_yaw_rad: 3.14159265", "facing_yaw_deg: 180"), "markers[1].facing_yaw_deg", "unknown"),
    (GOOD_MAP.replace("[7.5, 0, 0.3]", "[7.5, 0]"), "markers[1].position_m", "[x, y, z]"),
    (GOOD_MAP.replace("[7.5, 0, 0.3]", "[7.5, zero, 0.3]"), "markers[1].position_m[1]", "number"),
    (GOOD_MAP.replace("id: 7", "id: seven"), "markers[1].id", "integer"),
    (GOOD_MAP.replace("id: 7", "id: true"), "markers[1].id", "integer"),
    (GOOD_MAP.replace("id: 7", "id: -1"), "markers[1].id", "integer"),
    (GOOD_MAP + "extra: 1\n", "extra", "unknown"),
    ("tag_family: tag36h11\ntag_size_m: 0.3\nmarkers: []\n", "markers", "non-empty"),
    ("tag_family: tag36h11\ntag_size_m: 0.3\nmarkers: [5]\n", "markers[0]", "mapping"),
])
def test_marker_map_errors_name_file_and_key(tmp_path, text, key, words):
    path = write(tmp_path, text)
    with pytest.raises(MarkerMapError) as exc:
        load_marker_map(path)
    assert exc.value.key == key and exc.value.path == path
    msg = str(exc.value)
    assert path in msg and f"'{key}'" in msg and words in msg and "\n" not in msg


def test_marker_map_unreadable_files(tmp_path):
    with pytest.raises(MarkerMapError, match="cannot read"):
        load_marker_map(str(tmp_path / "nope.yaml"))
    with pytest.raises(MarkerMapError, match="not valid YAML at line"):
        load_marker_map(write(tmp_path, "tag_family: tag36h11\nmarkers: [\n"))
    with pytest.raises(MarkerMapError, match="mapping"):
        load_marker_map(write(tmp_path, "- 1\n- 2\n"))


def test_intrinsics_round_trip(tmp_path):
    intr = CameraIntrinsics(612.5, 611.0, 321.25, 239.5, (0.1, -0.2, 0.001, 0.002, 0.05), 640, 480, 0.31,
                            "2026-12-13")
    path = str(tmp_path / "sub" / "intr.yaml")
    write_intrinsics(path, intr, extra={"board": "chessboard:9x6:0.025", "views_used": 14})
    back = load_intrinsics(path)
    assert back == intr
    text = Path(path).read_text()
    assert "!!opencv-matrix" in text and "board" in text
    assert not [p for p in Path(path).parent.iterdir() if p.name != "intr.yaml"]  # no temp file left


def test_intrinsics_without_distortion_key(tmp_path):
    path = write(tmp_path, "%YAML:1.0\n---\ncamera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n"
                 "   data: [ 600., 0., 320., 0., 600., 240., 0., 0., 1. ]\nimage_width: 640\nimage_height: 480\n",
                 "intr.yaml")
    intr = load_intrinsics(path)
    assert intr.dist == () and not intr.has_distortion and intr.rms_px is None


K_OK = ("camera_matrix: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n"
        "   data: [600., 0., 320., 0., 600., 240., 0., 0., 1.]\n")
K_2X2 = "camera_matrix: !!opencv-matrix\n   rows: 2\n   cols: 2\n   dt: d\n   data: [1., 0., 0., 1.]\n"
DIST_3 = "distortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: 3\n   dt: d\n   data: [0.1, 0.2, 0.3]\n"
SIZE = "image_width: 640\nimage_height: 480\n"


@pytest.mark.parametrize("body, key", [
    (SIZE, "camera_matrix"),
    (K_2X2 + SIZE, "camera_matrix"),
    (K_OK + "image_height: 480\n", "image_width"),
    (K_OK + "image_width: 640.5\nimage_height: 480\n", "image_width"),
    (K_OK + DIST_3 + SIZE, "distortion_coefficients"),
])
def test_intrinsics_errors_name_file_and_key(tmp_path, body, key):
    path = write(tmp_path, "%YAML:1.0\n---\n" + body, "intr.yaml")
    with pytest.raises(IntrinsicsError) as exc:
        load_intrinsics(path)
    assert exc.value.key == key and path in str(exc.value)


def test_intrinsics_unreadable(tmp_path):
    with pytest.raises(IntrinsicsError, match="no such file"):
        load_intrinsics(str(tmp_path / "none.yaml"))
    with pytest.raises(IntrinsicsError, match="readable"):
        load_intrinsics(write(tmp_path, "%YAML:1.0\n---\nfoo: [1, 2\n", "bad.yaml"))


def test_parse_intrinsics_arg():
    assert parse_intrinsics_arg("1,2,3,4").camera_params == (1.0, 2.0, 3.0, 4.0)
    for bad in ("1,2,3", "a,b,c,d", "1,2,3,4,5", "", "0,1,2,3", "nan,1,2,3"):
        with pytest.raises(ValueError):
            parse_intrinsics_arg(bad)


@pytest.mark.parametrize("argv", [
    ["/nonexistent.png", "--intrinsics", "300,300,320,240", "--tag-size", "0.1", "--json"],
    ["IMAGE", "--intrinsics", "300,300,320", "--tag-size", "0.1", "--json"],
    ["IMAGE", "--intrinsics", "300,300,320,x", "--tag-size", "0.1"],
    ["IMAGE", "--intrinsics", "300,300,320,240", "--tag-size", "-1"],
    ["IMAGE", "--intrinsics", "300,300,320,240", "--tag-size", "abc"],
    ["IMAGE", "--tag-size", "0.1"],
    ["NOTIMAGE", "--intrinsics", "300,300,320,240", "--tag-size", "0.1"],
    ["IMAGE", "--intrinsics", "300,300,320,240", "--tag-size", "0.1", "--family", "tagNope"],
])
def test_detect_cli_bad_input_exit_2(tmp_path, capsys, argv):
    image = tmp_path / "frame.png"
    cv2.imwrite(str(image), np.full((48, 64), 200, np.uint8))
    (tmp_path / "text.png").write_text("not a png")
    argv = [str(image) if a == "IMAGE" else str(tmp_path / "text.png") if a == "NOTIMAGE" else a for a in argv]
    assert detect_cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("detect: ") and "Traceback" not in err


def test_detect_cli_empty_image_prints_empty_list(tmp_path, capsys):
    image = tmp_path / "frame.png"
    cv2.imwrite(str(image), np.full((48, 64), 200, np.uint8))
    assert detect_cli.main([str(image), "--intrinsics", "60,60,32,24", "--tag-size", "0.1", "--json"]) == 0
    assert capsys.readouterr().out.strip() == "[]"


def test_detect_cli_as_a_process_has_no_traceback():
    r = subprocess.run([sys.executable, "-m", "firmware_py.localization.detect_cli", "/nonexistent.png",
                        "--intrinsics", "1,2,3", "--tag-size", "0.1", "--json"], capture_output=True, text=True,
                       timeout=60, check=False)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr


def test_a_bad_map_and_bad_intrinsics_are_one_kind_of_error_naming_file_and_key(tmp_path):
    """The CLIs catch InputFileError once (exit 2, one line); each kind still says which file it was."""
    from firmware_py.input_file import InputFileError

    bad_map = write(tmp_path, GOOD_MAP.replace("id: 7", "id: 0"))
    bad_intrinsics = write(tmp_path, "camera_matrix: 3\n", "intrinsics.yaml")
    with pytest.raises(InputFileError) as map_err:
        load_marker_map(bad_map)
    with pytest.raises(InputFileError) as intr_err:
        load_intrinsics(bad_intrinsics)
    assert isinstance(map_err.value, MarkerMapError) and isinstance(intr_err.value, IntrinsicsError)
    for err, path in ((map_err.value, bad_map), (intr_err.value, bad_intrinsics)):
        assert err.path == path and str(err).startswith(f"{path}: key '{err.key}': ") and "\n" not in str(err)

"""Marker sheets: the printed tag decodes to its id and its black square has the true size at the DPI."""

import os
import shutil
import subprocess
import sys

import cv2
import numpy as np
import pytest
import yaml
from PIL import Image

from calibration.__main__ import main
from firmware_py.localization.detector import TagDetector
from firmware_py.localization.intrinsics import CameraIntrinsics
from firmware_py.localization.marker_map import MarkerMapError, load_marker_map

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MAP = {
    "tag_family": "tag36h11",
    "tag_size_m": 0.30,
    "markers": [
        {"id": 0, "position_m": [2.0, 1.0, 0.25], "facing_yaw_rad": 1.5708},
        {"id": 586, "position_m": [4.0, -1.0, 0.25], "facing_yaw_rad": -1.5708},
    ],
}


def write_map(tmp_path, doc, name="markers.yaml"):
    p = tmp_path / name
    p.write_text(yaml.safe_dump(doc) if isinstance(doc, dict) else doc)
    return str(p)


def black_square_px(img):
    """Side of the largest dark square blob (the tag's black border), measured on the pixels."""
    inv = (img < 128).astype(np.uint8)
    _, _, stats, _ = cv2.connectedComponentsWithStats(inv, connectivity=4)
    i = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    return stats[i, cv2.CC_STAT_WIDTH], stats[i, cv2.CC_STAT_HEIGHT]


@pytest.mark.parametrize("size_m,dpi", [(0.30, 72), (0.05, 300)])
def test_sheets_decode_and_have_true_size(tmp_path, size_m, dpi):
    path = write_map(tmp_path, {**MAP, "tag_size_m": size_m})
    out = tmp_path / "sheets"
    assert main(["markers", "--map", path, "--out", str(out), "--dpi", str(dpi)]) == 0
    expected_px = size_m / 0.0254 * dpi
    # the robot's detector wrapper: it frees pupil-apriltags' detector safely (a bare Detector can segfault
    # when collected, pupil-labs/apriltags#34)
    at = TagDetector("tag36h11", quad_decimate=1.0)
    aruco = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_APRILTAG_36h11))
    for m in MAP["markers"]:
        png = out / f"tag36h11_id{m['id']:03d}.png"
        assert png.exists() and (out / f"tag36h11_id{m['id']:03d}.pdf").exists()
        img = cv2.imread(str(png), cv2.IMREAD_GRAYSCALE)
        # Detectors are made for camera images; a print-resolution sheet is first brought to ~1000 px.
        s = min(1.0, 1000 / max(img.shape))
        small = cv2.resize(img, None, fx=s, fy=s, interpolation=cv2.INTER_AREA) if s < 1 else img
        h_px, w_px = small.shape
        dets = at.detect(small, CameraIntrinsics(1000.0, 1000.0, w_px / 2, h_px / 2), size_m)
        assert [d.id for d in dets] == [m["id"]]
        corners = dets[0].corners_px / s
        sides = np.linalg.norm(corners - np.roll(corners, 1, axis=0), axis=1)
        assert np.abs(sides - expected_px).max() < 1.0 / s + 1.0  # detector corners: within a (scaled) pixel
        _, ids, _ = aruco.detectMarkers(small)
        assert ids is not None and ids.ravel().tolist() == [m["id"]]
        w, h = black_square_px(img)  # the pixels themselves: within 1 px of the true size
        assert abs(w - expected_px) < 1.0 and abs(h - expected_px) < 1.0, (w, h, expected_px)
        assert tuple(round(v) for v in Image.open(png).info["dpi"]) == (dpi, dpi)
    at.close()


@pytest.mark.parametrize(
    "change,needle",
    [
        (
            lambda d: d["markers"].append({"id": 0, "position_m": [0, 0, 0], "facing_yaw_rad": 0}),
            "key 'markers[2].id': duplicate id 0",
        ),
        (lambda d: d["markers"][1].update(id=587), "key 'markers[1].id': 587 is outside tag36h11 (ids 0..586)"),
        (lambda d: d["markers"][0].pop("facing_yaw_rad"), "key 'markers[0].facing_yaw_rad': missing"),
        (lambda d: d.pop("tag_size_m"), "key 'tag_size_m': missing"),
        (lambda d: d.update(tag_family="tag99h1"), "key 'tag_family': 'tag99h1' is not one of"),
        (lambda d: d["markers"][0].update(position_m=[1, 2]), "markers[0].position_m"),
        (lambda d: d.update(tag_size_m=-0.1), "key 'tag_size_m': expected > 0"),
        (lambda d: d["markers"][0].update(facing_yaw_deg=90), "key 'markers[0].facing_yaw_deg': unknown key"),
    ],
)
def test_bad_maps_are_rejected_with_the_key(tmp_path, change, needle):
    doc = yaml.safe_load(yaml.safe_dump(MAP))
    change(doc)
    path = write_map(tmp_path, doc)
    with pytest.raises(MarkerMapError) as e:
        load_marker_map(path)
    assert needle in str(e.value) and path in str(e.value)


def test_bad_map_cli_is_one_line_exit_2(tmp_path):
    path = write_map(tmp_path, "tag_family: tag36h11\nmarkers: [\n")
    r = subprocess.run(
        [sys.executable, "-m", "calibration", "markers", "--map", path, "--out", str(tmp_path)],
        cwd=ROOT,
        check=False,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1 and "not valid YAML" in r.stderr
    assert not list(tmp_path.glob("*.png"))


def test_valid_map_of_a_family_opencv_cannot_draw_is_exit_2(tmp_path, capsys):
    """tagStandard41h12 is a valid map for the robot's detector, but this tool cannot print it."""
    path = write_map(tmp_path, {**MAP, "tag_family": "tagStandard41h12"})
    load_marker_map(path)  # the daemon accepts it
    assert main(["markers", "--map", path, "--out", str(tmp_path / "s")]) == 2
    assert "cannot be printed" in capsys.readouterr().err
    assert not (tmp_path / "s").exists()


def test_sheets_for_the_configs_marker_map(tmp_path):
    """--config prints the map the daemon loads (localization.marker_map_file, relative to the config)."""
    cfg_dir = os.path.join(ROOT, "firmware_py", "configs")
    out = tmp_path / "sheets"
    assert main(["markers", "--config", os.path.join(cfg_dir, "robot.yaml"), "--out", str(out), "--dpi", "36",
                 "--no-pdf"]) == 0
    ids = sorted(load_marker_map(os.path.join(cfg_dir, "markers_arena.yaml")).markers)
    assert sorted(p.name for p in out.iterdir()) == [f"tag36h11_id{i:03d}.png" for i in ids]


def test_sheets_before_the_camera_is_calibrated(tmp_path):
    """--config needs the marker map, not the intrinsics file (the sheets may be printed first)."""
    cfg_dir = os.path.join(ROOT, "firmware_py", "configs")
    shutil.copy(os.path.join(cfg_dir, "robot.yaml"), tmp_path / "robot.yaml")
    shutil.copy(os.path.join(cfg_dir, "markers_arena.yaml"), tmp_path / "markers_arena.yaml")
    out = tmp_path / "sheets"
    assert main(["markers", "--config", str(tmp_path / "robot.yaml"), "--out", str(out), "--dpi", "36",
                 "--no-pdf"]) == 0
    assert len(list(out.iterdir())) == len(load_marker_map(str(tmp_path / "markers_arena.yaml")).markers)

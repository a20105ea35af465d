"""Detection on real photographs (/work/shared/external/apriltag-rotation): tag36h11 id 76, side 0.065 m,
turned about its vertical axis by the angle in the file name.

Measured with these intrinsics (decimate 2): |θ_ac − file angle| ≤ 4.6° (mean −1.9°, the worst at +10°), and
distance 0.207–0.215 m. The README says the camera was 0.30 m away, but with fx ≈ 330 px a 0.065 m tag that
spans ≈103 px is 330·0.065/103 ≈ 0.21 m away: the README's distance, tag size and focal length cannot all be
right, and the detector can only report the scale its inputs imply. The test checks the 0.21 m it implies.
"""
import itertools
import json
import math
import re
from pathlib import Path

import cv2
import numpy as np
import pytest

from firmware_py.localization import CameraIntrinsics, TagDetector, detect_cli
from tests.conftest import EXTERNAL_DIR

DATA = EXTERNAL_DIR / "apriltag-rotation"
INTR = CameraIntrinsics(329.8729619143081, 332.94611303946357, 528.0, 396.0, (), 1056, 792)
TAG_SIZE_M = 0.065
THETA_TOL_DEG = 5.0

pytestmark = pytest.mark.skipif(not DATA.is_dir(), reason="real test images not present")


def _angle_deg(path: Path) -> int:
    return int(re.search(r"_(-?\d+)\.png$", path.name).group(1))


IMAGES = sorted(DATA.glob("test_image_rotation_*.png"), key=_angle_deg) if DATA.is_dir() else []


@pytest.fixture(scope="module")
def detector():
    return TagDetector(quad_decimate=2.0)


@pytest.fixture(scope="module")
def frames():
    return {p: cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in IMAGES}


def test_all_fifteen_images_present():
    assert len(IMAGES) == 15


@pytest.mark.parametrize("path", IMAGES, ids=lambda p: p.stem)
def test_detects_tag_76_with_file_name_angle(detector, frames, path):
    dets = detector.detect(frames[path], INTR, TAG_SIZE_M)
    assert [d.id for d in dets] == [76]
    d = dets[0]
    assert abs(math.degrees(d.theta_ac_rad) - _angle_deg(path)) <= THETA_TOL_DEG
    assert 0.20 <= d.distance_m <= 0.225
    assert np.allclose(np.linalg.norm(d.camera_in_tag_m), d.distance_m)
    assert d.camera_in_tag_m[2] < 0  # the camera is in front of the printed face (tag z points into the board)


def test_theta_ac_monotonic_in_file_angle(detector, frames):
    thetas = [detector.detect(frames[p], INTR, TAG_SIZE_M)[0].theta_ac_rad for p in IMAGES]
    assert all(b > a for a, b in itertools.pairwise(thetas))


@pytest.mark.parametrize("path", IMAGES[::2], ids=lambda p: p.stem)
def test_roi_path_agrees_with_full_frame(frames, path):
    det = TagDetector(quad_decimate=2.0)
    full = det.track(frames[path], INTR, TAG_SIZE_M, focus_id=76)
    assert det.last_path == "full"
    roi = det.track(frames[path], INTR, TAG_SIZE_M, focus_id=76)
    assert det.last_path == "roi"
    a, b = full[0], roi[0]
    assert np.abs(a.corners_px - b.corners_px).max() <= 0.5
    assert np.abs(a.center_px - b.center_px).max() <= 0.5
    assert abs(a.theta_ac_rad - b.theta_ac_rad) <= math.radians(0.5)
    assert np.linalg.norm(a.pose_t - b.pose_t) <= 1e-3


def test_detect_cli_json_on_real_image(capsys):
    path = DATA / "test_image_rotation_30.png"
    rc = detect_cli.main([str(path), "--intrinsics", "329.8729619143081,332.94611303946357,528.0,396.0",
                          "--tag-size", "0.065", "--json"])
    assert rc == 0
    tags = json.loads(capsys.readouterr().out)
    assert len(tags) == 1 and tags[0]["id"] == 76
    assert set(tags[0]) >= {"id", "theta_ac", "distance_m", "camera_in_tag_m"}
    assert abs(math.degrees(tags[0]["theta_ac"]) - 30) <= THETA_TOL_DEG
    assert len(tags[0]["camera_in_tag_m"]) == 3

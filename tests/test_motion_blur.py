"""Motion blur of the camera twin: frames smeared along their image motion over the exposure, and only then."""
from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from firmware_py.config import load_config
from firmware_py.daemon.clock import SimClock
from firmware_py.localization.marker_map import load_marker_map
from sim_harness import model as sim
from sim_harness.harness import DEFAULT_CONFIG
from sim_harness.twins.camera import RenderedCamera
from sim_harness.twins.motion_blur import apply_blur, blur_kernel, image_motion_px_s

pytestmark = pytest.mark.render


def test_the_kernel_is_a_normalised_line_along_the_smear():
    k = blur_kernel(8.0, 0.0)
    assert k.sum() == pytest.approx(1.0) and k.shape[0] == k.shape[1]
    rows = k.sum(axis=1)
    assert rows[k.shape[0] // 2] == pytest.approx(1.0)  # all of it on the centre row: a horizontal smear
    cols = np.flatnonzero(k.sum(axis=0) > 1e-6)
    assert cols[-1] - cols[0] == pytest.approx(8, abs=1)
    assert blur_kernel(0.3, 0.2) is None  # under MIN_BLUR_PX: the frame stays as rendered


def test_a_vertical_edge_is_smeared_by_the_yaw_motion_only():
    img = np.zeros((40, 60, 3), np.uint8)
    img[:, 30:] = 200
    out = apply_blur(img.copy(), (10.0, 0.0))
    ramp = np.flatnonzero((out[20, :, 0] > 5) & (out[20, :, 0] < 195))
    assert 8 <= len(ramp) <= 11  # the step became a 10-px ramp
    assert np.array_equal(apply_blur(img.copy(), (0.0, 10.0)), img)  # vertical smear: a vertical edge stays sharp


def test_image_motion_is_the_focal_length_times_the_yaw_rate():
    u, v = image_motion_px_s(600.0, np.array([0.0, -1.0, 0.0]), np.zeros(3), 2.0)  # turning left at 1 rad/s
    assert (u, v) == pytest.approx((600.0, 0.0))
    u, v = image_motion_px_s(600.0, np.zeros(3), np.array([0.5, 0.0, 0.0]), 2.0)  # moving right at 0.5 m/s
    assert u == pytest.approx(-150.0)


def _camera(exposure_ms: float):
    cfg = load_config(DEFAULT_CONFIG)
    model = sim.build_model(load_marker_map(cfg.localization.marker_map_file))
    data = mujoco.MjData(model)
    idx = sim.SnakeIndex.of(model)
    sim.reset(model, data, idx, -0.25, 2.0, math.pi)
    cam = RenderedCamera(model, data, idx.camera, 640, 480, 10, SimClock().now, exposure_ms=exposure_ms,
                         sensor_noise=False)  # the LSB noise would hide the sharpness compared below
    cam.open()
    return cam, data, idx


def _sharpness(image: np.ndarray) -> tuple[float, float]:
    """Gradient energy across and along (a smear spreads a step over many pixels: the squares drop)."""
    g = image[:, :, 1].astype(float)
    return float(np.square(np.diff(g, axis=1)).mean()), float(np.square(np.diff(g, axis=0)).mean())


def test_a_turning_camera_is_blurred_across_and_a_still_one_not_at_all():
    sharp, data, idx = _camera(0.0)
    blurred, data_b, idx_b = _camera(10.0)
    try:
        sharp.capture()
        blurred.capture()
        a, b = sharp.read_latest(0.0).image, blurred.read_latest(0.0).image
        assert np.array_equal(a, b)  # standing still: no smear, the same frame bit for bit
        for d, i in ((data, idx), (data_b, idx_b)):
            d.qvel[i.pan_dof] = 2.0  # the pan turning at 2 rad/s
            mujoco.mj_forward(sharp.model if d is data else blurred.model, d)
        sharp._next_s = blurred._next_s = 0.0
        sharp.capture()
        blurred.capture()
        assert blurred.last_smear_px[0] == pytest.approx(2.0 * blurred._focal_px * 0.010, rel=0.05)
        (ha, va), (hb, vb) = _sharpness(sharp.read_latest(0.0).image), _sharpness(blurred.read_latest(0.0).image)
        assert hb < 0.5 * ha and vb > 0.7 * va  # horizontal detail smeared, vertical kept
    finally:
        sharp.close()
        blurred.close()

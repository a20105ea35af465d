"""The V4L2 camera's newest-frame logic, with a fake cv2.VideoCapture injected at the capture seam."""
import itertools
import threading
import time

import cv2
import numpy as np
import pytest

from firmware_py.devices import DeviceConfigError, DeviceNotFound, DeviceNotOpen
from firmware_py.devices.camera_v4l2 import V4l2Camera

W, H = 64, 48


class FakeCapture:
    """Delivers numbered frames (pixel [0,0,0] = frame number % 256) at a set rate, or fails on demand."""

    def __init__(self, period_s=0.002, opened=True, size=(W, H)):
        self.period_s = period_s
        self.opened = opened
        self.props = {cv2.CAP_PROP_FRAME_WIDTH: size[0], cv2.CAP_PROP_FRAME_HEIGHT: size[1]}
        self.fixed_size = size != (W, H)
        self.counter = itertools.count(1)
        self.unplugged = threading.Event()
        self.released = False
        self.bad_shape = False
        self.running = threading.Event()  # clear it to hold the "camera" between frames
        self.running.set()

    def isOpened(self):
        return self.opened

    def set(self, prop, value):
        if prop in (cv2.CAP_PROP_FRAME_WIDTH, cv2.CAP_PROP_FRAME_HEIGHT) and self.fixed_size:
            return False
        self.props[prop] = value
        return True

    def get(self, prop):
        return float(self.props.get(prop, 0))

    def read(self):
        time.sleep(self.period_s)
        self.running.wait()
        if self.unplugged.is_set():
            return False, None
        n = next(self.counter)
        shape = (H, W) if self.bad_shape else (H, W, 3)
        image = np.full(shape, n % 256, dtype=np.uint8)
        return True, image

    def release(self):
        self.released = True


class Factory:
    def __init__(self, *captures):
        self.captures = list(captures)
        self.opened = []

    def __call__(self, device):
        cap = self.captures.pop(0) if len(self.captures) > 1 else self.captures[0]
        self.opened.append(cap)
        return cap


class FakeClock:
    def __init__(self):
        self.t = 100.0
        self.lock = threading.Lock()

    def __call__(self):
        with self.lock:
            self.t += 0.5
            return self.t


def make(factory, **kw):
    kw.setdefault("clock", FakeClock())
    return V4l2Camera("/dev/video-fake", width=W, height=H, fps=30, capture_factory=factory,
                      reconnect_backoff_s=(0.01, 0.05), **kw)


def test_returns_newest_frame_once_and_never_a_stale_one():
    cam = make(Factory(FakeCapture(period_s=0.001)))
    cam.open()
    try:
        seen = []
        for _ in range(20):
            frame = cam.read_latest(timeout_s=1.0)
            assert frame is not None
            assert frame.image.shape == (H, W, 3) and frame.image.dtype == np.uint8
            seen.append(frame.frame_id)
            time.sleep(0.01)  # slower than the camera: frames pile up and must be skipped, not queued
        assert seen == sorted(set(seen))  # strictly increasing, no repeats
        assert cam.frames_skipped > 0
        assert seen[-1] - seen[0] > len(seen)  # jumped over the frames it was too slow for
    finally:
        cam.close()


def test_frame_is_the_latest_at_read_time():
    cap = FakeCapture(period_s=0.001)
    cam = make(Factory(cap))
    cam.open()
    try:
        time.sleep(0.05)
        cap.running.clear()
        time.sleep(0.02)  # the capture thread is now parked inside read()
        frame = cam.read_latest(timeout_s=1.0)
        assert frame.frame_id == cam.frames_received > 5
        assert frame.image[0, 0, 0] == frame.frame_id % 256
        assert cam.read_latest(timeout_s=0.02) is None  # the same frame is never returned twice
    finally:
        cap.running.set()
        cam.close()


def test_stamp_comes_from_injected_clock():
    clock = FakeClock()
    cam = make(Factory(FakeCapture()), clock=clock)
    cam.open()
    try:
        a = cam.read_latest(timeout_s=1.0)
        b = cam.read_latest(timeout_s=1.0)
        for frame in (a, b):  # the fake clock ticks by 0.5 s per call: stamps are its values, not wall time
            assert frame.stamp_s > 100.0 and (frame.stamp_s - 100.0) / 0.5 == pytest.approx(round((frame.stamp_s - 100.0) / 0.5))
        assert b.stamp_s > a.stamp_s
    finally:
        cam.close()


def test_timeout_returns_none():
    cap = FakeCapture(period_s=0.001)
    cam = make(Factory(cap))
    cam.open()
    try:
        assert cam.read_latest(timeout_s=1.0) is not None
        cap.unplugged.set()
        time.sleep(0.01)
        cam.read_latest(timeout_s=0.0)  # take what may have arrived just before the unplug
        t0 = time.monotonic()
        assert cam.read_latest(timeout_s=0.05) is None
        assert 0.04 <= time.monotonic() - t0 < 1.0
    finally:
        cam.close()


def test_reconnects_after_unplug():
    first, second = FakeCapture(period_s=0.001), FakeCapture(period_s=0.001)
    not_there = FakeCapture(opened=False)
    factory = Factory(first, not_there, second)
    cam = make(factory)
    cam.open()
    try:
        assert cam.read_latest(timeout_s=1.0) is not None
        first.unplugged.set()
        deadline = time.monotonic() + 3.0
        while cam.reconnects == 0 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert cam.reconnects == 1 and first.released and not_there.released
        frame = cam.read_latest(timeout_s=1.0)
        assert frame is not None and cam.connected
        assert isinstance(cam.last_error, DeviceNotFound)  # the failed attempt in between
    finally:
        cam.close()
    assert second.released


def test_ids_keep_increasing_across_reconnects():
    first, second = FakeCapture(period_s=0.001), FakeCapture(period_s=0.001)
    cam = make(Factory(first, second))
    cam.open()
    try:
        before = cam.read_latest(timeout_s=1.0).frame_id
        first.unplugged.set()
        time.sleep(0.1)
        after = cam.read_latest(timeout_s=2.0)
        assert after is not None and after.frame_id > before
    finally:
        cam.close()


def test_wrong_shape_frames_are_rejected():
    cap = FakeCapture(period_s=0.001)
    cap.bad_shape = True
    cam = make(Factory(cap))
    cam.open()
    try:
        assert cam.read_latest(timeout_s=0.05) is None
        assert cam.frames_rejected > 0
    finally:
        cam.close()


def test_open_errors():
    with pytest.raises(DeviceNotFound):
        make(Factory(FakeCapture(opened=False))).open()
    with pytest.raises(DeviceConfigError, match="camera gives 320x240"):
        make(Factory(FakeCapture(size=(320, 240)))).open()
    with pytest.raises(DeviceNotOpen):
        make(Factory(FakeCapture())).read_latest(0.01)


def test_requested_mode_is_set_before_size():
    cap = FakeCapture()
    order = []
    original = cap.set
    cap.set = lambda prop, value: (order.append(prop), original(prop, value))[1]
    cam = make(Factory(cap))
    cam.open()
    cam.close()
    assert order.index(cv2.CAP_PROP_FOURCC) < order.index(cv2.CAP_PROP_FRAME_WIDTH)
    assert cap.props[cv2.CAP_PROP_FOURCC] == cv2.VideoWriter_fourcc(*"YUYV")
    assert cap.props[cv2.CAP_PROP_FPS] == 30
    assert cap.released


class RecordingEvent(threading.Event):
    """The capture thread's stop event, noting every wait it is asked for (and waiting them)."""

    def __init__(self):
        super().__init__()
        self.waits = []

    def wait(self, timeout=None):
        self.waits.append(timeout)
        return super().wait(timeout)


def test_the_daemons_camera_reconnects_with_the_configs_recovery_backoff():
    from firmware_py.config import load_config, with_changes
    from firmware_py.daemon.factory import build_camera

    cfg = with_changes(load_config("firmware_py/configs/robot.yaml"), {
        "recovery.retry_backoff_min_s": 0.05, "recovery.retry_backoff_max_s": 0.15, "devices.camera.kind": "v4l2",
        "devices.camera.device": "/dev/video-fake", "devices.camera.width": W, "devices.camera.height": H})
    cam = build_camera(cfg, FakeClock())
    first, second = FakeCapture(period_s=0.001), FakeCapture(period_s=0.001)
    cam._factory = Factory(first, *[FakeCapture(opened=False) for _ in range(4)], second)  # the capture seam
    cam._stop = RecordingEvent()
    cam.open()
    try:
        assert cam.read_latest(timeout_s=1.0) is not None
        first.unplugged.set()
        deadline = time.monotonic() + 5.0
        while cam.reconnects == 0 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert cam.reconnects == 1
    finally:
        cam.close()
    read_waits = 1.0 / cfg.devices.camera.fps  # between failed reads, before giving the capture up
    backoff = [w for w in cam._stop.waits if w != pytest.approx(read_waits)]
    assert backoff == pytest.approx([0.05, 0.1, 0.15, 0.15])  # doubling from the min, capped at the max

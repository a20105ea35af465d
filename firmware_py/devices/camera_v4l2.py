"""Colour camera over V4L2 through OpenCV (the D435i's RGB node read as a plain UVC camera).

A capture thread reads frames as fast as the camera delivers them and keeps only the newest, so the loop
never works on a frame that waited in a queue. read_latest() returns each frame at most once and returns
None (not an exception) when no new frame arrives in time: a missed frame is a normal event the loop
handles (localisation ages), not a failure. Unplug → read() fails → the thread releases the capture and
reopens it with exponential backoff (the config's recovery.retry_backoff_min_s doubling up to
recovery.retry_backoff_max_s, as for the other devices: firmware_py/daemon/factory.py passes them);
read_latest() keeps returning None meanwhile and `connected` is False.

stamp_s is the injected clock read when read() returned: capture time plus the driver's latency, which is
steady for a given camera and rate. (OpenCV's CAP_PROP_POS_MSEC carries the kernel's buffer timestamp, but on
a clock the rest of the loop does not use.)
"""
from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any, Protocol

import cv2
import numpy as np

from .base import Camera, Clock, DeviceConfigError, DeviceError, DeviceNotFound, DeviceNotOpen, Frame


class VideoCaptureLike(Protocol):
    """The part of cv2.VideoCapture this driver uses: the seam where tests inject a fake source."""

    def isOpened(self) -> bool: ...
    def set(self, prop_id: int, value: float) -> bool: ...
    def get(self, prop_id: int) -> float: ...
    def read(self) -> tuple[bool, np.ndarray | None]: ...
    def release(self) -> None: ...


def _open_v4l2(device: str | int) -> VideoCaptureLike:
    return cv2.VideoCapture(device, cv2.CAP_V4L2)


class V4l2Camera(Camera):
    def __init__(self, device: str | int, *, width: int, height: int, fps: float,
                 reconnect_backoff_s: tuple[float, float], fourcc: str = "YUYV", clock: Clock = time.monotonic,
                 failures_before_reconnect: int = 3,
                 capture_factory: Callable[[str | int], VideoCaptureLike] = _open_v4l2):
        """`reconnect_backoff_s`: (first, longest) wait between reopening attempts, doubling in between."""
        if len(fourcc) != 4:
            raise ValueError(f"camera: fourcc must be 4 characters, got {fourcc!r}")
        self.device = device
        self.width = width
        self.height = height
        self.fps = fps
        self.fourcc = fourcc
        self.failures_before_reconnect = failures_before_reconnect
        self.backoff_min_s, self.backoff_max_s = reconnect_backoff_s
        self._clock = clock
        self._factory = capture_factory
        self._cond = threading.Condition()
        self._latest: Frame | None = None
        self._last_returned_id = 0
        self._next_id = 1
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        # Counters for telemetry; written by the capture thread only.
        self.frames_received = 0
        self.frames_skipped = 0  # overwritten by a newer frame before anyone read them
        self.frames_rejected = 0  # wrong shape/dtype
        self.reconnects = 0
        self.connected = False
        self.last_error: DeviceError | None = None

    @property
    def name(self) -> str:
        return f"camera {self.device}"

    # ------------------------------------------------------------------------------------------ lifecycle
    def open(self) -> None:
        if self._thread is not None:
            return
        cap = self._open_capture()  # synchronous, so a wrong device or mode fails here with a clear error
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, args=(cap,), name="camera-capture", daemon=True)
        self._thread.start()

    def close(self) -> None:
        thread, self._thread = self._thread, None
        if thread is not None:
            self._stop.set()
            thread.join(timeout=2.0)
        with self._cond:
            self._cond.notify_all()

    def read_latest(self, timeout_s: float) -> Frame | None:
        if self._thread is None:
            raise DeviceNotOpen(f"{self.name}: not open")
        with self._cond:
            fresh = self._cond.wait_for(
                lambda: (self._latest is not None and self._latest.frame_id > self._last_returned_id)
                or self._stop.is_set(),
                timeout=max(0.0, timeout_s))
            if not fresh or self._latest is None or self._latest.frame_id <= self._last_returned_id:
                return None
            self._last_returned_id = self._latest.frame_id
            return self._latest

    # ------------------------------------------------------------------------------------- capture thread
    def _open_capture(self) -> VideoCaptureLike:
        cap = self._factory(self.device)
        if not cap.isOpened():
            cap.release()
            raise DeviceNotFound(f"{self.name}: cannot open (V4L2)")
        # Format before size: V4L2 picks the frame sizes from the pixel format's list.
        cap.set(cv2.CAP_PROP_FOURCC, cv2.VideoWriter.fourcc(*self.fourcc))
        cap.set(cv2.CAP_PROP_FRAME_WIDTH, self.width)
        cap.set(cv2.CAP_PROP_FRAME_HEIGHT, self.height)
        cap.set(cv2.CAP_PROP_FPS, self.fps)
        cap.set(cv2.CAP_PROP_BUFFERSIZE, 1)  # fewer driver buffers = less latency; the thread drains them anyway
        got = (int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
        if got != (self.width, self.height):
            cap.release()
            raise DeviceConfigError(f"{self.name}: asked for {self.width}x{self.height} {self.fourcc}, "
                                    f"camera gives {got[0]}x{got[1]}")
        self.connected = True
        return cap

    def _run(self, cap: VideoCaptureLike | None) -> None:
        failures = 0
        backoff_s = self.backoff_min_s
        try:
            while not self._stop.is_set():
                if cap is None:
                    try:
                        cap = self._open_capture()
                        self.reconnects += 1
                        backoff_s = self.backoff_min_s
                        failures = 0
                    except DeviceError as exc:
                        self.last_error = exc
                        self._stop.wait(backoff_s)
                        backoff_s = min(2.0 * backoff_s, self.backoff_max_s)
                        continue
                ok, image = cap.read()
                if not ok or image is None:
                    failures += 1
                    if failures >= self.failures_before_reconnect:
                        self.last_error = DeviceError(f"{self.name}: {failures} failed reads, reconnecting")
                        self.connected = False
                        cap.release()
                        cap = None
                    else:
                        self._stop.wait(1.0 / max(self.fps, 1.0))  # don't spin on a failing device
                    continue
                failures = 0
                self._publish(image)
        finally:
            self.connected = False
            if cap is not None:
                cap.release()

    def _publish(self, image: Any) -> None:
        if (not isinstance(image, np.ndarray) or image.dtype != np.uint8
                or image.shape != (self.height, self.width, 3)):
            self.frames_rejected += 1
            return
        stamp_s = self._clock()
        with self._cond:
            if self._latest is not None and self._latest.frame_id > self._last_returned_id:
                self.frames_skipped += 1
            self._latest = Frame(image=image, stamp_s=stamp_s, frame_id=self._next_id)
            self._next_id += 1
            self.frames_received += 1
            self._cond.notify_all()

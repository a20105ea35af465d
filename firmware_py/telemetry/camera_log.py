"""Camera frames in the run log: every N-th frame, and the last seconds of frames around each lost fix.

Why this shape:
- The tick hands over references only (`offer`: the frame's array, the detections list and the fix's ids, in
  a small record). JPEG encoding, base64 and JSON run on this log's own thread (`telemetry-camera`). Every
  camera driver delivers a fresh array per frame (OpenCV's read(), the twin's renderer) and never writes
  into it again, so a reference stays valid for as long as it is held.
- A ring holds the last `ring_s` seconds of frames (as references: W×H×3 bytes each, 55 MB for 2 s of
  640×480 at 30 fps). When the daemon reports the fix ageing or lost (its fault kinds fix_stale, fix_lost),
  the ring's frames not yet written go to the log, and every frame for `ring_s / 2` after: the frames around
  each lost fix, whatever N is.
- Frames count against logging.max_total_mb: once this run's telemetry and the other runs would pass it, no
  more frames are written (one warning); the loop's own messages are never dropped for frames. The check
  reads the bytes flushed so far, so it can overshoot by one flush period's frames.
- The encoder's queue is bounded: frames it cannot keep up with are dropped and counted, never queued
  without end.
"""
from __future__ import annotations

import math
import queue
import threading
import time
from collections import Counter, deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
import structlog

from . import foxglove as fox

FIX_LOSS_KINDS = ("fix_stale", "fix_lost")  # the daemon's fault kinds that dump the ring
_QUEUE_SLACK = 8

_log = structlog.get_logger("telemetry")


@dataclass
class CameraLogSettings:
    every_n: int = 0  # every N-th frame the loop consumes; 0 = only the ring
    ring_s: float = 2.0  # seconds of frames kept for a lost fix; 0 = no ring
    fps: float = 30.0  # the camera's rate: sizes the ring
    jpeg_quality: int = 80
    limit_bytes: float | None = None  # this run's telemetry may grow to this (max_total_mb less the other runs)

    @property
    def ring_frames(self) -> int:
        return math.ceil(self.ring_s * self.fps)


@dataclass(eq=False)
class _Shot:
    stamp_s: float
    frame_id: int
    image: np.ndarray
    detections: Sequence  # objects with .id and .corners_px (4, 2): the localiser's Detection
    pan_id: int | None
    pose_ids: tuple[int, ...]
    written: bool = False


@dataclass
class CameraLogStats:
    written: int = 0
    jpeg_bytes: int = 0
    dropped_busy: int = 0  # the encoder was behind
    dropped_budget: int = 0  # logging.max_total_mb reached
    failed: int = 0  # the encoder refused the image
    ring_dumps: Counter = field(default_factory=Counter)  # by fault kind
    cpu_s: float = 0.0  # CPU time of the encoder thread (JPEG, base64, JSON)

    def as_dict(self) -> dict:
        return {"camera_frames_written": self.written, "camera_jpeg_mb": round(self.jpeg_bytes / 1e6, 3),
                "camera_frames_dropped_busy": self.dropped_busy,
                "camera_frames_dropped_budget": self.dropped_budget, "camera_frames_failed": self.failed,
                "camera_ring_dumps": dict(self.ring_dumps), "camera_cpu_s": round(self.cpu_s, 3)}


class CameraLog:
    def __init__(self, writer: Any, settings: CameraLogSettings) -> None:
        self.writer, self.settings = writer, settings
        self.stats = CameraLogStats()
        self._ring: deque[_Shot] = deque(maxlen=max(1, settings.ring_frames))
        self._after_frames = math.ceil(settings.ring_frames / 2)
        self._after_left = 0
        self._seen = 0
        # room for a whole ring and a second of frames: an encoder that far behind drops, never queues more
        size = settings.ring_frames + math.ceil(settings.fps) + _QUEUE_SLACK
        self._queue: queue.Queue[_Shot | None] = queue.Queue(maxsize=size)
        self._warned_budget = False
        self._thread = threading.Thread(target=self._run, name="telemetry-camera", daemon=True)
        self._thread.start()

    # ---- the tick's side: references into a deque and a queue, nothing else --------------------------
    def offer(self, stamp_s: float, frame_id: int, image: np.ndarray, detections: Sequence,
              pan_id: int | None, pose_ids: tuple[int, ...]) -> None:
        shot = _Shot(stamp_s, frame_id, image, detections, pan_id, pose_ids)
        if self.settings.ring_frames > 0:
            self._ring.append(shot)
        self._seen += 1
        due = self.settings.every_n > 0 and self._seen % self.settings.every_n == 0
        if self._after_left > 0:
            self._after_left -= 1
            due = True
        if due:
            self._submit(shot)

    def fix_lost(self, kind: str) -> None:
        """The daemon reported the fix ageing or lost: write the ring, then the next ring_s / 2 of frames."""
        if self.settings.ring_frames <= 0:
            return
        self.stats.ring_dumps[kind] += 1
        for shot in list(self._ring):
            if not shot.written:
                self._submit(shot)
        self._after_left = self._after_frames

    def _submit(self, shot: _Shot) -> None:
        shot.written = True
        try:
            self._queue.put_nowait(shot)
        except queue.Full:
            self.stats.dropped_busy += 1

    # ---- the encoder thread --------------------------------------------------------------------------
    def _run(self) -> None:
        while (shot := self._queue.get()) is not None:
            t0 = time.thread_time()  # this thread's CPU time: what recording frames costs the robot's computer
            try:
                self._write(shot)
            except Exception as exc:  # noqa: BLE001 - a bad frame must not end the recording of the others
                self.stats.failed += 1
                _log.warning("camera frame not recorded", frame_id=shot.frame_id, error=repr(exc))
            self.stats.cpu_s += time.thread_time() - t0

    def _write(self, shot: _Shot) -> None:
        ok, jpeg = cv2.imencode(".jpg", shot.image, [cv2.IMWRITE_JPEG_QUALITY, self.settings.jpeg_quality])
        if not ok:
            self.stats.failed += 1
            return
        if self._over_budget(len(jpeg)):
            return
        ns = self.writer.wall_ns(shot.stamp_s)
        self.writer.write("/camera", shot.stamp_s, fox.compressed_image(ns, jpeg.tobytes()))
        self.writer.write("/camera/annotations", shot.stamp_s, fox.tag_annotations(ns, tag_outlines(shot)))
        self.stats.written += 1
        self.stats.jpeg_bytes += len(jpeg)

    def _over_budget(self, jpeg_bytes: int) -> bool:
        limit = self.settings.limit_bytes
        if limit is None or self.writer.bytes_written + jpeg_bytes * 4 / 3 <= limit:  # base64: 4/3 of the JPEG
            return False
        self.stats.dropped_budget += 1
        if not self._warned_budget:
            self._warned_budget = True
            _log.warning("camera frames stopped: logging.max_total_mb reached (the loop's telemetry goes on)",
                         limit_mb=round(limit / 1e6, 1), telemetry_mb=round(self.writer.bytes_written / 1e6, 1))
        return True

    def close(self, timeout_s: float = 10.0) -> None:
        """Write what is queued, then stop the thread (before the telemetry writer closes)."""
        if not self._thread.is_alive():
            return
        try:
            self._queue.put(None, timeout=timeout_s)
        except queue.Full:
            _log.warning("camera log: encoder stuck; queued frames not written")
            return
        self._thread.join(timeout=timeout_s)


def tag_outlines(shot: _Shot) -> list[fox.TagOutline]:
    """Each detected tag with its part in the fix: the marker the pan follows, one the pose used, or unused."""
    out = []
    for det in shot.detections:
        tag_id = int(det.id)
        role = "pan" if tag_id == shot.pan_id else "pose" if tag_id in shot.pose_ids else "unused"
        corners = tuple((float(u), float(v)) for u, v in np.asarray(det.corners_px, dtype=float).reshape(4, 2))
        out.append(fox.TagOutline(tag_id, corners, role))
    return out

"""The camera side's check of what a camera delivers, before the localiser sees it.

A frame bit-identical to the previous one is a frozen camera, not a new view: it is dropped here, so the fix
ages and the loss-of-fix rules apply (a live sensor's noise never repeats a frame bit for bit). A gap of more
than 1.5 frame periods is counted as a late (dropped) frame. Reports go to a SupervisionSink.
"""
from __future__ import annotations

import zlib

from .base import Frame
from .supervision.sink import SupervisionSink

FROZEN_SUBSAMPLE = 8  # every 8th row and column of a frame go into its signature (14 kB at 640×480)
LATE_AFTER_PERIODS = 1.5


def frame_signature(frame: Frame) -> int:
    return zlib.crc32(frame.image[::FROZEN_SUBSAMPLE, ::FROZEN_SUBSAMPLE].tobytes())


class FrameScreen:
    def __init__(self, fps: float, detect_frozen: bool, sink: SupervisionSink):
        self.late_after_s = LATE_AFTER_PERIODS / fps
        self.detect_frozen, self.sink = detect_frozen, sink
        self.frozen_frames = 0  # frames dropped as repeats
        self._signature: int | None = None
        self._last_frame_s = 0.0
        self._late = False  # the current gap between frames has been counted
        self._frozen_since_s: float | None = None

    def screen(self, t_s: float, frame: Frame | None) -> Frame | None:
        """The frame if it is a new view, None if there is none or it repeats the previous one."""
        if frame is None:
            self._count_late(t_s)
            return None
        self._last_frame_s, self._late = t_s, False
        if not self.detect_frozen:
            return frame
        signature = frame_signature(frame)
        if signature == self._signature:
            self._frozen(t_s, frame)
            return None
        if self._frozen_since_s is not None:
            self.sink.event(t_s, "fault_cleared", f"camera delivers new images again after "
                                                  f"{t_s - self._frozen_since_s:.2f} s frozen", level="info",
                            kind="camera_frozen")
            self._frozen_since_s = None
        self._signature = signature
        return frame

    def _count_late(self, t_s: float) -> None:
        if t_s - self._last_frame_s > self.late_after_s and not self._late:
            self._late = True
            self.sink.count("camera_frame_late")

    def _frozen(self, t_s: float, frame: Frame) -> None:
        self.frozen_frames += 1
        if self._frozen_since_s is None:
            self._frozen_since_s = t_s
        self.sink.note(t_s, "camera_frozen", f"frame {frame.frame_id} identical to the previous one: ignored",
                       frame_id=frame.frame_id)

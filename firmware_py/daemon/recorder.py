"""Where the daemon's records go: the run directory's MCAP telemetry (and nowhere, in unit tests), the camera
frames (telemetry/camera_log.py) and the live view (telemetry/live.py, fed by the writer)."""
from __future__ import annotations

from typing import Any

from firmware_py.telemetry import foxglove as fox
from firmware_py.telemetry.camera_log import FIX_LOSS_KINDS, CameraLog


class Recorder:
    """One /tick message per control tick, one /event per state transition and one /fault per fault report
    (device fault, recovery, fault seen: docs/faults.md), so /event stays the state machine's history; camera
    frames on /camera and /camera/annotations when a camera log is given."""

    def __init__(self, writer: Any = None, camera_height_m: float = 0.0, camera_ahead_m: float = 0.0,
                 camera: CameraLog | None = None, live: Any = None) -> None:
        """`camera_height_m`, `camera_ahead_m`: where the camera sits on the head (config `robot`), for /tf;
        `camera`: the frame log; `live`: the live view the writer feeds (closed here, after the writer)."""
        self.writer = writer
        self.camera_height_m, self.camera_ahead_m = camera_height_m, camera_ahead_m
        self.camera, self.live = camera, live

    def frame(self, frame: Any, detections: Any, fix: Any) -> None:
        """A frame the loop consumed, its detections and the fix it gave (None): references only, the camera
        log encodes on its own thread."""
        if self.camera is not None:
            self.camera.offer(frame.stamp_s, frame.frame_id, frame.image, detections,
                              None if fix is None else fix.marker_id, () if fix is None else tuple(fix.marker_ids))

    def counted(self, kind: str) -> None:
        """A fault condition the daemon counted (FaultReport.count): a lost fix dumps the camera's ring."""
        if self.camera is not None and kind in FIX_LOSS_KINDS:
            self.camera.fix_lost(kind)

    def stats(self) -> dict:
        """The camera log's and the live view's figures, for the run summary ({} without either)."""
        out = self.camera.stats.as_dict() if self.camera is not None else {}
        if self.live is not None:
            s = self.live.stats
            out.update(live_url=self.live.url, live_messages_sent=s.sent, live_messages_dropped=s.dropped,
                       live_subscriptions=s.subscriptions, live_cpu_s=round(s.cpu_s, 3))
        return out

    @property
    def degraded(self) -> bool:
        """Telemetry stopped (a full disk, or a failure in the writer's thread): control goes on without it."""
        return self.writer is not None and bool(self.writer.degraded)

    def tick(self, msg: dict) -> None:
        if self.writer is not None:
            self.writer.write("/tick", msg["t_s"], msg)
            self._foxglove(msg)

    def _foxglove(self, msg: dict) -> None:
        """/tf and /head_pose in Foxglove's schemas, from the same tick (what the 3D panel shows)."""
        wall_ns = self.writer.wall_ns(msg["t_s"])
        head = fox.tick_head_pose(msg)
        self.writer.write("/tf", msg["t_s"], fox.frame_transforms(wall_ns, head, fox.tick_pan_rad(msg),
                                                                   self.camera_height_m, self.camera_ahead_m))
        if head is not None:
            self.writer.write("/head_pose", msg["t_s"], fox.pose_in_frame(wall_ns, *head))

    def event(self, msg: dict) -> None:
        if self.writer is not None:
            self.writer.write("/event", msg["t_s"], msg)

    def fault(self, msg: dict) -> None:
        if self.writer is not None:
            self.writer.write("/fault", msg["t_s"], msg)

    def finish_frames(self) -> None:
        """Write the camera frames still queued and stop the camera log (idempotent)."""
        if self.camera is not None:
            self.camera.close()

    def close(self) -> None:
        """The camera log first (its queued frames go to the writer), the writer, then the live view."""
        self.finish_frames()
        if self.writer is not None:
            self.writer.close()
        if self.live is not None:
            self.live.close()


class MemoryRecorder(Recorder):
    """Keeps everything in lists (tests and the harness's own metrics)."""

    def __init__(self):
        super().__init__(None)
        self.ticks: list[dict] = []
        self.events: list[dict] = []
        self.faults: list[dict] = []

    def tick(self, msg: dict) -> None:
        self.ticks.append(msg)

    def event(self, msg: dict) -> None:
        self.events.append(msg)

    def fault(self, msg: dict) -> None:
        self.faults.append(msg)

"""Where the daemon's records go: the run directory's MCAP telemetry (and nowhere, in unit tests)."""
from __future__ import annotations

from firmware_py.telemetry import foxglove as fox


class Recorder:
    """One /tick message per control tick, one /event per state transition and one /fault per fault report
    (device fault, recovery, fault seen: docs/faults.md), so /event stays the state machine's history."""

    def __init__(self, writer=None, camera_height_m: float = 0.0, camera_ahead_m: float = 0.0):
        """`camera_height_m`, `camera_ahead_m`: where the camera sits on the head (config `robot`), for /tf."""
        self.writer = writer
        self.camera_height_m, self.camera_ahead_m = camera_height_m, camera_ahead_m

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

    def close(self) -> None:
        if self.writer is not None:
            self.writer.close()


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

"""What the daemon needs of its collaborators, as Protocols: the robot, the harness and the tests each pass their
own (MonotonicClock or SimClock; the run directory's Recorder or a MemoryRecorder; structlog's logger; the
sd_notify Notifier or none), and a type checker holds each of them to the same seam."""
from __future__ import annotations

from typing import TYPE_CHECKING, Any, Protocol

if TYPE_CHECKING:
    from firmware_py.devices.base import Frame
    from firmware_py.localization.estimator import GateStats, HeadPose, PosePrior
    from firmware_py.localization.localizer import Located
    from firmware_py.localization.pan_aim import PanAim


class Clock(Protocol):
    """The injected monotonic clock: the loop reads time only here (firmware_py/daemon/clock.py)."""

    def now(self) -> float: ...

    def sleep_until(self, t_s: float) -> None: ...


class TelemetrySink(Protocol):
    """Where the daemon's records go (firmware_py/daemon/recorder.py): /tick, /event, /fault, camera frames."""

    def tick(self, msg: dict) -> None: ...

    def event(self, msg: dict) -> None: ...

    def fault(self, msg: dict) -> None: ...

    def frame(self, frame: Frame, detections: list, fix: HeadPose | None) -> None: ...

    @property
    def degraded(self) -> bool: ...


class EventLog(Protocol):
    """The structlog logger: one JSON line per call (journal, events.jsonl)."""

    def info(self, event: str, **fields: Any) -> Any: ...

    def warning(self, event: str, **fields: Any) -> Any: ...

    def error(self, event: str, **fields: Any) -> Any: ...


class Notifier(Protocol):
    """systemd's sd_notify (firmware_py/sdnotify.py); absent off systemd."""

    def ready(self, status: str | None = None) -> bool: ...

    def status(self, text: str) -> bool: ...

    def maybe_watchdog(self, now_s: float) -> bool: ...

    def stopping(self, status: str | None = None) -> bool: ...


class Localizer(Protocol):
    """Frames in, head poses out, with the pan's one owner beside it (`pan`: every pan command comes from it):
    the worker beside the tick (firmware_py/localization/worker.py) or the same work inline
    (firmware_py/localization/localizer.py, `localization.worker: inline`)."""

    pan: PanAim

    def start(self) -> None: ...  # before the first tick: the worker's thread, the detector warmed up

    def exchange(self, frame: Frame | None, pan_angle_at_capture_rad: float | None,
                 prior: PosePrior | None = None) -> Located | None: ...

    def last_detection_ids(self) -> list[int]: ...

    @property
    def gate(self) -> GateStats: ...

    def close(self) -> None: ...

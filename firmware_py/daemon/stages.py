"""The stages of a tick, named so that an exception the loop does not handle by kind (a bug) can say where it
came from. The daemon notes the stage it enters (one attribute write, nothing measurable on the tick); the
last line of defence (Daemon.tick) turns such an exception into an `internal` fault that carries the stage
and the traceback (docs/faults.md, "A bug in the loop")."""
from __future__ import annotations

import enum
import traceback


class Stage(str, enum.Enum):  # noqa: UP042 - a str Enum (not StrEnum) so str(stage) stays 'Stage.X' as State's
    STARTUP = "startup"  # opening the devices and the self-check, before the first tick
    FRAME_READ = "frame_read"  # the newest frame from the camera and the frozen-frame check
    PAN_READ = "pan_read"  # the pan angle, through its supervisor
    LOCALISATION = "localisation"  # markers → head pose
    STATE = "state"  # the state's own rules (start-up timing, loss of fix, the path task, the acquire sweep)
    PAN_AIM = "pan_aim"  # where the pan should point
    CONTROLLER = "controller"  # the observation and the controller's step
    GAIT = "gait"  # the gait's joint angles for this instant
    JOINT_SEND = "joint_send"  # the joint targets to the bus
    PAN_SEND = "pan_send"  # the pan goal to the servo
    TELEMETRY = "telemetry"  # the /tick record and the watchdog ping
    RUN = "run"  # outside a tick: the pacing of the loop, the CLI around it


def traceback_text(exc: BaseException) -> str:
    """The whole traceback as one string (one JSON field of the event log line, newlines escaped there)."""
    return "".join(traceback.format_exception(type(exc), exc, exc.__traceback__))

"""The /tick message (schema: firmware_py/telemetry/schemas.py TICK_SCHEMA), built from plain values so this
package needs nothing from the daemon, the devices or the localiser. None = not available on this tick."""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class HeadFix:
    """The newest marker fix, as /tick reports it."""
    marker_id: int
    stamp_s: float
    yaw_rad: float


@dataclass(frozen=True)
class HeadEstimateNow:
    """The head estimate at the tick: carried from the fix for age_s, with its 1σ."""
    x_m: float
    y_m: float
    yaw_rad: float
    age_s: float
    sigma_xy_m: float
    sigma_yaw_rad: float


@dataclass(frozen=True, slots=True)
class TickValues:
    """What one tick reports. `frame_id`: the frame handed to localisation on this tick; `located_frame_id`: the
    frame whose result the loop took on this tick (the worker's results arrive a tick or more after their frame;
    None: none taken), the one `detection_ids` and a new fix come from. `policy_step`: a policy step ran on this
    tick (the target check, then controller.act); `new_fix`: a new marker fix arrived on this tick."""
    t_s: float
    tick: int
    state: str
    frame_id: int | None
    located_frame_id: int | None
    detection_ids: list
    fix: HeadFix | None
    head: HeadEstimateNow | None
    pan_cmd_rad: float
    pan_meas_rad: float | None
    controller_kind: str
    d_p_m: float | None
    d_e_m: float | None
    phi_o_rad: float
    joint_cmd_rad: list
    compute_s: float
    period_s: float
    deadline_miss: bool
    policy_step: bool
    new_fix: bool


def tick_message(v: TickValues) -> dict:
    """The /tick message of one tick's values (flags as JSON booleans, times in ms where the schema says so)."""
    fix, t_s = v.fix, v.t_s
    return {
        "t_s": t_s,
        "tick": v.tick,
        "state": v.state,
        "policy_step": bool(v.policy_step),
        "new_fix": bool(v.new_fix),
        "frame_id": v.frame_id,
        "detections": {"frame_id": v.located_frame_id, "count": len(v.detection_ids), "ids": v.detection_ids,
                       "used_id": None if fix is None else fix.marker_id,
                       "fix_age_s": None if fix is None else t_s - fix.stamp_s},
        "head_pose": _head_pose(t_s, fix, v.head),
        "pan": {"cmd_rad": v.pan_cmd_rad, "meas_rad": v.pan_meas_rad},
        "controller": {"kind": v.controller_kind, "d_p_m": v.d_p_m, "d_e_m": v.d_e_m, "phi_o_rad": v.phi_o_rad},
        "joints": {"cmd_rad": v.joint_cmd_rad},
        "timing": {"compute_ms": v.compute_s * 1e3, "period_ms": v.period_s * 1e3, "deadline_miss": bool(v.deadline_miss)},
    }


def _head_pose(t_s: float, fix: HeadFix | None, head: HeadEstimateNow | None) -> dict:
    return {"valid": fix is not None and head is not None,
            "source": "none" if fix is None else ("marker" if fix.stamp_s == t_s else "predicted"),
            "x_m": None if head is None else head.x_m,
            "y_m": None if head is None else head.y_m,
            "yaw_rad": None if head is None else head.yaw_rad,
            "age_s": None if head is None else head.age_s,  # since the exposure of the last accepted fix
            "sigma_xy_m": None if head is None else head.sigma_xy_m,
            "sigma_yaw_rad": None if head is None else head.sigma_yaw_rad}

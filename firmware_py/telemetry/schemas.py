"""JSON Schemas of the telemetry topics, written into the MCAP file so Foxglove Studio can type the fields.

Every message matches its schema, nulls included: a field that may be null at run time (no estimate, no
frame, a NaN sanitised to null) is declared nullable, `"type": ["number", "null"]`, the JSON Schema way
(a schema declaring only "number" for a field that carries null was a schema the messages broke). Objects
have `properties`, arrays have `items`. tests/test_telemetry.py and tests/test_foxglove.py check the rules
and validate real messages against them. The Foxglove well-known schemas are in foxglove.py.
"""

from __future__ import annotations

from typing import Any

NUM = {"type": ["number", "null"]}
INT = {"type": ["integer", "null"]}
STR = {"type": "string"}
BOOL = {"type": "boolean"}


def _obj(description: str, **props: Any) -> dict:
    return {"type": "object", "description": description, "properties": props}


def _arr(items: dict, description: str) -> dict:
    return {"type": ["array", "null"], "items": items, "description": description}


TICK_SCHEMA = {
    "$schema": "http://json-schema.org/draft-07/schema#",
    "title": "snake.Tick",
    "description": "One control tick (50 Hz). Units in the names; null = not available this tick.",
    "type": "object",
    "required": ["t_s", "tick", "state"],
    "properties": {
        "t_s": {"type": "number", "description": "run time from the injected monotonic clock"},
        "tick": INT,
        "state": {"type": "string", "description": "daemon state machine state"},
        "policy_step": {"type": "boolean",
                        "description": "a policy step ran on this tick (the target check, then controller.act)"},
        "new_fix": {"type": "boolean", "description": "a new marker fix arrived on this tick"},
        "frame_id": {"type": ["integer", "null"], "description": "camera frame consumed this tick; null: none new"},
        "detections": _obj(
            "marker detections of the frame whose localisation result the loop took this tick",
            frame_id=INT,  # that frame (null: no result taken this tick; the worker's lag behind /tick frame_id)
            count=INT,
            ids=_arr(INT, "tag ids seen"),
            used_id=INT,  # the marker the head pose came from
            decision_margin=NUM,
            reproj_err_px=NUM,
            fix_age_s=NUM,  # time since the last frame that gave a pose
        ),
        "head_pose": _obj(
            "head pose estimate in the world frame",
            valid=BOOL,
            source={"type": "string", "description": "marker | predicted | none"},
            x_m=NUM,
            y_m=NUM,
            yaw_rad=NUM,
            age_s=NUM,  # the prediction's age: since the exposure of the last accepted fix
            sigma_xy_m=NUM,  # its 1σ, position (worst direction) and yaw
            sigma_yaw_rad=NUM,
        ),
        "pan": _obj("pan axis", cmd_rad=NUM, meas_rad=NUM),
        "controller": _obj(
            "controller output",
            kind={"type": "string", "description": "policy | los | gait"},
            d_p_m=NUM,
            d_e_m=NUM,
            phi_o_rad=NUM,
            obs=_arr(NUM, "policy observation (10 floats) when a policy step ran"),
        ),
        "joints": _obj(
            "joint commands; index 0 is joint 1 (nearest the head)",
            cmd_rad=_arr(NUM, "8 commanded angles"),
            meas_rad=_arr(NUM, "8 measured angles, if read back"),
        ),
        "timing": _obj(
            "tick timing",
            compute_ms=NUM,
            period_ms=NUM,
            late=BOOL,  # tick started after its scheduled time
            deadline_miss=BOOL,  # compute exceeded the tick budget
        ),
    },
}

EVENT_SCHEMA = {
    "$schema": "http://json-schema.org/draft-07/schema#",
    "title": "snake.Event",
    "description": "State transitions and other discrete events, with reasons.",
    "type": "object",
    "required": ["t_s", "event"],
    "properties": {
        "t_s": NUM,
        "tick": INT,
        "event": {"type": "string", "description": "e.g. state_transition, fault, safe_stop"},
        "from_state": STR,
        "to_state": STR,
        "reason": STR,
        "detail": _obj("free-form extra fields"),
    },
}

# Topics not listed get a schema with no declared fields: Foxglove still opens and shows them raw.
GENERIC_SCHEMA = {"type": "object", "properties": {}}

TOPIC_SCHEMAS = {"/tick": ("snake.Tick", TICK_SCHEMA), "/event": ("snake.Event", EVENT_SCHEMA)}

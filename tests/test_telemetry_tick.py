"""The /tick message builder (firmware_py.telemetry.tick_record) against its schema."""
import numpy as np
import pytest

from firmware_py.telemetry.schemas import TICK_SCHEMA
from firmware_py.telemetry.tick_record import HeadEstimateNow, HeadFix, TickValues, tick_message
from tests.test_foxglove import validate


def message(**overrides):
    values = {"t_s": 2.0, "tick": 100, "state": "follow", "frame_id": 17, "located_frame_id": 16, "detection_ids": [3],
              "fix": HeadFix(3, 1.95, 0.1),
              "head": HeadEstimateNow(0.5, -0.2, 0.12, 0.05, 0.013, 0.004), "pan_cmd_rad": 0.3, "pan_meas_rad": 0.29,
              "controller_kind": "policy", "d_p_m": 0.1, "d_e_m": 3.9, "phi_o_rad": -0.05,
              "joint_cmd_rad": [0.0] * 8, "compute_s": 0.0012, "period_s": 0.02, "deadline_miss": False,
              "policy_step": True, "new_fix": False}
    return tick_message(TickValues(**{**values, **overrides}))


def test_the_message_has_every_schema_field_it_fills_and_validates():
    msg = message()
    validate(msg, TICK_SCHEMA)
    assert msg["policy_step"] is True and msg["new_fix"] is False
    assert set(msg) <= set(TICK_SCHEMA["properties"])
    assert TICK_SCHEMA["properties"]["policy_step"]["type"] == "boolean"
    assert TICK_SCHEMA["properties"]["new_fix"]["type"] == "boolean"
    assert msg["timing"] == {"compute_ms": pytest.approx(1.2), "period_ms": pytest.approx(20.0),
                             "deadline_miss": False}
    assert msg["detections"]["fix_age_s"] == pytest.approx(0.05) and msg["head_pose"]["source"] == "predicted"
    # the prediction's age and σ: what a person replaying the run reads to see how far the estimate was carried
    assert msg["head_pose"]["age_s"] == pytest.approx(0.05) and msg["head_pose"]["sigma_xy_m"] == pytest.approx(0.013)
    assert msg["head_pose"]["yaw_rad"] == pytest.approx(0.12)  # the carried yaw, not the fix's 0.1


def test_a_fix_taken_now_is_a_marker_pose_and_no_fix_is_none():
    assert message(fix=HeadFix(3, 2.0, 0.1), new_fix=True)["head_pose"]["source"] == "marker"
    msg = message(fix=None, head=None, policy_step=False, frame_id=None)
    validate(msg, TICK_SCHEMA)
    assert msg["head_pose"] == {"valid": False, "source": "none", "x_m": None, "y_m": None, "yaw_rad": None,
                                "age_s": None, "sigma_xy_m": None, "sigma_yaw_rad": None}
    assert msg["detections"]["used_id"] is None and msg["policy_step"] is False


def test_numpy_flags_become_json_booleans():
    msg = message(policy_step=np.bool_(True), new_fix=np.bool_(False), deadline_miss=np.bool_(True))
    assert type(msg["policy_step"]) is bool and type(msg["new_fix"]) is bool
    assert type(msg["timing"]["deadline_miss"]) is bool

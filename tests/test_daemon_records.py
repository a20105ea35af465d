"""The daemon's /tick records say which ticks ran a policy step and which brought a new marker fix, so the
log analysis derives neither; and the pieces the daemon is made of report through its FaultReport."""
import numpy as np

from firmware_py.daemon.states import State
from tests.test_daemon import make, run_for


def test_policy_step_and_new_fix_mark_exactly_the_ticks_they_happened_on(tmp_path):
    d, clock, _cam, _pan, _joints, rec = make(tmp_path)
    run_for(d, clock, 3.0)
    assert d.sm.state == State.FOLLOW
    steps = [t["tick"] for t in rec.ticks if t["policy_step"]]
    fixes = [t["tick"] for t in rec.ticks if t["new_fix"]]
    assert len(steps) == d.stats.policy_steps > 3 and len(fixes) == d.stats.fixes > 10
    assert set(np.diff(steps)) == {d.ticks_per_policy}  # the policy period, from the first FOLLOW tick
    assert rec.ticks[steps[0] - 1]["state"] == "follow"
    assert all(t["frame_id"] is not None for t in rec.ticks if t["new_fix"])  # a fix comes only with a frame
    assert all(t["head_pose"]["source"] == "marker" for t in rec.ticks if t["new_fix"])


def test_no_policy_step_is_recorded_while_the_robot_searches(tmp_path):
    d, clock, cam, _pan, _joints, rec = make(tmp_path)
    cam.blind = True  # no marker in any frame
    run_for(d, clock, 0.8)
    assert d.sm.state == State.ACQUIRE
    assert not any(t["policy_step"] or t["new_fix"] for t in rec.ticks)
    assert d.stats.frames > 0 and d.stats.fixes == 0


def test_a_frozen_camera_reports_through_the_daemon_fault_report(tmp_path):
    d, clock, cam, _pan, _joints, rec = make(tmp_path)
    run_for(d, clock, 1.0)
    cam.frozen = True
    run_for(d, clock, 0.5)
    assert d.summary()["frozen_frames"] == d.links.frames.frozen_frames >= 4
    assert not any(t["new_fix"] for t in rec.ticks[-20:])
    seen = [f for f in rec.faults if f["event"] == "fault_seen"]
    assert seen[0]["kind"] == "camera_frozen" and seen[0]["state"] == "follow" and seen[0]["tick"] > 50

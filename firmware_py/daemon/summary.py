"""The daemon's records: the run summary (its keys are read by the harness, `make sim` and the docs: keep them
stable) and each tick's /tick message."""
from __future__ import annotations

from typing import Any

from firmware_py.telemetry.tick_record import HeadEstimateNow, HeadFix, TickValues, tick_message


def daemon_summary(d: Any) -> dict:
    """`d`: a Daemon."""
    ct, stats, links = d.stats.compute, d.stats, d.links
    return {
        "final_state": d.sm.state.value,
        "exit_code": d.exit_code,
        "ticks": d.tick_index,
        "frames": stats.frames,
        "fixes": stats.fixes,
        "fixes_held_back": d.loc.gate.held_back,  # far from the prediction: held until a second frame agreed
        "fixes_confirmed": d.loc.gate.confirmed,  # of those, confirmed by the next frame and accepted
        "policy_steps": stats.policy_steps,
        "deadline_misses": stats.deadline_misses,
        "tick_p50_ms": ct.percentile(50),
        "tick_p99_ms": ct.percentile(99),
        "tick_max_ms": ct.max_ms,
        "tick_cpu_p50_ms": stats.compute_cpu.percentile(50),  # the tick thread's CPU time: without the load
        "tick_cpu_p99_ms": stats.compute_cpu.percentile(99),
        "pose_age_p50_ms": stats.pose_age.percentile(50),  # a frame's exposure → the tick that took its result
        "pose_age_p99_ms": stats.pose_age.percentile(99),
        "pose_age_max_ms": stats.pose_age.max_ms,
        "localisation": localisation_summary(d),
        "progress_m": None if d.path_state is None else d.path_state.progress_m,
        "faults": dict(stats.faults),
        "faults_seen": dict(sorted(d.report.seen.items())),
        "retries": {"pan": links.pan.health.retries, "joints": links.joints.health.retries},
        "recoveries": {"pan": links.pan.health.recoveries, "joints": links.joints.health.recoveries},
        "frozen_frames": links.frames.frozen_frames,
        "telemetry_degraded": d.rec.degraded,  # the recorder stopped writing; the robot drove on
        "transitions": [
            {"t_s": tr.t_s, "old": tr.old.value, "new": tr.new.value, "reason": tr.reason}
            for tr in d.sm.history
        ],
    }


def localisation_summary(d) -> dict:
    """How the frames went through localisation: handed over, dropped as stale, located, each result's compute."""
    loc, stats = d.loc, d.stats
    return {"worker": type(loc).__name__, "placement": getattr(loc, "placement", ""),
            "frames_handed_over": getattr(loc, "handed_over", stats.frames),
            "frames_dropped_stale": getattr(loc, "dropped_stale", 0), "frames_located": stats.located,
            "compute_p50_ms": stats.localisation.percentile(50), "compute_p99_ms": stats.localisation.percentile(99),
            "compute_max_ms": stats.localisation.max_ms, "compute_scale": d.stretch.scale}


def tick_record(d, t_s: float, compute_s: float, deadline_miss: bool) -> dict:
    """`d`: a Daemon, at the end of its tick at t_s."""
    fix, ps, head = d.fix, d.path_state, d.head_pose(t_s)
    return tick_message(TickValues(
        t_s=t_s, tick=d.tick_index, state=d.sm.state.value, frame_id=d.frame_id,
        located_frame_id=None if d.located is None else d.located.frame.frame_id,
        detection_ids=d.loc.last_detection_ids(),
        fix=None if fix is None else HeadFix(fix.marker_id, fix.stamp_s, fix.yaw_rad),
        head=None if head is None else HeadEstimateNow(head.x_m, head.y_m, head.yaw_rad, head.age_s, head.sigma_xy_m,
                                                      head.sigma_yaw_rad),
        pan_cmd_rad=d.pan_cmd_rad, pan_meas_rad=d.pan_meas_rad,
        controller_kind=d.controller.name, d_p_m=None if ps is None else ps.d_p_m,
        d_e_m=None if ps is None else ps.d_e_m, phi_o_rad=d.follower.output.gait_offset_rad,
        joint_cmd_rad=d.joint_cmd.tolist(), compute_s=compute_s, period_s=d.tick_period_s,
        deadline_miss=deadline_miss, policy_step=d.policy_step_ran, new_fix=d.new_fix))

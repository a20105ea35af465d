"""The daemon's run summary (its keys are read by the harness, `make sim` and the docs: keep them stable)."""
from __future__ import annotations


def daemon_summary(d) -> dict:
    """`d`: a Daemon."""
    ct, stats, links = d.stats.compute, d.stats, d.links
    return {
        "final_state": d.sm.state.value,
        "exit_code": d.exit_code,
        "ticks": d.tick_index,
        "frames": stats.frames,
        "fixes": stats.fixes,
        "policy_steps": stats.policy_steps,
        "deadline_misses": stats.deadline_misses,
        "tick_p50_ms": ct.percentile(50),
        "tick_p99_ms": ct.percentile(99),
        "tick_max_ms": ct.max_ms,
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

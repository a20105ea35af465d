"""`make bench` stays runnable: a --quick run writes every figure the issue asks for, each finite, and judges
the targets. (The figures themselves are measured by `make bench` on an idle machine, not asserted here.)"""
import json
import math

import pytest

from policies import bench

pytestmark = pytest.mark.render

FIGURES = [
    # localisation: ours against pupil-apriltags on the full frame, with the agreement
    "loc_ours_p50_ms", "loc_full_frame_p50_ms", "loc_speedup_p50", "loc_corner_diff_max_px", "loc_pose_dxy_max_m",
    # policy inference and the rest of the tick
    "policy_infer_p50_ms", "policy_infer_default_session_p50_ms", "gait_p50_ms", "servo_frame_encode_p50_ms",
    "joint_send_p50_ms",
    # a whole tick's compute over a harness run, detection beside it, against the same run with it inline
    "tick_p50_ms", "tick_p99_ms", "tick_max_ms", "tick_count", "tick_pose_age_p50_ms", "tick_inline_p99_ms",
    "tick_p99_vs_inline",
    # the lock-step worker's cost model against the frames measured now; the loop at real time, 30 fps
    "cost_model_vs_measured_p50", "cost_model_rel_err_p50", "rt_tick_p99_ms", "rt_tick_inline_p99_ms",
    "rt_tick_deadline_misses", "rt_tick_pose_age_p50_ms", "rt_tick_p99_vs_inline",
    # the detector's own threads, 2 against 1, on the run's frames tracked and searched whole
    "loc_threads1_p50_ms", "loc_threads2_p50_ms", "loc_threads2_vs_1_p50", "loc_full_scan_threads2_vs_1_p50",
    # simulator and training
    "sim_env_steps_per_s", "sim_env_vs_raw_ratio", "train_steps_per_s", "train_1M_steps_min", "train_vs_raw_rollout",
    # the batched training env against raw mujoco.rollout of the same controls
    "batched_env_vs_raw_ratio", "batched_env_steps_per_s", "raw_rollout_steps_per_s",
    "randomised_env_steps_per_s", "randomised_vs_nominal_env_speed",
    # the HIL proxy's share of an AX-12A transaction
    "hil_proxy_added_p99_ms", "hil_proxy_forward_p99_ms",
]


def test_quick_bench_writes_every_figure(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert bench.main(["--quick", "--out", str(out)]) == 0
    figures = json.loads(out.read_text())
    for key in FIGURES:
        assert key in figures and math.isfinite(figures[key]), key
    assert isinstance(figures["targets_met"], bool)
    printed = capsys.readouterr().out
    assert "targets:" in printed and "loc_ours_p50_ms" in printed


def test_targets_are_judged_against_their_bounds():
    ok = {"loc_ours_p50_ms": 0.9, "loc_corner_diff_max_px": 0.1, "tick_p99_ms": 1.5, "tick_count": 3000,
          "sim_env_vs_raw_ratio": 0.9, "hil_proxy_added_p99_ms": 0.3, "batched_env_vs_raw_ratio": 0.9,
          "train_1M_steps_min": 4.5, "randomised_vs_nominal_env_speed": 0.9}
    assert all(row[4] for row in bench.check_targets(ok))
    verdicts = {row[0]: row[4] for row in bench.check_targets({**ok, "tick_p99_ms": 2.5, "tick_count": 100})}
    assert verdicts["tick_p99_ms"] is False and verdicts["tick_count"] is False
    assert verdicts["loc_ours_p50_ms"] is True
    # on a K× slower computer the loop's milliseconds are judged against K× the bound, nothing else is
    slow = {**ok, "tick_p99_ms": 9.0, "loc_ours_p50_ms": 4.5, "loc_corner_diff_max_px": 0.6}
    verdicts = {row[0]: row[4] for row in bench.check_targets(slow, compute_scale=5.0)}
    assert verdicts["tick_p99_ms"] and verdicts["loc_ours_p50_ms"] and not verdicts["loc_corner_diff_max_px"]
    assert not {row[0]: row[4] for row in bench.check_targets(slow)}["tick_p99_ms"]
    assert not any(row[4] for row in bench.check_targets({}))  # a missing figure is never a met target

"""The evaluation suite runs end to end (short suite, LOS controller) and writes its tables and plots."""
import csv
import json
import os

import numpy as np
import pytest

from firmware_py.paths import parse_path
from policies import evaluate, suite
from policies.common import load_harness_config
from policies.controller_specs import load_controller
from sim_harness.envs.snake_env import SnakeEnv
from sim_harness.metrics import track_path


def test_suite_is_fixed_and_covers_hard_starts_and_the_papers_experiments():
    cfg = load_harness_config()
    a, b = suite.make_suite(cfg, per_kind=2), suite.make_suite(cfg, per_kind=2)
    assert a == b and len(a) == 6 + 9 + 2
    assert [c.kind for c in a[:6]] == ["line", "line", "sine", "sine", "circle", "circle"]
    hard = [c for c in a if c.group == "hard"]
    assert [c.kind for c in hard] == ["line"] * 3 + ["sine"] * 3 + ["circle"] * 3
    for c in hard:  # far off (1.5-2 m) or facing backwards, as the hard starts
        proj = parse_path(c.path).project(c.start[:2])
        facing = abs((c.start[2] - proj.tangent_yaw_rad + 3.14159) % 6.28318 - 3.14159)
        # the offset is taken at the path's point near x = 0: a sine's bend or a circle's centre can bring
        # another part of the path nearer, so only lines keep the whole 1.5-2 m
        assert abs(proj.d_p_m) >= (1.5 if c.kind == "line" else 0.8) or facing > 2.5
        if c.name == "line_far_away":  # heading away from the path: d_p and the heading error share a sign
            err = (c.start[2] - proj.tangent_yaw_rad + 3.14159) % 6.28318 - 3.14159
            assert err * proj.d_p_m > 0
    assert (a[-2].path, a[-2].start) == ("line:y=0", (0.0, -0.9, 0.0))
    assert a[-1].path == "circle:r=2" and a[-1].start[:2] == (-0.25, 2.0)


def test_short_suite_with_los_end_to_end(tmp_path):
    out = str(tmp_path / "eval")
    result = evaluate.main(["--controller", "los", "--suite", "short", "--out", out])
    names = {"eval_runs.csv", "eval_summary.csv", "eval_summary.json", "eval_tables.md", "fig3_line.png",
             "fig4_sine.png", "fig5_circle.png", "exp_line.png", "exp_circle.png"}
    assert names <= set(os.listdir(out))
    with open(os.path.join(out, "eval_runs.csv")) as f:
        runs = list(csv.DictReader(f))
    assert [r["case"] for r in runs] == ["line_1", "sine_1", "circle_1", "line_far_backwards", "sine_far_backwards",
                                         "circle_far_backwards", "paper_line", "paper_circle"]
    by = {r["case"]: r for r in runs}
    for case in ("line_1", "paper_line", "paper_circle", "line_far_backwards"):  # LOS converges, in the band after
        assert by[case]["converged"] == "True"
        assert float(by[case]["cross_track_mean_m"]) < 0.05
    assert float(by["paper_line"]["convergence_time_s"]) > 2.0  # it starts 0.9 m off the line
    with open(os.path.join(out, "eval_summary.json")) as f:
        summary = json.load(f)["summary"]
    assert summary[0]["controller"] == "los" and summary[0]["runs"] == 8
    assert summary[0]["converged_frac_hard"] == 1.0 and summary[0]["success_frac"] == 1.0  # the tuned LOS
    assert 0.05 < summary[0]["head_swing_p95_rad"] < 0.15  # the gait's own ≤ 0.094 rad plus LOS's small offsets
    assert result["summary"][0]["cross_track_mean_line_m"] < 0.05
    with open(os.path.join(out, "eval_tables.md")) as f:
        assert "| LOS |" in f.read()


def test_report_checks_each_target_against_its_threshold():
    from policies.report import targets

    learning = {"hierarchical": {"final_return": 180.0, "final_return_std": 5.0, "timesteps": 1_000_000,
                                 "wall_1M_s": 280.0, "steps_per_s": 3600.0, "seeds": [1, 2, 3]},
                "end_to_end": {"final_return": 50.0, "timesteps": 1_000_000, "seeds": [1, 2, 3]}}
    kinds = lambda v: {f"cross_track_mean_{k}_m": v for k in ("line", "sine", "circle")}
    summary = [{"controller": "hierarchical", "cross_track_mean_m": 0.02, "converged_frac": 1.0,
                "converged_frac_hard": 1.0, "success_frac": 1.0, "head_swing_p95_rad": 0.08,
                "convergence_time_median_s": 8.0, "speed_mean_m_s": 0.20, **kinds(0.0175)},
               {"controller": "los", "cross_track_mean_m": 0.05, "converged_frac": 1.0, "success_frac": 1.0,
                "convergence_time_median_s": 9.0, "speed_mean_m_s": 0.21, **kinds(0.017)},
               {"controller": "hierarchical_no_head_penalty", "cross_track_mean_m": 0.03, "converged_frac": 0.9,
                "head_swing_p95_rad": 0.10, "convergence_time_median_s": 7.0}]
    met = {name: ok for name, _, ok in targets(learning, {"summary": summary})}
    assert met["1 M hierarchical training steps take at most 5 min (batched env)"] is True  # 4.7 min
    assert met["under the shipped reward, end-to-end's final return is below a third of the hierarchical one"] is True
    assert met["the hierarchical policy converges on 100 % of the suite, hard starts included"] is True
    assert met["cross-track mean after convergence ≤ 1.1 × tuned LOS's on every path kind"] is True  # 1.03 ×
    assert met["median convergence time ≤ tuned LOS's"] is True
    assert met["speed along the path ≥ 90 % of LOS's"] is True  # 95 %
    assert met["with p_h, head_swing_p95_rad is at least 30 % lower than without it"] is False  # 20 % lower only
    summary[0].update(kinds(0.02))  # 1.18 × LOS
    met = {name: ok for name, _, ok in targets(learning, {"summary": summary})}
    assert met["cross-track mean after convergence ≤ 1.1 × tuned LOS's on every path kind"] is False


def test_run_case_figures_are_run_summarys_on_the_environments_own_track():
    """run_case replays the path tracker over the head trajectory (metrics.run_summary): the same d_p and
    progress the environment tracked while it ran."""
    cfg = suite.eval_config(load_harness_config())
    controller, mode = load_controller("los", "los", cfg)
    case = suite.PAPER_EXPERIMENTS[0]
    row, traj = evaluate.run_case(controller, SnakeEnv(mode, config=cfg), case)
    track = track_path(parse_path(case.path), case.target_distance_m, traj.xy)
    np.testing.assert_allclose(track.d_p_m, traj.d_p_m, atol=1e-12)
    np.testing.assert_allclose(track.progress_m, traj.progress_along_m, atol=1e-12)
    assert row["progress_m"] == pytest.approx(traj.progress_m, abs=1e-12)
    assert row["reached_target"] is traj.success is True

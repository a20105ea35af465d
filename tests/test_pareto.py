"""The Pareto evaluation (policies/pareto.py): the tuned LOS is the grid's best cross-track among the settings that
converge everywhere, the issue's targets are checked at their thresholds, and the tool runs end to end."""
import json
import os

import pytest

from policies import pareto


def _summary(name, conv=1.0, reach=1.0, xt=(0.015, 0.016, 0.015), ttt=30.0, tconv=6.0, vis=1.0):
    s = {"controller": name, "converged_frac": conv, "success_frac": reach, "time_to_target_median_s": ttt,
         "convergence_time_median_s": tconv, "board_visible_frac": vis, "board_visible_frac_min": vis,
         "cross_track_mean_m": sum(xt) / 3}
    s.update({f"cross_track_mean_{k}_m": v for k, v in zip(("line", "sine", "circle"), xt, strict=True)})
    return s


def test_the_tuned_los_is_the_best_cross_track_that_converges_everywhere():
    summaries = {pareto.los_name(0.2, 0.25): _summary("a", xt=(0.015, 0.016, 0.015)),
                 pareto.los_name(0.2, 0.3): _summary("b", xt=(0.012, 0.018, 0.013)),
                 pareto.los_name(0.15, 0.25): _summary("c", conv=0.97, xt=(0.010, 0.010, 0.010))}
    assert pareto.tuned_los(summaries) == pareto.los_name(0.2, 0.3)


@pytest.mark.parametrize("scale, ttt, tconv, vis, met", [
    (1.04, 30.9, 6.0, 0.95, [True, True, True, True, True]),
    (1.06, 31.1, 6.1, 0.93, [True, False, False, False, False]),
])
def test_each_target_at_its_threshold(scale, ttt, tconv, vis, met):
    los = _summary("los", xt=(0.010, 0.020, 0.010), ttt=34.4, tconv=6.0, vis=1.0)
    seeds = [dict(_summary(f"m#s{i}", xt=(0.010 * scale, 0.020 * scale, 0.010 * scale), ttt=ttt, tconv=tconv,
                           vis=vis), seed=i) for i in (1, 2, 3)]
    rows = [{"suite": "full", "controller": s["controller"], "case": "c1", "board_visible_frac": vis} for s in seeds]
    rows.append({"suite": "full", "controller": "los", "case": "c1", "board_visible_frac": 0.99})
    checks = pareto.method_targets("m", "full", rows, seeds, los, "los")
    assert [c["met"] for c in checks] == met


def test_the_tool_runs_end_to_end(tmp_path):
    """One learned 'method' (a fresh residual: it is LOS) and the config's LOS on the tiny suite: the plane,
    its tables, the targets."""
    from policies.export import export_model
    from tests.test_residual import fresh_residual

    run = tmp_path / "runs" / "residual_los_s1"
    run.mkdir(parents=True)
    model, venv, cfg = fresh_residual()
    export_model(model, venv, "residual_los", str(run / "policy.onnx"), cfg)
    (run / "run.json").write_text(json.dumps({"method": "residual_los", "seed": 1}))
    (run / "episodes.csv").write_text("timesteps,episode,return,length,success,wall_s\n")
    out = tmp_path / "pareto"
    result = pareto.main(["--suites", "tiny", "--no-grid", "--workers", "1", "--out", str(out),
                          "--learned", f"residual_los={tmp_path}"])
    assert result["tuned_los"] == pareto.los_name(0.2, 0.25)
    assert {t["method"] for t in result["targets"]} == {"residual_los"} and len(result["targets"]) == 5
    assert result["targets"][2]["met"]  # a zero residual is LOS: the same cross-track
    for name in ("pareto.md", "pareto.png", "pareto.json", "pareto_runs.csv", "pareto_rows.json"):
        assert os.path.getsize(out / name) > 0
    md = (out / "pareto.md").read_text()
    assert "residual on LOS | 1 |" in md and "**los_d0.2_kp0.25 (tuned)**" in md
    again = pareto.main(["--suites", "tiny", "--no-grid", "--workers", "1", "--out", str(out), "--reuse",
                         "--learned", f"residual_los={tmp_path}"])
    assert again["meta"]["runs"] == result["meta"]["runs"] and again["targets"] == result["targets"]


def test_a_shipped_file_is_one_seed_of_its_cards_method(tmp_path):
    """`LABEL=FILE.onnx`: a shipped policy whose run directories are gone is one seed, read from its card; a
    card of another method is refused in one line naming the item."""
    onnx = tmp_path / "hierarchical.onnx"
    onnx.write_bytes(b"")
    (tmp_path / "hierarchical.json").write_text(json.dumps({"method": "hierarchical", "training": {"seed": 2}}))
    assert pareto.learned_controllers([f"hierarchical={onnx}"]) == {"hierarchical#s2": ("hierarchical", 2, str(onnx))}
    with pytest.raises(pareto.InputError, match=r"end_to_end=.*expected a model card of method end_to_end"):
        pareto.learned_controllers([f"end_to_end={onnx}"])

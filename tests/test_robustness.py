"""The robustness matrix (policies.robustness): settings from the config's ranges, a tiny matrix end to end
(tiny suite, the camera-latency knob, LOS and the nominal policy; the two-knob matrix with its combined
setting in make test-all), the targets' verdicts, and one-line errors for bad flags."""
import csv
import dataclasses
import itertools
import json
import os

import pytest

from policies import robustness
from policies.common import POLICIES_DIR, load_harness_config
from policies.suite import Case

NOMINAL_POLICY = os.path.join(POLICIES_DIR, "hierarchical.onnx")
SHORT_CASES = ["line_1", "sine_1", "circle_1", "paper_line", "paper_circle"]
# physics_hard and slow_noisy_camera would each set one knob here (already an edge): left out
# make test's matrix: one sensing knob (it must reach LOS too, which steers on the daemon's estimate), 30 runs;
# the two-knob matrix (mass too, and their combined setting; make_settings is tested above) is 60, in make test-all
TINY_SETTINGS = ["nominal", "camera_latency_s=0", "camera_latency_s=0.12"]


def _with_range(cfg, **ranges):
    rnd = dataclasses.replace(cfg.sim.randomization, **ranges)
    return cfg.replace(sim=dataclasses.replace(cfg.sim, randomization=rnd))


# ------------------------------------------------------------------------------------------ settings
def test_settings_cover_both_edges_of_every_configured_knob():
    cfg = load_harness_config()
    settings = robustness.make_settings(cfg)
    edges = [s for s in settings if s.group == "edge"]
    assert settings[0].name == "nominal" and settings[0].perturb == {}
    for knob in robustness.KNOBS:
        lo, hi = getattr(cfg.sim.randomization, knob)
        assert [s.perturb for s in edges if s.knob == knob] == [{knob: lo}, {knob: hi}]
    assert [s.name for s in settings if s.group == "combined"] == list(robustness.COMBINED)


def test_a_knob_with_a_single_value_range_gets_no_edge_settings():
    cfg = _with_range(load_harness_config(), mass=[1.0, 1.0])
    settings = robustness.make_settings(cfg)
    assert not any("mass" in s.perturb for s in settings)


def test_combined_settings_put_each_knob_at_its_hard_edge():
    cfg = load_harness_config()
    everything = next(s for s in robustness.make_settings(cfg) if s.name == "all_hard").perturb
    r = cfg.sim.randomization
    assert everything["lateral_friction"] == r.lateral_friction[0]  # less grip
    assert everything["mass"] == r.mass[1]  # heavier
    assert everything["servo_speed"] == r.servo_speed[0]  # slower servos
    assert everything["camera_fps"] == r.camera_fps[0] and everything["camera_latency_s"] == r.camera_latency_s[1]
    assert set(everything) == set(robustness.KNOBS)


# ----------------------------------------------------------------------------------------- the matrix
def _tiny_matrix(tmp_path_factory, knobs: str):
    out = str(tmp_path_factory.mktemp("robustness"))
    result = robustness.main(["--suite", "tiny", "--knobs", knobs, "--controller", "los",
                              "--controller", f"nominal={NOMINAL_POLICY}", "--workers", "2", "--out", out])
    return out, result


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    return _tiny_matrix(tmp_path_factory, "camera_latency_s")


@pytest.fixture(scope="module")
def two_knobs(tmp_path_factory):
    return _tiny_matrix(tmp_path_factory, "mass,camera_latency_s")


def _read_csv(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def test_tiny_matrix_has_one_row_per_controller_setting_and_case(tiny):
    out, _ = tiny
    assert {"robustness_runs.csv", "robustness_summary.csv", "robustness_summary.json", "robustness.md",
            "robustness.png"} <= set(os.listdir(out))
    runs = _read_csv(os.path.join(out, "robustness_runs.csv"))
    assert [(r["controller"], r["setting"], r["case"]) for r in runs] == list(
        itertools.product(["los", "nominal"], TINY_SETTINGS, SHORT_CASES))
    summary = _read_csv(os.path.join(out, "robustness_summary.csv"))
    assert [(s["controller"], s["setting"]) for s in summary] == list(
        itertools.product(["los", "nominal"], TINY_SETTINGS))
    for s in summary:
        if s["setting"] == "nominal" and s["cross_track_converged_m"]:
            assert float(s["cross_track_ratio_to_nominal"]) == pytest.approx(1.0)
    with open(os.path.join(out, "robustness.png"), "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"


def _figures(runs, controller, setting):
    return [(r["converged"], r["convergence_time_s"], r["cross_track_mean_m"], r["progress_m"])
            for r in runs if r["controller"] == controller and r["setting"] == setting]


@pytest.mark.parametrize("controller", ["los", "nominal"])
def test_a_perturbation_changes_every_controllers_figures(tiny, controller):
    """Sensing (latency) reaches every controller: LOS steers on the daemon's estimate too, not on the true
    pose."""
    runs = _read_csv(os.path.join(tiny[0], "robustness_runs.csv"))
    assert _figures(runs, controller, "camera_latency_s=0.12") != _figures(runs, controller, "nominal")


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["los", "nominal"])
def test_physics_and_the_combined_setting_change_every_controllers_figures(two_knobs, controller):
    runs = _read_csv(os.path.join(two_knobs[0], "robustness_runs.csv"))
    settings = ["nominal", "mass=0.8", "mass=1.3", "camera_latency_s=0", "camera_latency_s=0.12", "all_hard"]
    assert list(dict.fromkeys(r["setting"] for r in runs)) == settings
    for setting in ("mass=1.3", "all_hard"):
        assert _figures(runs, controller, setting) != _figures(runs, controller, "nominal")


def test_markdown_reports_each_target_for_the_policy(tiny):
    out, result = tiny
    with open(os.path.join(out, "robustness.md")) as f:
        md = f.read()
    assert "### nominal" in md and "### los" not in md  # targets for policies, LOS is the yardstick
    for what in ("converges on every run at every edge and combined setting", "cross-track ≤ 1.5 × nominal at every edge",
                 "cross-track ≤ 1.1 × los's at every edge and combined setting"):
        assert f"- {what}: **met**" in md or f"- {what}: **not met**" in md
    for setting in TINY_SETTINGS[1:]:
        assert f"| {setting}" in md
    with open(os.path.join(out, "robustness_summary.json")) as f:
        report = json.load(f)
    assert [c["setting"] for c in report["targets"]["nominal"]] == TINY_SETTINGS[1:]
    assert report["runs"] == len(result["rows"]) == 2 * len(TINY_SETTINGS) * len(SHORT_CASES)


# -------------------------------------------------------------------------------------------- targets
def _row(controller, setting, group, converged_frac, cross_m, ratio):
    return {"controller": controller, "setting": setting, "group": group, "converged_frac": converged_frac,
            "cross_track_converged_m": cross_m, "cross_track_ratio_to_nominal": ratio}


def test_each_target_is_checked_against_its_threshold():
    summary = [_row("p", "nominal", "nominal", 1.0, 0.04, 1.0), _row("los", "nominal", "nominal", 1.0, 0.05, 1.0),
               _row("p", "ok", "edge", 1.0, 0.05, 1.25), _row("los", "ok", "edge", 1.0, 0.06, 1.2),
               _row("p", "misses", "edge", 0.8, 0.05, 1.25), _row("los", "misses", "edge", 1.0, 0.06, 1.2),
               _row("p", "drifts", "edge", 1.0, 0.07, 1.75), _row("los", "drifts", "edge", 1.0, 0.08, 1.6),
               _row("p", "worse", "edge", 1.0, 0.05, 1.25), _row("los", "worse", "edge", 1.0, 0.045, 0.9),
               _row("p", "close", "combined", 1.0, 0.05, 1.25), _row("los", "close", "combined", 1.0, 0.047, 0.9)]
    checks = {c["setting"]: c for c in robustness.target_checks(summary, "p", "los")}
    assert set(checks) == {"ok", "misses", "drifts", "worse", "close"}
    assert checks["ok"] == {"setting": "ok", "group": "edge", "all_converged": True, "within_ratio": True,
                            "within_los": True}
    assert not checks["misses"]["all_converged"]
    assert not checks["drifts"]["within_ratio"] and checks["drifts"]["within_los"]
    assert not checks["worse"]["within_los"] and checks["worse"]["within_ratio"]  # 1.11 × LOS's
    assert checks["close"]["within_los"] and checks["close"]["group"] == "combined"  # 1.06 × LOS's


def test_harness_times_count_from_the_start_of_following():
    shifted = robustness.shift_to_follow_start({"convergence_time_s": 12.5, "duration_s": 31.0,
                                                "cross_track_mean_m": 0.02}, 2.0)
    assert shifted["convergence_time_s"] == 10.5 and shifted["duration_s"] == 29.0
    assert shifted["cross_track_mean_m"] == 0.02
    assert robustness.relative_difference(0.024, 0.020) == pytest.approx(0.2)
    assert robustness.relative_difference(None, 0.02) is None


@pytest.mark.slow
def test_harness_subset_puts_harness_and_environment_figures_side_by_side():
    cfg = load_harness_config()
    setting = robustness.Setting("mass=1.3", "edge", (("mass", 1.3),), "mass")
    case = Case("paper_line", "line", "line:y=0", (0.0, -0.9, 0.0))
    rows = robustness.run_setting(("los", "los", setting, [case], robustness.eval_config(cfg)))
    pairs = robustness.compare_harness("los", "los", [(setting, case)], rows)
    assert [p["figure"] for p in pairs] == list(robustness.TARGET_FIGURES)
    assert all(p["harness"] is not None and p["environment"] is not None for p in pairs)


# ------------------------------------------------------------------------------------------- bad flags
@pytest.mark.parametrize("argv, names", [
    (["--knobs", "wheel_grip"], "wheel_grip"),
    (["--controller", "x=/nonexistent/policy.onnx"], "/nonexistent/policy.onnx"),
    (["--workers", "0"], "--workers"),
    (["--suite", "medium"], "medium"),
])
def test_bad_flags_exit_2_with_one_line(capsys, argv, names):
    with pytest.raises(SystemExit) as e:
        robustness.main(argv + ["--out", "/nonexistent/never-written"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and names in err

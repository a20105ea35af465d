"""policies.sweep: a tiny real sweep on a local Ray cluster, and its argument handling."""
from __future__ import annotations

import csv
import os
import subprocess
import sys

import pytest

from policies.sweep import SweepError, settings_from, summarise, trial_dir

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.mark.slow  # ~35 CPU-s (Ray, two PPO runs): make test-all; the sweep's parts are tested below
def test_a_tiny_sweep_trains_every_trial_and_writes_results(tmp_path):
    """2 seeds × 1 method × two PPO updates each (episodes end from ~170 steps), Ray local: a row per trial,
    each a complete run directory."""
    out = tmp_path / "sweep"
    proc = subprocess.run([sys.executable, "-m", "policies.sweep", "--methods", "hierarchical", "--seeds", "1,2",
                           "--timesteps", "4096", "--out", str(out)], cwd=REPO, capture_output=True, text=True,
                          timeout=600, env={**os.environ, "RAY_ADDRESS": ""}, check=False)
    assert proc.returncode == 0, proc.stderr[-2000:]
    with open(out / "results.csv") as f:
        rows = list(csv.DictReader(f))
    assert [(r["method"], r["seed"]) for r in rows] == [("hierarchical", "1"), ("hierarchical", "2")]
    for r in rows:
        assert int(r["timesteps"]) >= 4096 and r["final_return"] != ""
        assert os.path.exists(os.path.join(r["run_dir"], "policy.onnx"))  # what evaluate and report take
        assert os.path.exists(os.path.join(r["run_dir"], "episodes.csv"))
    assert rows[0]["final_return"] != rows[1]["final_return"]  # two seeds, two runs
    assert (out / "summary.csv").exists()


def test_settings_are_the_product_of_the_grid_axes():
    grid = settings_from(["observation.layout=paper|heading_preview", "sim.start=around_path",
                          "reward.c_target=0|20"])
    assert len(grid) == 4
    assert ["observation.layout=heading_preview", "sim.start=around_path", "reward.c_target=20"] in grid
    assert settings_from([]) == [[]]
    with pytest.raises(SweepError):
        settings_from(["layout"])


def test_trial_directories_differ_per_setting(tmp_path):
    a = trial_dir(str(tmp_path), "hierarchical", 1, ["observation.layout=paper"])
    b = trial_dir(str(tmp_path), "hierarchical", 1, ["observation.layout=heading_preview"])
    assert a != b and os.path.dirname(a) == os.path.join(str(tmp_path), "runs")


def test_summary_gives_mean_and_spread_over_seeds():
    rows = [{"method": "hierarchical", "setting": "", "final_return": v, "steps_to_90pct": 1000 * v}
            for v in (10.0, 12.0, 14.0)]
    (s,) = summarise(rows)
    assert s["seeds"] == 3 and s["final_return_mean"] == 12.0 and s["final_return_std"] == 2.0


@pytest.mark.parametrize("args", [["--methods", "nope", "--seeds", "1"], ["--methods", "hierarchical", "--seeds", "a,b"],
                                  ["--methods", "hierarchical", "--seeds", "1", "--set", "oops"]])
def test_bad_arguments_give_one_line_and_exit_2(capsys, monkeypatch, args, tmp_path):
    """Through the entry point the command line calls (tests/test_policies_bad_input.py runs the command line)."""
    from policies import sweep

    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    capsys.readouterr()
    try:
        code = sweep._cli([*args, "--timesteps", "10", "--out", str(tmp_path)])
    except SystemExit as exc:
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and "Traceback" not in err

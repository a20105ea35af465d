"""`sim_harness run --compute-scale K` in lock-step: reproducible, the localisation's results later by the modelled
cost, recorded in the summary; and a run with the soak's settings analysed from its run directory."""
import math
import subprocess
import sys

import numpy as np
import pytest

from firmware_py.config import load_config, with_changes
from sim_harness.harness import DEFAULT_CONFIG, Harness, run_harness, with_overrides
from sim_harness.soak import TARGET_DISTANCE_M, whole_run_figures

RUN = {"controller": "los", "path": "circle:r=2", "start": [-0.25, 2.0, math.pi], "duration": 4.0}
SLOW = 10.0


def scaled_run(k: float, out_dir: str):
    """Lock-step at compute scale k; late ticks never stop it (on a busy machine a 10× tick is often late, and
    the overrun fault would end the run at a time the machine decides)."""
    cfg = with_overrides(load_config(DEFAULT_CONFIG), compute_scale=k, **RUN)
    cfg = with_changes(cfg, {"recovery.overrun_fault_after_s": 60.0}, "test")
    return Harness(cfg, DEFAULT_CONFIG, out_dir, record=False).run()


@pytest.fixture(scope="module")
def scaled(tmp_path_factory):
    return {k: scaled_run(k, str(tmp_path_factory.mktemp(f"k{k}"))) for k in (1.0, SLOW)}


def test_a_compute_scale_is_reproducible_in_lockstep(scaled, tmp_path):
    again = scaled_run(SLOW, str(tmp_path))
    assert np.array_equal(np.array(again.truth.xy), np.array(scaled[SLOW].truth.xy))
    assert again.summary["pose_age_p50_ms"] == scaled[SLOW].summary["pose_age_p50_ms"]


def test_a_slower_computer_localises_later(scaled):
    fast, slow = scaled[1.0].summary, scaled[SLOW].summary
    assert (fast["compute_scale"], slow["compute_scale"]) == (1.0, SLOW)
    assert fast["final_state"] == slow["final_state"] == "safe"  # the harness's duration, not a fault
    # K = 1: a frame's result is taken by the tick after its hand-over; at K = 10 the modelled work takes longer
    assert fast["pose_age_p50_ms"] == pytest.approx(20.0, abs=0.1)
    assert slow["pose_age_p50_ms"] > fast["pose_age_p50_ms"]
    loc = slow["daemon"]["localisation"]
    assert loc["frames_located"] + loc["frames_dropped_stale"] <= loc["frames_handed_over"]
    assert loc["compute_scale"] == SLOW


def test_the_flag_is_checked_against_the_config_range():
    r = subprocess.run([sys.executable, "-m", "sim_harness", "run", "--compute-scale", "0.5"], capture_output=True,
                       text=True, timeout=60, check=False)
    assert r.returncode == 2 and "--compute-scale" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_a_run_with_the_soaks_target_is_analysed_whole(tmp_path):
    """The soak drives on a 100 km target; its run directory is analysed as `make analyze` does, and the figures
    it reports come from the whole recording (the same as the harness's own summary of this short run)."""
    run = run_harness(out_dir=str(tmp_path), target_distance=TARGET_DISTANCE_M, **{**RUN, "duration": 6.0})
    figures = whole_run_figures(run.run_dir)
    assert figures["soak_progress_m"] == pytest.approx(run.summary["progress_m"], abs=0.02)
    assert figures["soak_cross_track_mean_m"] == pytest.approx(run.summary["cross_track_mean_m"], abs=0.002)
    r = subprocess.run([sys.executable, "-m", "sim_harness.analysis.analyze", run.run_dir, "--out",
                        str(tmp_path / "report")], capture_output=True, text=True, timeout=300, check=False)
    assert r.returncode == 0, r.stderr

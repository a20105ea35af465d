"""The compute-scale study's bookkeeping (policies/compute_study.py): misses counted from the tick histogram,
the K = 5 verdicts against K = 1 as issue 24 states them, the cases chosen by name, bad names refused."""
from __future__ import annotations

import pytest

from firmware_py.config import load_config
from firmware_py.daemon.timing import TickTimes
from policies import compute_study as cs
from policies.cli_checks import InputError
from policies.evaluate import suite_of


def _row(k: float, case: str, cross_m: float, misses_cpu: int = 0, converged: bool = True) -> dict:
    return {"case": case, "compute_scale": k, "converged": converged, "cross_track_mean_m": cross_m,
            "cross_track_p95_m": 2 * cross_m, "tick_p99_ms": 3.0 * k, "tick_max_ms": 5.0 * k, "deadline_misses": 0,
            "deadline_misses_cpu": misses_cpu, "ticks": 1000, "tick_cpu_p99_ms": 1.5 * k, "pose_age_p50_ms": 20.0,
            "pose_age_p99_ms": 40.0, "frames_dropped_stale": 0, "reached_target": converged}


def test_misses_are_the_ticks_over_the_period():
    t = TickTimes()
    for ms in (1.0, 19.99, 20.02, 35.0, 250.0):
        t.add(ms)
    assert cs.misses_over(t, 20.0) == 3


def test_k5_verdicts_against_k1():
    rows = [_row(1.0, "a", 0.010), _row(1.0, "b", 0.020), _row(5.0, "a", 0.012), _row(5.0, "b", 0.022)]
    v = cs.verdicts(cs.per_scale(rows))
    assert v["cross_track_allowed_m"] == pytest.approx(1.1 * 0.015 + 0.005)
    assert v["cross_track_within_10pct_5mm"] and v["converged_every_run"] and v["no_deadline_miss_cpu"]
    assert v["tick_cpu_p99_le_10ms"] and not v["tick_p99_le_10ms"]  # 7.5 ms of CPU, 15 ms of wall time
    worse = [*rows[:2], _row(5.0, "a", 0.030, misses_cpu=4), _row(5.0, "b", 0.022, converged=False)]
    v = cs.verdicts(cs.per_scale(worse))
    assert not (v["cross_track_within_10pct_5mm"] or v["converged_every_run"] or v["no_deadline_miss_cpu"])
    assert cs.verdicts(cs.per_scale(rows[:2])) == {}  # no K = 5 run: nothing judged


def test_cases_chosen_by_name_in_the_order_given():
    suite = suite_of("tiny", load_config(cs.CONFIG))
    assert [c.name for c in cs.chosen_cases(suite, "paper_circle,sine_1")] == ["paper_circle", "sine_1"]
    assert cs.chosen_cases(suite, "") == suite
    with pytest.raises(InputError, match="--cases: nope not in the suite"):
        cs.chosen_cases(suite, "sine_1,nope")


def test_a_bad_scale_is_one_line_and_exit_2(capsys):
    assert cs.main(["--scales", "1,0.5", "--out", "/tmp/never-written"]) == 2
    assert "--scales" in capsys.readouterr().err

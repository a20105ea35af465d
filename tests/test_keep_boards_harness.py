"""Keeping the boards through the harness (issue 23, item 5): the unchanged daemon, its real detector on the
rendered frames, against the harness's truth, on `line:y=0.1` (FOLLOW from 2.02 s; board (2, 3) followed).

One run, two cases:
- a two-second gap (every marker hidden 5-7 s; the stop rule moved to 2.5 s to see the whole 2 s): the
  prediction carries on along the robot's way, never back to the last fix, its σ grows, its error stays small,
  and the robot never stops to search;
- the followed board leaves the image (its tags hidden from 8.5 s on, the other boards still in view): the pan
  gives it up within board_drop_after_s and takes a board in the image; fixes keep coming, no stop.
(A hand-over to a board that never appears, and a board detected but giving no fix: test_pan_aim_boards.py;
a wrong two-tag fix: test_fix_gate.py.)
"""
import io
import math

import numpy as np
import pytest

from firmware_py.config import load_config, with_changes
from sim_harness.harness import DEFAULT_CONFIG, Harness, with_overrides

GAP = (5.0, 7.0)
HIDDEN_FROM_S, HIDDEN_IDS = 8.5, (2, 3)
DURATION_S = 11.0


class Ticks:
    """Per tick: the truth, the daemon's prediction (x, y, σ, age), its state and the followed board."""

    def __init__(self):
        self.rows: list[tuple] = []

    def __call__(self, h: Harness) -> None:
        d, t = h.daemon, h.truth.t_s[-2]
        p = d.head.pose_at(t)
        x, y = h.truth.xy[-2]
        est = (math.nan,) * 4 if p is None else (p.x_m, p.y_m, p.sigma_xy_m, p.age_s)
        self.rows.append((t, x, y, *est, d.sm.state.value, d.loc.pan.followed_id, d.new_fix))

    def array(self, col: int) -> np.ndarray:
        return np.array([r[col] for r in self.rows], dtype=float)


@pytest.fixture(scope="module")
def run():
    faults = ";".join([f"marker_occlusion:t={GAP[0]:g}-{GAP[1]:g}"]
                      + [f"marker_occlusion:t={HIDDEN_FROM_S:g}-100,id={i}" for i in HIDDEN_IDS])
    cfg = with_overrides(load_config(DEFAULT_CONFIG), path="line:y=0.1", duration=DURATION_S, faults=faults)
    cfg = with_changes(cfg, {"localization.fix_stop_after_s": 2.5}, "test")
    ticks = Ticks()
    result = Harness(cfg, DEFAULT_CONFIG, None, False, io.StringIO()).run(on_tick=ticks)
    return ticks, result, cfg


def test_a_two_second_gap_is_predicted_through_never_back_sigma_growing_no_stop(run):
    ticks = run[0]
    t, x, y = ticks.array(0), ticks.array(1), ticks.array(2)
    ex, ey, sigma, age = ticks.array(3), ticks.array(4), ticks.array(5), ticks.array(6)
    gap = (t >= GAP[0] + 0.3) & (t < GAP[1])  # the last frames before the gap come in up to 0.2 s late
    assert age[gap].max() > 1.7  # predicting, ~2 s after the last fix
    assert np.all(np.diff(age[gap]) > 0) and np.all(np.diff(sigma[gap]) >= 0.0)  # older, less sure
    assert sigma[gap][-1] > 2.0 * sigma[gap][0]
    # never back: the estimate moves on along the way the robot went (+x here), tick after tick
    assert np.all(np.diff(ex[gap]) > -1e-3), "the estimate stepped back"
    assert ex[gap][-1] - ex[gap][0] > 0.8 * (x[gap][-1] - x[gap][0])
    err = np.hypot(ex - x, ey - y)
    at_1s = gap & (np.abs(age - 1.0) <= 0.021)
    assert at_1s.any() and err[at_1s].max() < 0.05  # issue 23's target: ≤ 5 cm at 1 s after the last fix
    assert err[gap].max() < 0.15
    states = [r[7] for r in ticks.rows]
    assert "acquire" not in states[states.index("follow"):]  # no stop to search
    after = (t > GAP[1]) & (t < HIDDEN_FROM_S)
    assert age[after].min() < 0.1 and err[after & (age < 0.15)].max() < 0.05  # fixes again, good ones


def test_the_followed_board_leaving_the_image_is_given_up_for_one_in_it(run):
    ticks, result, cfg = run
    t, age = ticks.array(0), ticks.array(6)
    followed = [r[8] for r in ticks.rows]
    before = [f for tt, f in zip(t, followed) if HIDDEN_FROM_S - 1.0 < tt < HIDDEN_FROM_S]
    assert set(before) & set(HIDDEN_IDS)  # the hidden board was the one followed
    drop_s = cfg.localization.estimator.board_drop_after_s
    gone = next(tt for tt, f in zip(t, followed) if tt >= HIDDEN_FROM_S and f not in HIDDEN_IDS)
    # its last frame came in up to 0.2 s after the onset (the worker's result lags): then board_drop_after_s
    assert gone - HIDDEN_FROM_S <= drop_s + 0.3
    assert all(f not in HIDDEN_IDS for tt, f in zip(t, followed) if tt >= gone)  # not taken back
    late = t > gone + 0.5
    assert age[late].max() < cfg.localization.fix_slow_after_s  # the board in the image gives fixes
    assert result.summary["final_state"] == "safe" and "acquire" not in [r[7] for r in ticks.rows if r[0] > 2.5]

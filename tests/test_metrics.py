"""sim_harness.metrics on hand-made arrays: convergence, the figures after it, head swing, run_summary."""
import numpy as np
import pytest

from firmware_py.paths import parse_path
from sim_harness.metrics import (
    NOMINAL_SPEED_M_S,
    convergence_time_s,
    run_summary,
    track_path,
    tracking_figures,
)

T = np.round(np.arange(0, 20.01, 0.1), 10)  # 0.1 s policy steps, 20 s


def test_converges_at_the_start_of_the_first_five_second_stretch():
    d = np.where(T < 3.0, 0.5 - 0.1 * T, 0.02)  # 0.5 m → 0.2 m, then inside the band from 3 s on
    d[(T > 4.0) & (T < 4.5)] = 0.2  # a short excursion: the stretch from 3 s is broken at 4.1 s
    fig = tracking_figures(T, d, np.zeros_like(T))
    assert fig["converged"] is True
    assert fig["convergence_time_s"] == pytest.approx(4.5)
    assert fig["cross_track_mean_m"] == pytest.approx(0.02)  # only the run after convergence counts
    assert fig["cross_track_max_m"] == pytest.approx(0.02)


def test_a_stretch_shorter_than_five_seconds_does_not_count_and_signs_do_not_matter():
    d = np.where((T >= 10.0) & (T < 14.95), -0.05, 0.3)  # 4.9 s inside, on the right of the path
    fig = tracking_figures(T, d, np.zeros_like(T))
    assert fig["converged"] is False and fig["convergence_time_s"] is None
    assert fig["cross_track_mean_m"] == pytest.approx(np.mean(np.abs(d)))  # the whole run
    assert fig["cross_track_max_m"] == pytest.approx(0.3)
    assert convergence_time_s(T, np.where(T >= 10.0, -0.05, 0.3)) == pytest.approx(10.0)


def test_exactly_five_seconds_at_the_band_edge_converges():
    d = np.where(T >= 15.0, 0.10, 0.5)  # 15.0 … 20.0 s, |d_p| = 0.10 m is inside
    assert convergence_time_s(T, d) == pytest.approx(15.0)


def test_head_swing_p95_is_the_95th_percentile_of_step_changes():
    head = np.zeros(101)
    head[1::2] = 0.1  # swings of 0.1 rad every step …
    head[50] = 0.5  # … and two of 0.4 rad (2 of 100 changes: above the 95th percentile's reach)
    fig = tracking_figures(np.arange(101) * 0.1, np.zeros(101), head)
    assert fig["head_swing_p95_rad"] == pytest.approx(0.1)
    ramp = np.cumsum(np.linspace(0.0, 0.99, 100))  # changes 0.01 … 0.99 rad, then p95 by linear interpolation
    fig = tracking_figures(np.arange(100) * 0.1, np.zeros(100), ramp)
    assert fig["head_swing_p95_rad"] == pytest.approx(np.percentile(np.diff(ramp), 95))


def test_standing_still_on_the_path_is_not_converged():
    """Within the band for 5 s is not enough; the head must also move along the path at ≥ half the
    nominal gait speed (the loophole the end-to-end actor found)."""
    d = np.full_like(T, 0.02)
    still = tracking_figures(T, d, np.zeros_like(T), progress_m=np.zeros_like(T), reached_target=False)
    assert still["converged"] is False and still["speed_along_path_m_s"] == 0.0
    assert still["reached_target"] is False and still["time_to_target_s"] is None
    moving = tracking_figures(T, d, np.zeros_like(T), progress_m=NOMINAL_SPEED_M_S * T, reached_target=True)
    assert moving["converged"] is True and moving["convergence_time_s"] == pytest.approx(0.0)
    assert moving["speed_along_path_m_s"] == pytest.approx(NOMINAL_SPEED_M_S)
    assert moving["time_to_target_s"] == pytest.approx(20.0)
    # moving, but at 40 % of the nominal speed for the first 10 s: converges only once it speeds up
    slow = np.where(T < 10.0, 0.4 * NOMINAL_SPEED_M_S * T, 0.4 * NOMINAL_SPEED_M_S * 10 + NOMINAL_SPEED_M_S * (T - 10))
    late = tracking_figures(T, d, np.zeros_like(T), progress_m=slow)
    assert 5.0 < late["convergence_time_s"] <= 10.0


def test_run_summary_replays_the_path_tracker_from_the_first_point():
    """A head driving along y = 0.05 at the nominal speed beside the path y = 0: 5 cm off throughout,
    converged from the start, progress the distance driven."""
    t = np.arange(101) * 0.1
    xy = np.column_stack([NOMINAL_SPEED_M_S * t, np.full_like(t, 0.05)])
    path = parse_path("line:y=0")
    fig = run_summary(t, xy, np.zeros(11), path, 5.0, est_xy=[(x, y + 0.02) for x, y in xy], reached_target=False,
                      pan_rad=[0.1, -0.3], marker_seen=[True, False, True, True])
    assert fig["converged"] and fig["convergence_time_s"] == 0.0
    assert fig["cross_track_mean_m"] == pytest.approx(0.05)
    assert fig["progress_m"] == pytest.approx(NOMINAL_SPEED_M_S * 10.0)
    assert fig["speed_along_path_m_s"] == pytest.approx(NOMINAL_SPEED_M_S)
    assert fig["localization_error_mean_m"] == pytest.approx(0.02)
    assert fig["pan_abs_max_rad"] == pytest.approx(0.3) and fig["marker_visible_frac"] == 0.75
    assert fig["reached_target"] is False and fig["head_swing_p95_rad"] == 0.0
    assert run_summary(t, xy, np.zeros(11), track=track_path(path, 5.0, xy)) == \
        run_summary(t, xy, np.zeros(11), path, 5.0)


def test_run_summary_without_a_single_position():
    fig = run_summary([], [], [0.0, 0.2], parse_path("line:y=0"), 5.0)
    assert not fig["converged"] and fig["cross_track_mean_m"] is None and fig["progress_m"] is None
    assert fig["head_swing_p95_rad"] == pytest.approx(0.2)

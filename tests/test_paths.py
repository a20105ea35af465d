"""Path geometry: the numbers the reward, the policy and the metrics all depend on."""
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from firmware_py.path_tracker import PathTracker
from firmware_py.paths import Circle, Line, PathSpecError, Sine, parse_path

SPECS = ["line:y=0.8", "line:y=-1.2", "sine:a=0.6,w=2.5,phi=-0.4", "sine:a=1.0,w=3.1416,phi=1.5", "circle:r=2.2",
         "circle:r=1.5"]


def brute_nearest(path, xy):
    if isinstance(path, Circle):
        pts = path.sample(-math.pi * path.r_m, math.pi * path.r_m, 0.0005)
    else:  # arc length, not x: on a steep sine s runs to ~3.3 × x, so this covers x from about −5 to 14
        pts = path.sample(-20.0, 50.0, 0.0005)
    return float(np.min(np.linalg.norm(pts - np.asarray(xy), axis=1)))


coords = st.floats(-1.0, 6.0, allow_nan=False)
offsets = st.floats(-1.2, 1.2, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(spec=st.sampled_from(SPECS), x=coords, y=st.floats(-3.0, 3.0))
def test_abs_dp_equals_brute_force_nearest_distance(spec, x, y):
    path = parse_path(spec)
    proj = path.project(np.array([x, y]))
    assert abs(abs(proj.d_p_m) - brute_nearest(path, (x, y))) < 1e-3
    assert abs(np.linalg.norm(proj.closest_xy - [x, y]) - abs(proj.d_p_m)) < 1e-9


@settings(max_examples=60, deadline=None)
@given(spec=st.sampled_from(SPECS), s=st.floats(0.0, 6.0), h=st.floats(0.01, 0.3))
def test_dp_is_zero_on_the_path_and_changes_sign_across_it(spec, s, h):
    path = parse_path(spec)
    on = path.point_at(s)
    yaw = path.tangent_yaw_at(s)
    left = np.array([-math.sin(yaw), math.cos(yaw)])
    assert abs(path.project(on).d_p_m) < 1e-6
    assert path.project(on + h * left).d_p_m > 0  # left of the direction of travel is positive
    assert path.project(on - h * left).d_p_m < 0


def test_sign_convention_by_hand():
    assert Line(0.8).project([1.0, 1.0]).d_p_m == pytest.approx(0.2)
    assert Circle(2.0).project([0.0, 1.5]).d_p_m == pytest.approx(0.5)  # inside a CCW circle = left
    assert Circle(2.0).project([3.0, 0.0]).tangent_yaw_rad == pytest.approx(math.pi / 2)


def test_sine_arc_length_matches_polyline_length():
    path = Sine(0.6, 2.5, -0.4)
    xs = np.linspace(0, 4, 40001)
    ys = 0.6 * np.sin(2.5 * xs) - 0.4
    length = np.sum(np.hypot(np.diff(xs), np.diff(ys)))
    assert path.project([4.0, ys[-1]]).s_m == pytest.approx(length, abs=1e-3)


def test_tracker_target_and_along_path_distance_on_a_line():
    tracker = PathTracker(Line(1.0), target_distance_m=4.5)
    state = tracker.reset([0.0, 0.9])  # within the join band: joined at the start
    assert state.d_p_m == pytest.approx(-0.1)
    assert state.d_e_m == pytest.approx(4.5) and tracker.s_join_m == pytest.approx(0.0)
    np.testing.assert_allclose(tracker.target_xy, [4.5, 1.0])
    for x in np.linspace(0.0, 2.0, 21):
        state = tracker.update([x, 1.05])
    assert state.d_e_m == pytest.approx(2.5) and state.progress_m == pytest.approx(2.0)


def test_before_the_join_nothing_counts_and_d_e_is_the_whole_target_distance():
    """An off-path start counts from where it joins: the target is the target distance beyond the join."""
    tracker = PathTracker(Line(1.0), target_distance_m=4.5, join_band_m=0.2)
    state = tracker.reset([0.0, 0.0])
    assert tracker.s_join_m is None and state.d_e_m == pytest.approx(4.5) and state.progress_m == 0.0
    for x in np.linspace(0.0, 2.0, 41):  # a diagonal approach: 2 m along x while closing 1 m
        state = tracker.update([x, 0.5 * x])
        assert state.progress_m == 0.0 if 0.5 * x < 0.8 - 1e-9 else True
    assert tracker.s_join_m == pytest.approx(1.6, abs=0.06)
    np.testing.assert_allclose(tracker.target_xy, [tracker.s_join_m + 4.5, 1.0], atol=1e-9)
    assert state.progress_m == pytest.approx(2.0 - tracker.s_join_m, abs=1e-9)
    assert state.d_e_m == pytest.approx(4.5 - state.progress_m)


def test_a_chord_across_a_circle_does_not_count():
    """A quarter lap followed, then the chord to the next quarter: the cut adds (almost) nothing, and the end
    point moves on by the stretch of path that was cut (what was cut must still be followed)."""
    r = 2.0
    tracker = PathTracker(Circle(r), target_distance_m=2.0 * math.pi * r, join_band_m=0.2)
    tracker.reset([r, 0.0])
    for th in np.linspace(0.0, math.pi / 2, 50):
        state = tracker.update([r * math.cos(th), r * math.sin(th)])
    followed, s_end = state.progress_m, tracker.s_target_m
    assert followed == pytest.approx(math.pi / 2 * r, abs=1e-9) and s_end == pytest.approx(2 * math.pi * r)
    for u in np.linspace(0.0, 1.0, 80):  # straight from (0, r) to (−r, 0): 0.59 m inside at its middle
        state = tracker.update([-u * r, r - u * r])
    # only the chord's two ends inside the 0.2 m band count: ~0.22 m of s each (it leaves the circle at 45°)
    assert state.progress_m - followed < 0.5
    assert tracker.s_target_m - s_end > math.pi / 2 * r - 0.5
    assert not tracker.reached([r, 0.0], tracker.update([r, 0.0]), 0.1)  # and the old end point is no goal


def test_driving_straight_at_the_target_from_a_circle_centre_does_not_reach():
    """The issue's case: from the centre of circle:r=1.8, straight to the point 8 m along: never 'reached',
    not while crossing the circle and not standing at the point."""
    path = Circle(1.8)
    tracker = PathTracker(path, target_distance_m=8.0, join_band_m=0.2)
    tracker.reset([0.0, 0.0])
    goal = tracker.target_xy  # provisional: 8 m from the centre's (arbitrary) closest point
    for u in np.linspace(0.0, 1.0, 200):
        xy = u * goal
        state = tracker.update(xy)
        assert not tracker.reached(xy, state, 0.1)
    for _ in range(50):  # and stays there
        assert not tracker.reached(goal, tracker.update(goal), 0.1)
    assert state.progress_m == pytest.approx(0.0, abs=0.01) and state.d_e_m == pytest.approx(8.0, abs=0.01)


def test_normal_following_reaches_where_the_target_distance_is_followed():
    tracker = PathTracker(Circle(2.0), target_distance_m=5.0)
    tracker.reset([2.0, 0.0])
    reached_at = None
    for th in np.linspace(0.0, 3.0, 601):  # 6 m of circle, 1 cm a sample
        xy = [2.0 * math.cos(th), 2.0 * math.sin(th)]
        state = tracker.update(xy)
        if tracker.reached(xy, state, 0.1):
            reached_at = 2.0 * th
            break
    assert reached_at == pytest.approx(4.9, abs=0.011)  # target distance less the tolerance, ± a sample


def test_tracker_keeps_s_continuous_over_laps_of_a_circle():
    tracker = PathTracker(Circle(2.0), target_distance_m=30.0)
    tracker.reset([2.0, 0.0])
    for th in np.linspace(0, 4 * math.pi, 400):
        state = tracker.update([2.0 * math.cos(th), 2.0 * math.sin(th)])
    assert state.progress_m == pytest.approx(2.0 * 4 * math.pi, abs=1e-6)
    assert state.d_e_m == pytest.approx(30.0 - 8 * math.pi, abs=1e-6)


@pytest.mark.parametrize("bad", ["", "line", "line:y=", "sin:a=1", "circle:r=-2", "sine:a=1,w=2", "line:x=1"])
def test_bad_spec_is_one_line_naming_it_and_the_accepted_forms(bad):
    with pytest.raises(PathSpecError) as err:
        parse_path(bad)
    msg = str(err.value)
    assert "\n" not in msg and repr(bad) in msg and "line:y=" in msg and "circle:r=" in msg


def test_spec_round_trip():
    for spec in SPECS:
        assert parse_path(parse_path(spec).spec).spec == parse_path(spec).spec


def test_reached_needs_the_target_near_not_just_a_jump_of_s():
    tracker = PathTracker(Circle(2.0), target_distance_m=3.0)
    tracker.reset([2.0, 0.0])
    state = tracker.update([0.01, 0.0])  # near the centre: s can be anything
    fake = type(state)(**{**state.__dict__, "d_e_m": 0.0})
    assert not tracker.reached([0.01, 0.0], fake, 0.1)
    target = tracker.target_xy
    assert not tracker.reached(target, tracker.update(target), 0.1)  # jumped there: nothing followed

"""The pan's owner (PanAim): it aims at the board (our rule) or square to it (the paper's), decides which board
to follow from what each fix used, holds a hand-over for seconds on the injected clock, and starts the acquire
sweep where the pan was last sent."""
import math

import numpy as np
import pytest

from firmware_py.localization.geometry import PAN_LIMIT_RAD
from firmware_py.localization.marker_map import marker_map_from_dict
from firmware_py.localization.pan_aim import HANDOVER_HOLD_S, PanAim

MAP = marker_map_from_dict({"tag_family": "tag36h11", "tag_size_m": 0.24, "markers": [
    {"id": 0, "position_m": [2.0, 3.3, 0.25], "facing_yaw_rad": -math.pi / 2},  # a board of two tags
    {"id": 1, "position_m": [2.4, 3.3, 0.25], "facing_yaw_rad": -math.pi / 2},
    {"id": 2, "position_m": [-2.5, 0.0, 0.25], "facing_yaw_rad": 0.0},
]})
TICK_S = 0.02


def aim(kind, followed=0, marker_map=MAP):
    a = PanAim(marker_map, PAN_LIMIT_RAD, math.radians(15.0), kind)
    a.followed_id = followed
    return a


def test_marker_aim_looks_at_the_board_centre_between_its_tags():
    head_xy, head_yaw = np.array([0.0, 0.0]), 0.3
    bearing = math.atan2(3.3, 2.2)  # to (2.2, 3.3), midway between tags 0 and 1
    assert aim("marker").command(0.0, head_yaw, head_xy) == pytest.approx(bearing - head_yaw)


def test_square_aim_is_the_papers_rule():
    assert aim("square").command(0.0, 0.3, np.array([0.0, 0.0])) == pytest.approx(math.pi / 2 - 0.3)  # β − θ_head


def test_before_any_fix_the_pan_is_centred():
    a = PanAim(MAP, PAN_LIMIT_RAD, math.radians(15.0), "marker")
    assert a.followed_id is None and a.command(0.0, 0.3, np.zeros(2)) == 0.0


def test_hands_over_to_a_board_in_reach_before_the_current_one_is_lost():
    a = aim("marker", followed=2)  # behind the robot: beyond the pan's reach
    cmd = a.command(0.0, 0.0, np.array([0.0, -0.1]))
    assert a.followed_id in (0, 1)
    assert cmd == pytest.approx(math.atan2(3.4, 2.2))


def test_a_board_behind_with_no_other_waits_at_the_limit_on_its_side():
    only_behind = marker_map_from_dict({"tag_family": "tag36h11", "tag_size_m": 0.24, "markers": [
        {"id": 2, "position_m": [-2.5, 0.0, 0.25], "facing_yaw_rad": 0.0}]})
    a = aim("marker", followed=2, marker_map=only_behind)
    assert a.command(0.0, 0.0, np.array([0.0, 0.1])) == pytest.approx(-a.limit_rad)  # bearing −177°
    # drifting across the line behind the robot the bearing flips to +177°: the pan must not swing round
    assert a.command(TICK_S, 0.0, np.array([0.0, -0.1])) == pytest.approx(-a.limit_rad)
    assert abs(a.command(2 * TICK_S, -3.0, np.array([0.0, -0.1]))) <= a.limit_rad  # clamped once, here


def test_obliqueness_is_zero_face_on_and_grows_sideways():
    a, board0 = aim("marker"), MAP.get(0)
    assert a.obliqueness(board0, (2.2, 0.0)) == pytest.approx(0.0, abs=1e-9)
    assert a.obliqueness(board0, (2.2 + 3.3, 0.0)) == pytest.approx(math.pi / 4)


# --------------------------------------------------------------------------------- which board, per fix
def test_marker_aim_first_fix_picks_the_board_seen_most_face_on_then_keeps_it():
    a = PanAim(MAP, PAN_LIMIT_RAD, math.radians(15.0), "marker")
    a.on_fix([2, 0], (2.2, 2.0), 1.6)  # board 0/1 is face on from (2.2, 2.0); tag 2 is 23° off its normal
    assert a.followed_id == 0
    a.on_fix([2], (2.2, 2.0), 1.6)  # a later fix without it changes nothing: the hand-over decides
    assert a.followed_id == 0


def test_square_aim_keeps_a_reachable_marker_and_switches_off_one_out_of_reach():
    walls = marker_map_from_dict({"tag_family": "tag36h11", "tag_size_m": 0.24, "markers": [
        {"id": 0, "position_m": [0.0, 3.0, 0.25], "facing_yaw_rad": -math.pi / 2},  # β = π/2
        {"id": 1, "position_m": [1.0, 3.0, 0.25], "facing_yaw_rad": -math.pi / 2},
        {"id": 2, "position_m": [6.0, 0.0, 0.25], "facing_yaw_rad": math.pi}]})  # β = 0
    a = aim("square", followed=0, marker_map=walls)
    a.on_fix([1, 0], (0.9, 1.0), 1.6)  # 1 is the more prominent, but 0 is used and reachable: kept
    assert a.followed_id == 0
    # head yaw −0.8: facing 0 would need wrap(π/2 + 0.8) = 2.37 rad > 140° − 15°; marker 2 needs 0.8
    a.on_fix([0, 2], (5.0, 0.0), -0.8)
    assert a.followed_id == 2 and a.command(0.0, -0.8, None) == pytest.approx(0.8)
    a.on_fix([1, 0], (5.0, 0.0), -0.8)  # none in reach: the most prominent anyway
    assert a.followed_id == 1


# ------------------------------------------------------------------------------------ hold, in seconds
# board A face on from P1, 55° off its normal from P2 (kept only while a hand-over holds it: 45° + 15° of
# switch margin, against 45° + 10° of slack otherwise); board B face on from P2, 55° off from P1; X behind
HOLD_MAP = marker_map_from_dict({"tag_family": "tag36h11", "tag_size_m": 0.24, "markers": [
    {"id": 1, "position_m": [-0.9, 3.0, 0.25], "facing_yaw_rad": -math.pi / 2},  # A
    {"id": 2, "position_m": [2.0, 3.0, 0.25], "facing_yaw_rad": -math.pi / 2},  # B
    {"id": 9, "position_m": [2.0, -3.0, 0.25], "facing_yaw_rad": math.pi / 2}]})  # X
P1, P2, YAW = np.array([-0.9, 1.0]), np.array([2.0, 1.0]), math.pi / 2


@pytest.mark.parametrize("calls_between", [True, False])
def test_a_hand_over_is_held_for_its_seconds_on_the_clock_however_often_it_is_asked(calls_between):
    a = aim("marker", followed=9, marker_map=HOLD_MAP)
    a.command(10.0, YAW, P1)  # X is out of reach: handed over to A, the only board feasible from P1
    assert a.followed_id == 1
    if calls_between:  # every tick, as in FOLLOW; or none at all (say a daemon in ACQUIRE)
        for k in range(1, round(HANDOVER_HOLD_S / TICK_S)):
            a.on_frame(10.0 + k * TICK_S, [1])  # A in the image and giving fixes: only the hold is asked
            a.on_fix([1], P2, YAW, 10.0 + k * TICK_S)
            a.command(10.0 + k * TICK_S, YAW, P2)
            assert a.followed_id == 1  # held, though B is the better board from P2
    a.command(10.0 + HANDOVER_HOLD_S + TICK_S, YAW, P2)
    assert a.followed_id == 2


# ----------------------------------------------------------------------------------------- the sweep
def test_the_sweep_starts_where_the_pan_was_last_sent_and_the_way_it_drifted():
    a = aim("marker")
    # the board drifts to the robot's left as it drives past: the aim rises, with the gait's wiggle on top
    for k in range(100):
        t = k * TICK_S
        a.command(t, -0.3 * t + 0.2 * math.sin(math.pi * t), np.array([0.0, 0.0]))
    last = a.last_cmd_rad
    assert a.sweep(0.0, 1.0) == pytest.approx(last)  # where the pan is
    assert a.sweep(0.1, 1.0) == pytest.approx(last + 0.1)  # heading on the way it drifted
    a.command(3.0, 0.0, np.array([0.0, 0.0]))  # found again; a later sweep starts from the new command
    assert a.sweep(0.0, 1.0) == pytest.approx(a.last_cmd_rad)


def test_the_sweep_goes_the_other_way_after_a_drift_the_other_way():
    a = aim("marker")
    for k in range(100):
        t = k * TICK_S
        a.command(t, 0.3 * t, np.array([0.0, 0.0]))  # the aim falls
    last = a.last_cmd_rad
    assert a.sweep(0.1, 1.0) == pytest.approx(last - 0.1)


def test_the_first_sweep_after_start_up_starts_centred():
    a = PanAim(MAP, PAN_LIMIT_RAD, math.radians(15.0), "marker")
    a.centre()
    assert a.sweep(0.0, 1.0) == 0.0 and a.sweep(0.5, 1.0) == pytest.approx(0.5)

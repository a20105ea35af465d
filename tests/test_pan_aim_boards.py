"""The pan's owner keeps the boards (PanAim, aim "marker"): a board seen but giving no accepted fix is dropped
for one in the image; a hand-over to a board that never appears goes on to another; a stale fix looks around
where the boards should be, within the prediction's σ, before the stop-and-search."""
import math

import numpy as np
import pytest

from firmware_py.angles import wrap_angle
from firmware_py.localization.geometry import PAN_LIMIT_RAD
from firmware_py.localization.marker_map import marker_map_from_dict
from firmware_py.localization.pan_aim import LOOK_SIGMAS, PanAim

# on the wall y = 3, faces pointing −y: board A (tags 0, 1), board B (tag 2); on the wall x = 3: board C (tag 3)
MAP = marker_map_from_dict({"tag_family": "tag36h11", "tag_size_m": 0.24, "markers": [
    {"id": 0, "position_m": [-0.2, 3.0, 0.25], "facing_yaw_rad": -math.pi / 2},
    {"id": 1, "position_m": [0.2, 3.0, 0.25], "facing_yaw_rad": -math.pi / 2},
    {"id": 2, "position_m": [1.5, 3.0, 0.25], "facing_yaw_rad": -math.pi / 2},
    {"id": 3, "position_m": [3.0, 0.5, 0.25], "facing_yaw_rad": math.pi},
]})
HERE, YAW, TICK_S = np.array([0.3, 0.5]), math.pi / 2, 0.02
DROP_S, APPEAR_S = 0.4, 0.6


def following_a():
    a = PanAim(MAP, PAN_LIMIT_RAD, math.radians(15.0), "marker", board_drop_after_s=DROP_S,
               handover_appear_s=APPEAR_S, look_sweep_rad_s=2.0)
    a.on_frame(0.0, [0, 1, 2])
    a.on_fix([0, 1], HERE, YAW, 0.0)
    assert a.followed_id == 0
    return a


def drive(a, t0, t1, frame_ids, fix_ids, here=HERE):
    """Ticks from t0 to t1: a frame every 0.1 s with these tags, a fix from those (if any) each frame."""
    for k in range(round((t1 - t0) / TICK_S)):
        t = t0 + k * TICK_S
        if k % 5 == 0:
            a.on_frame(t, frame_ids)
            if fix_ids:
                a.on_fix(fix_ids, here, YAW, t)
        a.command(t, YAW, here, frame_ids, fix_ids)
        yield t


def test_a_board_seen_but_giving_no_fix_is_dropped_for_one_in_the_image():
    """Board A's tags are detected but refused (say the board was moved since the map was made) while board B
    gives fixes: A is kept for board_drop_after_s, then B, and A is not taken back while it gives none."""
    a = following_a()
    followed = {round(t, 2): a.followed_id for t in drive(a, 0.02, 1.5, [0, 1, 2], [2])}
    assert followed[0.38] == 0 and followed[0.42] == 2
    assert all(v == 2 for t, v in followed.items() if t >= 0.42)  # seen all along, never taken back


def test_a_hand_over_to_a_board_that_never_appears_goes_on_to_the_next():
    """The robot turns so that board A leaves the pan's reach: the hand-over picks B (seen last); B never shows
    in the image (something stands in front of it); after handover_appear_s the pan goes on to C, and B is
    not picked again while it does not appear."""
    a = following_a()
    turned = -0.9  # head yaw: A is now 2.1 rad to the left, past the reach less the margin
    a.command(0.0, turned, HERE, [], [])
    handed_to = a.followed_id
    assert handed_to != 0
    t, picks = 0.0, []
    for k in range(1, 100):  # 2 s: frames with nothing in them
        t = k * TICK_S
        if k % 5 == 0:
            a.on_frame(t, [])
        picks.append((round(t, 2), a.command(t, turned, HERE, [], []), a.followed_id))
    assert handed_to == 2
    gone = next(t for t, _, f in picks if f != handed_to)
    assert gone == pytest.approx(APPEAR_S + TICK_S, abs=TICK_S)
    assert all(f == 3 for t, _, f in picks if t >= gone)  # on to C; B refused, not retaken


def test_a_stale_fix_looks_around_the_followed_board_then_the_next_one():
    """The look sweep: centred on the followed board's predicted bearing, ± LOOK_SIGMAS σ of the prediction
    (at least 0.15 rad), then on the next candidate's, by turns."""
    a = following_a()
    sigma_xy, sigma_yaw = 0.05, 0.01
    bearing = {i: wrap_angle(a.aim_yaw(MAP.get(i), HERE) - YAW) for i in (0, 2, 3)}
    span = {i: max(0.15, LOOK_SIGMAS * (math.atan2(sigma_xy, np.hypot(*(a.board_centre(MAP.get(i)) - HERE)))
                                        + sigma_yaw)) for i in bearing}
    cmds = [(k * TICK_S, a.look(10.0 + k * TICK_S, YAW, HERE, sigma_xy, sigma_yaw)) for k in range(150)]
    first_leg = 4 * span[0] / 2.0
    on_a = [c for t, c in cmds if t < first_leg - 1e-9]
    assert max(abs(c - bearing[0]) for c in on_a) == pytest.approx(span[0], abs=0.03)
    nxt = next(i for i in (2, 3) if abs(cmds[round(first_leg / TICK_S) + 3][1] - bearing[i]) <= span[i] + 1e-6)
    second = [c for t, c in cmds if first_leg + 1e-9 < t < first_leg + 4 * span[nxt] / 2.0 - 1e-9]
    assert second and max(abs(c - bearing[nxt]) for c in second) <= span[nxt] + 1e-6
    # then back round to A; the sweep from the last command comes only after (ACQUIRE)
    back = [c for t, c in cmds if first_leg + 4 * span[nxt] / 2.0 + 1e-9 < t < 2 * first_leg + 4 * span[nxt] / 2.0]
    assert back and max(abs(c - bearing[0]) for c in back) <= span[0] + 1e-6
    assert a.sweep(0.0, 1.0) == pytest.approx(cmds[-1][1])


def test_a_larger_sigma_looks_wider():
    a, b = following_a(), following_a()
    bearing = wrap_angle(a.aim_yaw(MAP.get(0), HERE) - YAW)
    narrow = [a.look(k * TICK_S, YAW, HERE, 0.01, 0.002) for k in range(15)]  # A's first leg: 0.3 s
    wide = [b.look(k * TICK_S, YAW, HERE, 0.3, 0.05) for k in range(15)]
    assert max(abs(c - bearing) for c in narrow) <= 0.15 + 1e-6 < 0.45 < max(abs(c - bearing) for c in wide)


@pytest.mark.parametrize("look_ticks", [2, 4, 6, 10, 12])
def test_after_a_look_the_search_starts_at_the_last_command_and_turns_towards_the_looked_at_bearing(look_ticks):
    """The stop-and-search after a look sweep: from where the pan was last sent, towards the bearing the look
    was centred on (where the board should be), whichever side of it the look's swing left the pan, and
    whatever way the aim drifted before (here: the pan's command rising, as the robot turned left)."""
    a = following_a()
    for k in range(50):  # the head turning right: the aim at A drifts up (positive)
        a.command(k * TICK_S, YAW - 0.01 * k, HERE, [0, 1], [0, 1])
    yaw = YAW - 0.5
    centre = wrap_angle(a.aim_yaw(MAP.get(0), HERE) - yaw)
    last = [a.look(2.0 + k * TICK_S, yaw, HERE, 0.05, 0.01) for k in range(look_ticks)][-1]
    assert abs(last - centre) > 0.01  # the swing left the pan off the board's bearing
    first = [a.sweep(k * TICK_S, 1.0) for k in range(3)]
    assert first[0] == pytest.approx(last)
    assert np.sign(first[2] - first[0]) == np.sign(centre - last)

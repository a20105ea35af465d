"""Boards in view (firmware_py/localization/board_view.py): the one geometry of which boards the camera can keep,
the same rule as the daemon's PanAim, and what the training environments do with it."""
import math

import numpy as np
import pytest

from firmware_py.angles import wrap_angle
from firmware_py.config import load_config
from firmware_py.localization.board_view import BoardGeometry, board_view
from firmware_py.localization.marker_map import load_marker_map, marker_map_from_dict
from firmware_py.localization.pan_aim import PanAim
from sim_harness.envs.snake_env import DEFAULT_CONFIG, SnakeEnv

CFG = load_config(DEFAULT_CONFIG)
MAP = load_marker_map(CFG.localization.marker_map_file)
EST = CFG.localization.estimator
MARGIN = math.radians(EST.switch_margin_deg)
OBLIQUE = math.radians(EST.max_obliqueness_deg)


def _poses(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.stack([rng.uniform(-3.0, 8.0, n), rng.uniform(-4.0, 4.0, n), rng.uniform(-math.pi, math.pi, n)], 1)


def test_a_board_is_the_tags_within_0_6_m_facing_the_same_way():
    """Two tags 0.4 m apart facing the same way are one board, looked at between them; a tag 0.4 m away facing
    another way, or 0.8 m away, is its own."""
    tags = [(0, [0.0, 3.0], -math.pi / 2), (1, [0.4, 3.0], -math.pi / 2), (2, [0.8, 3.0], 0.0), (3, [1.6, 3.0], -math.pi / 2)]
    geo = BoardGeometry.of(marker_map_from_dict({"tag_family": "tag36h11", "tag_size_m": 0.24, "markers": [
        {"id": i, "position_m": [*xy, 0.25], "facing_yaw_rad": f} for i, xy, f in tags]}))
    np.testing.assert_allclose(geo.centre_xy_m, [[0.2, 3.0], [0.2, 3.0], [0.8, 3.0], [1.6, 3.0]], atol=1e-12)
    np.testing.assert_array_equal(geo.same_board(0), [True, True, False, False])


def _the_documented_rule(geo, k, x, y, yaw, slack):
    """The module docstring's rule, one board and one pose at a time in scalar maths (the test's oracle)."""
    cx, cy = geo.centre_xy_m[k]
    bearing = math.atan2(cy - y, cx - x)
    return (math.hypot(cx - x, cy - y) <= EST.max_range_m
            and abs(wrap_angle(bearing - yaw)) <= min(CFG.pan.limit_rad - MARGIN + slack, CFG.pan.limit_rad)
            and abs(wrap_angle(bearing - geo.beta_rad[k])) <= OBLIQUE + slack)


@pytest.mark.parametrize("slack_deg", [0.0, 10.0])
def test_keepable_is_the_documented_rule_and_pan_aims_everywhere(slack_deg):
    """2,000 head poses over and around the arena × every marker: board_view's verdict is the documented rule,
    and PanAim (whose hand-over asks it, with the switch margin) gets the same one."""
    aim = PanAim(MAP, CFG.pan.limit_rad, MARGIN, "marker", OBLIQUE, EST.max_range_m)
    geo = BoardGeometry.of(MAP)
    poses = _poses(2000)
    slack = math.radians(slack_deg)
    view = board_view(geo, poses[:, :2], poses[:, 2], CFG.pan.limit_rad, EST.max_range_m, OBLIQUE, MARGIN, slack)
    rule = np.array([[_the_documented_rule(geo, k, *p, slack) for k in range(len(geo.ids))] for p in poses])
    assert rule.any() and not rule.all()  # both verdicts occur
    np.testing.assert_array_equal(view.keepable, rule)
    np.testing.assert_array_equal(view.visible, rule.any(axis=1))
    np.testing.assert_array_equal(np.array([aim.keepable(p[:2], p[2], slack) for p in poses]), rule)


def test_margin_says_how_far_inside_the_rules_the_best_board_is():
    geo = BoardGeometry.of(MAP)
    # facing the north wall's board pair at x = 0 from 2 m: face on, dead ahead → margin = the 45° of obliqueness (the map rounds π/2 to 1e-6)
    ahead = board_view(geo, [[0.0, 1.5]], [math.pi / 2], CFG.pan.limit_rad, EST.max_range_m, OBLIQUE)
    assert ahead.margin_rad[0] == pytest.approx(OBLIQUE, abs=1e-6) and ahead.visible[0]
    # beyond the south wall, facing out: nothing keepable (behind the boards, out of the pan's reach)
    outside = board_view(geo, [[3.0, -5.0]], [-math.pi / 2], CFG.pan.limit_rad, EST.max_range_m, OBLIQUE)
    assert outside.margin_rad[0] < 0 and not outside.visible[0]


def test_training_starts_have_a_board_in_view_and_losing_them_ends_the_episode():
    env = SnakeEnv()
    for seed in range(40):
        env.reset(seed=seed)
        assert env.batch.start_in_view(env.task.start)
    # a start beyond the south wall facing out (the evaluation may ask for it): after fix_stop_after_s the
    # episode ends as a failure, as the daemon would stop
    env.reset(seed=0, options={"path": "circle:r=3", "start": (3.0, -5.0, 0.0), "target_distance_m": 5.0})
    steps = 0
    while True:
        _, _, term, trunc, info = env.step(np.array([0.0], dtype=np.float32))
        steps += 1
        if term or trunc:
            break
    assert term and info["boards_lost"] and not info["is_success"] and not info["board_visible"]
    assert steps == round(CFG.localization.fix_stop_after_s / CFG.rates.policy_period_s) + 1

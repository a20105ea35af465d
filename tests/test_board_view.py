"""Boards in view (firmware_py/localization/board_view.py): the one geometry of which boards the camera can keep,
the same rule as the daemon's PanAim, and what the training environments do with it."""
import math

import numpy as np
import pytest

from firmware_py.config import load_config
from firmware_py.localization.board_view import BoardGeometry, board_view
from firmware_py.localization.marker_map import load_marker_map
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


def test_board_centres_are_pan_aims():
    aim = PanAim(MAP, CFG.pan.limit_rad, MARGIN, "marker", OBLIQUE, EST.max_range_m)
    geo = BoardGeometry.of(MAP)
    for k, marker_id in enumerate(geo.ids):
        np.testing.assert_allclose(geo.centre_xy_m[k], aim.board_centre(MAP.get(int(marker_id))), atol=1e-12)


@pytest.mark.parametrize("slack_deg", [0.0, 10.0])
def test_keepable_agrees_with_pan_aims_rule_everywhere(slack_deg):
    """2,000 head poses over and around the arena × every marker: the same verdict as PanAim._feasible."""
    aim = PanAim(MAP, CFG.pan.limit_rad, MARGIN, "marker", OBLIQUE, EST.max_range_m)
    geo = BoardGeometry.of(MAP)
    poses = _poses(2000)
    slack = math.radians(slack_deg)
    view = board_view(geo, poses[:, :2], poses[:, 2], CFG.pan.limit_rad, EST.max_range_m, OBLIQUE, MARGIN, slack)
    theirs = np.array([[aim._feasible(MAP.get(int(i)), p[:2], p[2], slack) for i in geo.ids] for p in poses])
    assert theirs.any() and not theirs.all()  # both verdicts occur
    np.testing.assert_array_equal(view.keepable, theirs)
    np.testing.assert_array_equal(view.visible, theirs.any(axis=1))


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

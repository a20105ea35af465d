"""The goal rule (firmware_py.path_tracker.TrackerBatch) in the environment, with real controllers on real MuJoCo: a
controller that drives straight at the target does not reach it; following does, where it did before."""
import math

import numpy as np
import pytest

from firmware_py.angles import wrap_angle
from firmware_py.config import load_config
from firmware_py.controllers import LineOfSight
from firmware_py.controllers.base import ControlInput, Controller, ControlOutput
from firmware_py.gait import mean_link_yaw
from firmware_py.path_tracker import PathTracker
from firmware_py.paths import parse_path
from sim_harness.envs.snake_env import DEFAULT_CONFIG, SnakeEnv
from sim_harness.rollout import rollout

CFG = load_config(DEFAULT_CONFIG)


class StraightAt(Controller):
    """Steers the body's heading at a fixed point of the floor (pure pursuit of a point, not of the path)."""

    name = "straight_at"

    def __init__(self, goal_xy, xy_of):
        self.goal_xy, self.xy_of = np.asarray(goal_xy, dtype=float), xy_of

    def act(self, inp: ControlInput) -> ControlOutput:
        x, y = self.xy_of()
        bearing = math.atan2(self.goal_xy[1] - y, self.goal_xy[0] - x)
        error = wrap_angle(mean_link_yaw(inp.head_yaw_rad, inp.joint_cmd_rad) - bearing)
        return ControlOutput(gait_offset_rad=float(np.clip(-0.4 * error, -0.4, 0.4)))


def _env(episode_s: float = 60.0) -> SnakeEnv:
    import dataclasses

    return SnakeEnv(config=CFG.replace(sim=dataclasses.replace(CFG.sim, episode_max_s=episode_s)))


def test_driving_straight_at_the_target_from_a_circle_centre_never_reaches():
    """The issue's case: centre of circle:r=1.8, an 8 m target. The old rule ended the run 'goal_reached'
    after 14.6 s with −0.09 m of progress; now the robot gets there and nothing counts."""
    path, target_m = parse_path("circle:r=1.8"), 8.0
    tracker = PathTracker(path, target_m)
    tracker.reset([0.0, 0.0])
    goal = tracker.target_xy
    env = _env(40.0)
    ctl = StraightAt(goal, lambda: env.batch.pose[0, :2])
    start_yaw = math.atan2(goal[1], goal[0])
    traj = rollout(env, ctl, options={"path": path.spec, "start": (0.0, 0.0, start_yaw), "target_distance_m": target_m})
    xy = np.asarray(traj.xy)
    assert np.min(np.hypot(*(xy - goal).T)) < 0.3  # it did drive to the point
    assert not traj.success
    assert traj.progress_m < 1.0  # what it followed of the circle near the point, not 8 m


def test_normal_following_reaches_where_the_old_rule_did():
    """Started on the path, LOS reaches the target at the step the old rule (s − s_start ≥ D − tolerance)
    would have, ± one step."""
    env = _env()
    case = {"path": "sine:a=0.6,w=2.5,phi=-0.4", "start": (0.0, -0.4, 0.98), "target_distance_m": 5.0}
    traj = rollout(env, LineOfSight(CFG.controller.los), options=case)
    assert traj.success
    path = parse_path(case["path"])
    s = np.array([path.project(p).s_m for p in traj.xy])
    old = int(np.argmax(s - s[0] >= case["target_distance_m"] - CFG.task.goal_tolerance_m))
    assert abs((len(traj.xy) - 1) - old) <= 1


def test_an_off_path_start_counts_from_where_it_joins():
    """1.5 m beside a line heading along it: the target is 5 m of line beyond the join point, not 5 m beyond
    the start's closest point."""
    env = _env()
    case = {"path": "line:y=1.5", "start": (0.0, 0.0, 0.0), "target_distance_m": 5.0}
    traj = rollout(env, LineOfSight(CFG.controller.los), options=case)
    assert traj.success
    xy = np.asarray(traj.xy)
    joined = int(np.argmax(np.abs(xy[:, 1] - 1.5) <= CFG.task.join_band_m))
    assert xy[joined, 0] > 0.3  # LOS closes 1.5 m while moving along: the join is well ahead of x = 0
    assert xy[-1, 0] - xy[joined, 0] == pytest.approx(5.0 - CFG.task.goal_tolerance_m, abs=0.06)
    assert traj.progress_m == pytest.approx(xy[-1, 0] - xy[joined, 0], abs=0.03)

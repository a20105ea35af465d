"""A fix must agree (issue 23, item 4): the daemon's prediction at the frame's exposure is the gate a solution must
pass (LocalizationEstimator.update with `prior`, localization.estimator.fix_gate_chi2). Real frames through the
real detector and the level-pose solver: a wrong two-tag fix (a board moved since the map was made, whose two
tags agree with each other but not with the robot) is held back and the true fixes of the other boards taken;
a robot whose prediction ran away from the truth (stuck, lifted) is given back its true fix by a second frame
that agrees with the first (the lead's change at merge: not only a frame from another tag)."""
import math

import pytest

from firmware_py.localization import LocalizationEstimator, Marker, MarkerMap
from firmware_py.localization.estimator import PosePrior
from tests.test_localization_level_pose import GEOM, MAP, SIZE_M, K, errors, frame, head_facing

FRAME_S = 0.1
MOVED_BY_M = 0.3  # board (5, 6) was moved this far along its wall since the map was made


@pytest.fixture(scope="module")
def det():
    from firmware_py.localization import TagDetector

    d = TagDetector()
    yield d
    d.close()


def prior_at(x: float, y: float, yaw: float, sigma_xy_m: float = 0.03, sigma_yaw_rad: float = 0.01) -> PosePrior:
    return PosePrior(x, y, yaw, sigma_xy_m, sigma_yaw_rad)


def test_a_wrong_two_tag_fix_is_held_back_and_the_other_boards_fixes_taken(det):
    """The map has board (5, 6) 0.3 m from where it stands: its two tags fit the corners (0.3 m off the robot);
    tag 7's board is where the map says. Frames alternate between the two boards (the pan handing over): every
    fix from the moved board is held back, every one from tag 7 accepted, within a few cm of the truth."""
    x, y, yaw = head_facing((3.0, 3.0), 3.0, 0.0, 0.0)
    moved = MarkerMap("tag36h11", SIZE_M, {**MAP.markers, **{
        i: Marker(i, MAP.markers[i].position_m + [MOVED_BY_M, 0.0, 0.0], MAP.markers[i].facing_yaw_rad)
        for i in (5, 6)}})
    est = LocalizationEstimator(moved, GEOM, intrinsics=K)
    wrong_frame = det.detect(frame((x, y), yaw, 0.0, (5, 6)), K, SIZE_M)
    good_frame = det.detect(frame((x, y), yaw, 0.0, (7,), seed=1), K, SIZE_M)
    # what the wrong board alone gives, with no prediction to judge it by: a fit, 0.3 m off
    alone = LocalizationEstimator(moved, GEOM, intrinsics=K).update(wrong_frame, 0.0, 0.0)
    assert alone is not None and alone.reproj_err_px < 0.5 and errors(alone, x, y, yaw)[0] > 0.2
    for k in range(6):
        stamp = k * FRAME_S
        pose = est.update(wrong_frame if k % 2 == 0 else good_frame, 0.0, stamp, prior=prior_at(x, y, yaw))
        if k % 2 == 0:
            assert pose is None, f"frame {k}: the moved board's fix was accepted"
        else:
            assert pose is not None and pose.marker_ids == (7,) and errors(pose, x, y, yaw)[0] < 0.05
    assert (est.gate.held_back, est.gate.accepted, est.gate.confirmed) == (3, 3, 0)
    assert errors(est.last, x, y, yaw)[0] < 0.05


def test_the_true_fix_of_a_robot_whose_prediction_ran_away_is_confirmed_by_a_second_frame(det):
    """The prediction is 0.3 m off (the gait model drove on while the robot was stuck): the first true fix is
    held back, the next frame from the same board agrees with it and confirms it, and from then on the fixes
    pass. One board in view: a rule asking for a frame from another tag would refuse every true fix."""
    x, y, yaw = head_facing((2.3, 3.0), 3.0, 0.0, 0.0)
    est = LocalizationEstimator(MAP, GEOM, intrinsics=K)
    frames = [det.detect(frame((x, y), yaw, 0.0, (5, 6), seed=s), K, SIZE_M) for s in range(3)]
    ran_away = prior_at(x - MOVED_BY_M, y, yaw)
    assert est.update(frames[0], 0.0, 0.0, prior=ran_away) is None and est.gate.held_back == 1
    confirmed = est.update(frames[1], 0.0, FRAME_S, prior=ran_away)
    assert confirmed is not None and est.gate.confirmed == 1 and errors(confirmed, x, y, yaw)[0] < 0.02
    # the daemon now predicts from that fix: the next one passes the gate at once
    assert est.update(frames[2], 0.0, 2 * FRAME_S, prior=prior_at(confirmed.x_m, confirmed.y_m, confirmed.yaw_rad))
    assert est.gate.held_back == 1 and est.gate.accepted == 2


def test_a_held_back_fix_is_not_confirmed_by_a_frame_that_disagrees_or_comes_too_late(det):
    """Two wrong solutions that disagree with each other confirm nothing, and a held-back fix expires: a frame
    more than _CONFIRM_WITHIN_S later is judged against the prediction alone."""
    x, y, yaw = head_facing((2.3, 3.0), 3.0, 0.0, 0.0)
    est = LocalizationEstimator(MAP, GEOM, intrinsics=K)
    dets = det.detect(frame((x, y), yaw, 0.0, (5, 6)), K, SIZE_M)
    assert est.update(dets, 0.0, 0.0, prior=prior_at(x - 0.3, y, yaw)) is None
    # the prediction jumps by 0.6 m between the frames, the fix does not move: the two do not agree
    assert est.update(dets, 0.0, FRAME_S, prior=prior_at(x + 0.3, y, yaw)) is None
    assert est.update(dets, 0.0, 1.0, prior=prior_at(x + 0.3, y, yaw)) is None  # 0.9 s after: expired
    assert est.gate.confirmed == 0 and est.gate.held_back == 3
    assert not math.isnan(est.gate.last_chi2) and est.gate.last_chi2 > est.tuning.fix_gate_chi2
    assert est.last is None

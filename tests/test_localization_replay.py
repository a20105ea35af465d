"""The loop's localiser on the harness's own rendered frames, against a full-frame search of every frame.

A short lock-step harness run records what the daemon asked of its localiser; the replay hands the same
calls to a fresh localiser and every frame to pupil-apriltags on the whole frame. What the fast path saves
must cost nothing a user sees: the same tags, the same corners, the same pose.
"""
import math

import pytest

from sim_harness.localization_vs_baseline import record_run, replay

pytestmark = pytest.mark.render


@pytest.fixture(scope="module")
def figures():
    # 12 s of the paper's circle: the pan follows one board and hands over to the next (a fast swing)
    run, calls = record_run(duration_s=12.0)
    assert calls.frames >= 100
    return replay(run.cfg, calls), run


def test_corners_agree_with_the_full_frame(figures):
    f, _ = figures
    assert f["loc_tags_both"] >= 150
    assert f["loc_corner_diff_max_px"] <= 0.5  # the bound; measured ~0.16 px


def test_finds_the_tags_the_full_frame_finds(figures):
    f, _ = figures
    assert f["loc_tags_only_ours"] == 0  # nothing a full search would not confirm
    missed = f["loc_tags_only_full_frame"] / (f["loc_tags_both"] + f["loc_tags_only_full_frame"])
    assert missed <= 0.03  # a few tags entering the view during a pan swing


def test_pose_agrees_with_the_full_frame_pose(figures):
    f, _ = figures
    assert f["loc_pose_poses_compared"] >= 100
    assert f["loc_pose_dxy_max_m"] <= 0.03
    assert f["loc_pose_dyaw_max_rad"] <= math.radians(0.5)


def test_the_fast_path_is_what_runs(figures):
    """Speed itself is `make bench`'s; here: the frames really are searched in crops, not whole."""
    f, _ = figures
    assert f["loc_full_scans"] <= 0.1 * f["loc_frames"]
    # (no deadline-miss count here: that is wall-clock timing, which a busy machine breaks; `make bench`)

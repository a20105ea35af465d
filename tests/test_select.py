"""policies.select: each seed's checkpoint chosen on the suite by issue 28's five targets."""
import json
import os

import pytest

from policies import select


def _targets(met):
    return [{"met": m} for m in met]


def test_the_latest_checkpoint_meeting_every_target_wins_else_the_most_met_then_the_closest():
    summary = lambda xt: {"cross_track_mean_m": xt}
    candidates = [(_targets([1, 1, 1, 1, 1]), summary(0.02), 300), (_targets([1, 1, 1, 1, 1]), summary(0.03), 500),
                  (_targets([1, 1, 1, 1, 0]), summary(0.01), 900)]
    assert max(candidates, key=lambda c: select.rank(*c))[2] == 500
    partial = [(_targets([1, 1, 0, 1, 0]), summary(0.01), 300), (_targets([1, 1, 1, 1, 0]), summary(0.03), 500),
               (_targets([1, 1, 1, 1, 0]), summary(0.02), 900)]
    assert max(partial, key=lambda c: select.rank(*c))[2] == 900


@pytest.mark.slow
def test_select_exports_every_checkpoint_and_copies_the_chosen_one(tmp_path):
    from policies import train

    run = tmp_path / "runs" / "residual_los_s1"
    train.main(["--method", "residual_los", "--timesteps", "4096", "--seed", "1", "--out", str(run), "--n-envs", "4",
                "--checkpoint-every", "2048", "--no-export", "--threads", "1"])
    reports = select.main(["--runs", str(tmp_path), "--method", "residual_los", "--suite", "tiny"])
    assert len(reports) == 1
    report = json.loads((run / "selection.json").read_text())
    steps = [c["step"] for c in report["checkpoints"]]
    assert len(steps) >= 2 and report["selected_step"] in steps
    assert all(len(c["targets"]) == 5 and os.path.exists(c["onnx"]) for c in report["checkpoints"])
    card = json.loads((run / "selected.json").read_text())
    assert card["training"]["checkpoint_step"] == report["selected_step"] and card["method"] == "residual_los"
    assert (run / "selected.onnx").stat().st_size > 0


@pytest.mark.parametrize("met_by_step, evaluated", [
    ({100: 5, 200: 5, 300: 4}, [300, 200]),       # the newest meets four: back to the next, which meets all five
    ({100: 5, 200: 3, 300: 5}, [300]),            # the newest meets all five: nothing older is run
    ({100: 4, 200: 3, 300: 2}, [300, 200, 100]),  # none meets all five: every one, the most met wins
])
def test_newest_first_makes_the_same_choice_and_stops_at_the_first_meeting_all_five(tmp_path, monkeypatch,
                                                                                     met_by_step, evaluated):
    run = tmp_path / "residual_los_s1"
    (run / "checkpoints").mkdir(parents=True)
    for step in met_by_step:
        for suffix in (".zip", "_vecnormalize.pkl", ".onnx", ".json"):
            (run / "checkpoints" / f"step_{step:09d}{suffix}").write_text(str(step))
    ran = []

    def fake_evaluate(controllers, cases, cfg):
        (name,) = controllers
        ran.append(int(name.split("@")[1]))
        return [{"controller": name}], None

    monkeypatch.setattr(select, "evaluate", fake_evaluate)
    monkeypatch.setattr(select, "summarise", lambda rows: [{"cross_track_mean_m": 0.01}])
    monkeypatch.setattr(select, "method_targets", lambda *a: _targets([1] * met_by_step[ran[-1]]
                                                                      + [0] * (5 - met_by_step[ran[-1]])))
    args = ({"dir": str(run), "method": "residual_los", "seed": 1}, [], None, {"cross_track_mean_m": 0.01}, [])
    full = select.select_run(*args)
    ran.clear()
    (run / "selection.json").unlink()  # no reuse of the full scan's figures
    quick = select.select_run(*args, newest_first=True)
    assert ran == evaluated and quick["selected_step"] == full["selected_step"]
    assert [c["step"] for c in quick["checkpoints"]] == sorted(evaluated)
    assert (run / "selected.onnx").read_text() == str(full["selected_step"])


def test_ship_by_targets_prefers_a_seed_meeting_every_target_to_a_closer_one_missing_one():
    """The residual's seed rule (policies.ship --by-targets): the five targets first, then the tracking; the
    default rule (converged, reached, then tracking) would take the closer seed that is too slow."""
    from policies import ship

    fast = {"seed": 1, "converged_frac": 1.0, "success_frac": 1.0, "cross_track_mean_m": 0.0102,
            "targets": _targets([1, 1, 1, 1, 1])}
    slow = {"seed": 2, "converged_frac": 1.0, "success_frac": 1.0, "cross_track_mean_m": 0.0091,
            "targets": _targets([1, 1, 1, 0, 1])}
    assert max([slow, fast], key=ship.targets_rank_key)["seed"] == 1
    assert max([slow, fast], key=ship.rank_key)["seed"] == 2

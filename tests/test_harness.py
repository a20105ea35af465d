"""Hardware in the loop, in the harness: the unchanged daemon drives MuJoCo through the real drivers, the
pty twins and rendered frames through the real detector."""
import math
import os

import numpy as np
import pytest

from firmware_py.telemetry import read_telemetry
from sim_harness.harness import run_harness

POLICY = os.path.join(os.path.dirname(__file__), "..", "policies", "hierarchical.onnx")
CASES = {
    "line": {"path": "line:y=0.6", "start": [0.0, 0.0, 0.0], "duration": 25.0},
    "sine": {"path": "sine:a=0.4,w=2.0,phi=0.3", "start": [0.0, 0.0, 0.0], "duration": 25.0},
    "circle": {"path": "circle:r=2", "start": [-0.25, 2.0, math.pi], "duration": 25.0},  # the paper's experiment
}
CONTROLLERS = ["los", "policy"]
# make test runs one case per controller, the paper's circle with the shipped policy among them; the other four
# (25 simulated seconds each, ~14 CPU-s) run in make test-all
FAST = {("los", "line"), ("policy", "circle")}
CASE_PARAMS = [pytest.param(ctrl, name, id=f"{name}-{ctrl}", marks=() if (ctrl, name) in FAST else pytest.mark.slow)
               for ctrl in CONTROLLERS for name in CASES]


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """run(ctrl, name): the harness run of that case, made on first use and shared by the tests below."""
    done = {}

    def run(ctrl: str, name: str):
        if ctrl == "policy" and not os.path.exists(POLICY):
            pytest.skip("no shipped policy yet (policies/hierarchical.onnx)")
        if (ctrl, name) not in done:
            root = tmp_path_factory.mktemp(f"{ctrl}-{name}")
            done[ctrl, name] = run_harness(out_dir=str(root), controller=ctrl,
                                           policy=POLICY if ctrl == "policy" else None, **CASES[name])
        return done[ctrl, name]

    return run


@pytest.mark.parametrize("ctrl, name", CASE_PARAMS)
def test_follows_the_path_with_vision_in_the_loop(runs, ctrl, name):
    s = runs(ctrl, name).summary
    assert s["faults"] == {}  # (deadline misses depend on machine load: make bench and make soak measure them)
    assert s["converged"], s
    assert s["cross_track_mean_m"] < 0.10
    assert s["progress_m"] > 3.0  # it kept moving along the path


@pytest.mark.parametrize("ctrl, name", CASE_PARAMS)
def test_estimate_within_two_centimetres_and_marker_always_in_view(runs, ctrl, name):
    run = runs(ctrl, name)
    assert run.summary["localization_error_mean_m"] <= 0.02
    ticks = read_telemetry(os.path.join(run.run_dir, "telemetry.mcap"), "/tick")
    following = [t for t in ticks if t["state"] == "follow" and t["frame_id"] is not None]
    assert len(following) > 100
    # in view throughout: the estimate never ages to the slow-down threshold, and only the odd frame while
    # the pan turns from one board to the next shows none
    ages = [t["detections"]["fix_age_s"] for t in ticks if t["state"] == "follow"]
    assert max(ages) < run.cfg.localization.fix_slow_after_s
    seen = np.mean([t["detections"]["count"] > 0 for t in following])
    assert seen >= 0.97, f"no marker in view on {100 * (1 - seen):.1f} % of the frames while following"


@pytest.mark.parametrize("ctrl, name", CASE_PARAMS)
def test_pan_axis_never_commanded_past_its_limit(runs, ctrl, name):
    run = runs(ctrl, name)
    limit = run.cfg.pan.limit_rad
    ticks = read_telemetry(os.path.join(run.run_dir, "telemetry.mcap"), "/tick")
    assert max(abs(t["pan"]["cmd_rad"]) for t in ticks) <= limit + 1e-9
    assert run.summary["pan_abs_max_rad"] <= limit + 0.02  # the simulated hinge too (servo overshoot)


def test_the_daemon_really_spoke_the_wire_protocols(tmp_path):
    """Counted by the twins, not by the daemon: every tick is one Maestro Set Multiple Targets frame, and the
    AX-12A decoded instruction packets (goal writes and position reads) on the pty."""
    from firmware_py.config import load_config
    from sim_harness.harness import DEFAULT_CONFIG, Harness, with_overrides

    cfg = with_overrides(load_config(DEFAULT_CONFIG), controller="los", path="line:y=0.3", duration=3.0)
    h = Harness(cfg, DEFAULT_CONFIG, str(tmp_path))
    run = h.run()
    ticks = run.summary["daemon"]["ticks"]
    assert h.bus_twin.command_counts[0x9F] >= ticks  # one per tick, plus the safe pose on the way out
    assert h.pan_twin.instructions_received >= 2 * ticks  # a READ and a WRITE per tick
    assert run.summary["daemon"]["frames"] == pytest.approx(ticks / 5, abs=3)  # 10 fps against 50 Hz


def test_same_config_same_run(tmp_path):
    """Through straightening and acquiring into 3 s of following (from 2 s in): every figure and the true
    trajectory the same, to the bit."""
    a = run_harness(out_dir=str(tmp_path / "a"), controller="los", path="line:y=0.3", duration=5.0)
    b = run_harness(out_dir=str(tmp_path / "b"), controller="los", path="line:y=0.3", duration=5.0)
    keys = ["cross_track_mean_m", "localization_error_mean_m", "progress_m", "pan_abs_max_rad"]
    assert [a.summary[k] for k in keys] == [b.summary[k] for k in keys]
    assert np.array_equal(np.array(a.truth.xy), np.array(b.truth.xy))

"""Faults with the shipped policy, and bugs: the unchanged daemon in the harness, the policy the robot runs.

- A bug (an exception of no handled kind) injected at every stage of the tick (`bug:stage=…`) is an `internal`
  fault: the twins' last received bytes are the straight pose and the pan's safe angle on the tick of the bug,
  the event log has the stage and the traceback, the telemetry reads back, the summary says `internal`.
- Every fault kind of docs/faults.md runs against the shipped policy (test_faults.py runs them with LOS).
- policy_nan with the shipped policy (its layout, residual_los) and one of the paper's layout.
- The telemetry writer's thread failing leaves the robot driving, and the run says so.

Runs are short: the body is straightened for 0.5 s instead of 2 (FOLLOW from 0.52 s), faults at 1.0 s.
"""
import io
import json
import math
import os
from dataclasses import dataclass, field

import numpy as np
import pytest

from firmware_py.config import load_config, with_changes
from firmware_py.telemetry import read_telemetry
from sim_harness.faults import BUG_SEAMS, KINDS
from sim_harness.harness import DEFAULT_CONFIG, Harness, HarnessRun, with_overrides
from tests.test_policy_runtime import card_for, write_linear_policy

ONSET_S = 1.0
STRAIGHTEN_S = 0.5  # startup.straighten_time_s for these runs: the faults, not the start-up, are under test
TICK_S = 0.02
PAN_TICK_RAD = math.radians(300.0) / 1023  # one AX-12A position step


@dataclass
class TwinSample:
    """What the twins had received by the end of one tick (decoded from the bytes on their ptys)."""

    t_s: float
    state: str
    joints_rad: np.ndarray
    pan_goal_rad: float


@dataclass
class PolicyRun:
    run: HarnessRun
    samples: list[TwinSample] = field(default_factory=list)

    @property
    def summary(self) -> dict:
        return self.run.summary

    def telemetry(self, topic: str) -> list[dict]:
        return read_telemetry(os.path.join(self.run.run_dir, "telemetry.mcap"), topic)

    def event_log(self, event: str) -> list[dict]:
        with open(os.path.join(self.run.run_dir, "events.jsonl"), encoding="utf-8") as fh:
            return [line for line in map(json.loads, fh) if line.get("event") == event]


def run_policy(tmp_path, faults: str, duration_s: float, policy: str | None = None, path: str = "line:y=0.1",
               on_harness=None) -> PolicyRun:
    cfg = with_overrides(load_config(DEFAULT_CONFIG), controller="policy", policy=policy, path=path,
                         duration=duration_s, faults=faults)
    cfg = with_changes(cfg, {"startup.straighten_time_s": STRAIGHTEN_S}, "a short start-up")
    h = Harness(cfg, DEFAULT_CONFIG, str(tmp_path), True, io.StringIO())
    if on_harness is not None:
        on_harness(h)
    out = PolicyRun(None)  # type: ignore[arg-type]
    cals = cfg.devices.joints.channels

    def sample(harness: Harness) -> None:
        out.samples.append(TwinSample(harness.clock.now(), harness.daemon.sm.state.value,
                                      harness.bus_twin.angles_rad(cals), harness.pan_twin.goal_angle_rad))

    out.run = h.run(on_tick=sample)
    out.samples.append(TwinSample(h.clock.now(), h.daemon.sm.state.value, h.bus_twin.angles_rad(cals),
                                  h.pan_twin.goal_angle_rad))  # after the run: what the twins were left with
    return out


def straight(sample: TwinSample) -> bool:
    return bool(np.allclose(sample.joints_rad, 0.0, atol=1e-3)) and abs(sample.pan_goal_rad) <= PAN_TICK_RAD


# ------------------------------------------------------------------------------------------ a bug anywhere
@pytest.mark.parametrize("stage", list(BUG_SEAMS))
def test_a_bug_at_any_stage_ends_in_the_safe_pose_within_the_tick(tmp_path, stage):
    r = run_policy(tmp_path, f"bug:stage={stage},t={ONSET_S}", duration_s=ONSET_S + 0.5)
    s = r.summary
    assert s["faults_injected"] == {"bug": 1}
    assert s["faults"] == {"internal": 1} and s["final_state"] == "safe" and s["daemon"]["exit_code"] == 1
    # the event log: one line, with the stage and the traceback (a controller runs on policy steps only, so
    # its bug comes at the first one at or after the onset)
    (line,) = r.event_log("internal_fault")
    t_bug = line["t_s"]
    assert line["stage"] == stage and ONSET_S - 1e-9 <= t_bug <= ONSET_S + 5 * TICK_S
    assert "InjectedBug" in line["traceback"] and "Traceback (most recent call last)" in line["traceback"]
    # from the twins' bytes (sampled at the end of each tick): bent by the gait before the bug's tick, straight
    # and the pan at its safe angle at the end of it
    before = [x for x in r.samples if x.t_s <= t_bug + 1e-9]
    assert before[-1].state == "follow" and not straight(before[-1])
    after = r.samples[len(before)]
    assert after.t_s == pytest.approx(t_bug + TICK_S) and after.state == "safe" and straight(after)
    assert straight(r.samples[-1])
    # the telemetry reads back: the ticks up to the bug, the transitions and the /fault record
    ticks = r.telemetry("/tick")
    assert ticks[-1]["t_s"] >= ONSET_S - TICK_S - 1e-9 and ticks[0]["t_s"] == 0.0
    assert [(e["from_state"], e["to_state"]) for e in r.telemetry("/event")][-2:] == [("follow", "fault"),
                                                                                     ("fault", "safe")]
    assert [f["stage"] for f in r.telemetry("/fault") if f["event"] == "internal_fault"] == [stage]
    with open(os.path.join(r.run.run_dir, "summary.json"), encoding="utf-8") as fh:
        assert json.load(fh)["faults"] == {"internal": 1}


# ------------------------------------------------------------------------- every fault kind, shipped policy
# kind → (spec, the fault kind that stops the robot, or None: ridden out within the run)
EVERY_KIND = {
    "camera_drop": ("camera_drop:rate=0.3", None),
    "camera_freeze": (f"camera_freeze:t={ONSET_S}-1.5", None),
    "marker_occlusion": (f"marker_occlusion:t={ONSET_S}-1.5", None),
    "pan_timeout": (f"pan_timeout:t={ONSET_S}-1.3", None),
    "pan_corrupt": ("pan_corrupt:rate=0.005", None),
    "pan_error": (f"pan_error:bit=overheat,t={ONSET_S}", "device"),
    "pan_unplug": (f"pan_unplug:t={ONSET_S}-1.3", None),
    "joint_bus_timeout": (f"joint_bus_timeout:t={ONSET_S}-1.3", None),
    "joint_bus_corrupt": ("joint_bus_corrupt:rate=0.01", None),
    "joint_bus_unplug": (f"joint_bus_unplug:t={ONSET_S}-1.3", None),
    "policy_nan": (f"policy_nan:t={ONSET_S}", "controller"),
    "overrun": (f"overrun:t={ONSET_S}-1.2,ms=30", None),
    "bug": (f"bug:stage=controller,t={ONSET_S}", "internal"),
}


# make test runs the kinds whose answer involves the controller: the gait slowing on a frozen camera, driving on
# the estimate through an occlusion, the policy's own NaN (and a bug in it: the bug test above). The device and
# link kinds are the drivers' and supervisors' answer, the same under any controller: tests/test_faults.py checks
# each of them in detail in make test; here they repeat with the policy in make test-all.
FAST_KINDS = ("camera_freeze", "marker_occlusion", "policy_nan")


def test_every_fault_kind_is_in_the_shipped_policy_matrix():
    assert set(EVERY_KIND) == set(KINDS) and set(FAST_KINDS) <= set(KINDS)


@pytest.mark.parametrize("kind", [k if k in FAST_KINDS else pytest.param(k, marks=pytest.mark.slow) for k in EVERY_KIND])
def test_every_fault_kind_with_the_shipped_policy(tmp_path, kind):
    spec, stops_as = EVERY_KIND[kind]
    r = run_policy(tmp_path, spec, duration_s=ONSET_S + 1.5)
    s = r.summary
    assert s["faults_injected"][kind] > 0
    assert s["daemon"]["policy_steps"] >= 4, "the shipped policy ran"
    if stops_as is None:  # ridden out: the run goes on to its end
        assert s["faults"] == {} and s["daemon"]["transitions"][-1]["reason"] == "harness duration reached"
    else:
        assert s["faults"] == {stops_as: 1} and s["daemon"]["exit_code"] == 1
    assert s["final_state"] == "safe" and straight(r.samples[-1])


# --------------------------------------------------------------------------- policy_nan, any policy layout
@pytest.fixture(scope="module")
def paper_policy(tmp_path_factory) -> str:
    """A policy of the paper's observation layout (10 floats), with a card that agrees with the config."""
    cfg = load_config(DEFAULT_CONFIG)
    return write_linear_policy(tmp_path_factory.mktemp("paper") / "paper.onnx", card=card_for(cfg))


def test_policy_nan_with_a_paper_layout_policy(tmp_path, paper_policy):
    r = run_policy(tmp_path, f"policy_nan:t={ONSET_S}", duration_s=ONSET_S + 0.5, policy=paper_policy)
    s = r.summary
    assert r.run.daemon.controller.obs_layout == "paper"
    assert s["faults_injected"] == {"policy_nan": 1} and s["faults"] == {"controller": 1}
    assert s["daemon"]["policy_steps"] >= 4 and straight(r.samples[-1])


def test_policy_nan_wrapper_reports_the_wrapped_policys_layout(tmp_path):
    r = run_policy(tmp_path, f"policy_nan:t={ONSET_S}", duration_s=ONSET_S + 0.2)
    wrapper = r.run.daemon.controller
    # the shipped policy's layout (heading_preview, residual_los: never the class default, the paper's)
    assert wrapper.obs_layout == wrapper.inner.obs_layout != "paper"
    assert wrapper.card == wrapper.inner.card and r.summary["faults"] == {"controller": 1}


# ------------------------------------------------------------------------------ the telemetry writer thread
def test_a_failing_telemetry_thread_leaves_the_robot_driving(tmp_path):
    def break_the_writer_at_its_next_flush(h: Harness) -> None:
        writer = h.session.recorder.writer
        real_add = writer._mcap.add_message
        calls = {"n": 0}

        def add_message(*args, **kwargs):
            calls["n"] += 1
            if calls["n"] > 300:  # ~1 s into the run (a tick writes ~5 messages: /tick, /tf, /truth, ...)
                raise RuntimeError("a bug in the flusher (injected)")
            return real_add(*args, **kwargs)

        writer._mcap.add_message = add_message

    r = run_policy(tmp_path, "", duration_s=3.0, on_harness=break_the_writer_at_its_next_flush)
    s = r.summary
    assert s["faults"] == {} and s["daemon"]["transitions"][-1]["reason"] == "harness duration reached"
    assert s["daemon"]["telemetry_degraded"] is True and s["daemon"]["policy_steps"] >= 20  # drove on
    (warning,) = r.event_log("telemetry writing stopped; data already written is kept")
    assert "RuntimeError: a bug in the flusher" in warning["exception"]
    ticks = r.telemetry("/tick")  # the prefix written before the failure reads back
    assert 0 < len(ticks) < round(3.0 / TICK_S)

"""The daemon's loop and state machine with in-process fake devices and real localisation."""
import math

import numpy as np
import pytest
import structlog

from firmware_py.controllers.base import Controller, ControlOutput
from firmware_py.controllers.gait_only import PlainGait
from firmware_py.daemon.clock import SimClock
from firmware_py.daemon.daemon import Daemon, Devices
from firmware_py.daemon.factory import build_localizer
from firmware_py.daemon.recorder import MemoryRecorder
from firmware_py.daemon.states import State
from tests.daemon_fakes import FakeJoints, FakePan, SceneCamera, scene_config


class NanAfter(Controller):
    name = "nan"

    def __init__(self, steps):
        self.steps, self.calls = steps, 0

    def act(self, inp):
        self.calls += 1
        return ControlOutput(gait_offset_rad=float("nan") if self.calls > self.steps else 0.1)


def make(tmp_path, controller=None, **task):
    cfg = scene_config(tmp_path, **task)
    clock = SimClock()
    pan, joints = FakePan(), FakeJoints()
    cam = SceneCamera(cfg, pan, clock.now)
    rec = MemoryRecorder()
    d = Daemon(cfg, Devices(cam, pan, joints), controller or PlainGait(0.0), build_localizer(cfg), clock, rec,
               structlog.get_logger("test"))
    d.open()
    return d, clock, cam, pan, joints, rec


def run_for(d, clock, seconds):
    for _ in range(round(seconds * d.cfg.rates.tick_hz)):
        if d.finished:
            break
        d.tick()
        clock.advance(d.tick_period_s)


def states(rec):
    return [(e["from_state"], e["to_state"]) for e in rec.events]


def test_startup_straightens_then_acquires_then_follows(tmp_path):
    d, clock, _cam, pan, joints, rec = make(tmp_path)
    run_for(d, clock, 0.1)
    assert d.sm.state == State.STARTUP and np.all(joints.sent[-1] == 0) and pan.torque_on
    run_for(d, clock, 0.5)
    assert states(rec)[:2] == [("startup", "acquire"), ("acquire", "follow")]
    assert all(e["reason"] for e in rec.events)
    # the estimate is the robot's true pose (standing at the origin, heading +x)
    assert d.fix.marker_id == 3 and math.hypot(d.fix.x_m, d.fix.y_m) < 0.08 and abs(d.fix.yaw_rad) < 0.08
    run_for(d, clock, 4.0)
    period_ticks = int(d.gait.period_s * d.cfg.rates.tick_hz)
    amp = np.ptp([q[0] for q in joints.sent[-period_ticks:]])
    assert amp == pytest.approx(2 * d.gait.amplitude_rad, rel=0.05)  # ramped up to the full gait


def test_lost_marker_slows_then_stops_and_searches_then_gives_up_safely(tmp_path):
    d, clock, cam, pan, joints, _rec = make(tmp_path)
    run_for(d, clock, 2.5)
    assert d.sm.state == State.FOLLOW
    cam.blind = True
    loc = d.cfg.localization
    run_for(d, clock, (loc.fix_slow_after_s + loc.fix_stop_after_s) / 2)
    slow = np.ptp([q[0] for q in joints.sent[-40:]])
    assert d.sm.state == State.FOLLOW and slow < 1.2 * loc.slow_amplitude_scale * 2 * d.gait.amplitude_rad
    run_for(d, clock, loc.fix_stop_after_s - (loc.fix_slow_after_s + loc.fix_stop_after_s) / 2 + 0.1)
    assert d.sm.state == State.ACQUIRE and np.all(joints.sent[-1] == 0)
    run_for(d, clock, 0.5)
    assert len(set(np.round(pan.goals[-20:], 3))) > 5  # the pan axis sweeps
    run_for(d, clock, d.cfg.startup.acquire_timeout_s + 0.5)
    assert d.sm.state == State.SAFE and d.exit_code == 3
    assert np.all(joints.sent[-1] == 0) and pan.goals[-1] == 0.0


def test_nan_from_the_controller_puts_the_robot_in_the_safe_state(tmp_path):
    d, clock, _cam, pan, joints, rec = make(tmp_path, controller=NanAfter(steps=3))
    run_for(d, clock, 3.0)
    assert d.sm.state == State.SAFE and d.exit_code == 1
    assert ("follow", "fault") in states(rec) and ("fault", "safe") in states(rec)
    assert d.summary()["faults"] == {"controller": 1}
    assert np.all(joints.sent[-1] == 0) and pan.goals[-1] == 0.0


def test_a_device_error_in_the_loop_is_a_fault_not_a_crash(tmp_path):
    d, clock, _cam, _pan, joints, rec = make(tmp_path)
    joints.fail_after = 60
    run_for(d, clock, 3.0)
    assert d.sm.state == State.SAFE and d.summary()["faults"] == {"device": 1}
    fault = next(e for e in rec.events if e["to_state"] == "fault")
    assert "DeviceTimeout" in fault["reason"]


def test_goal_reached_stops_at_the_target(tmp_path):
    d, clock, _cam, _pan, joints, _rec = make(tmp_path, target_distance_m=0.05, goal_tolerance_m=0.1)
    run_for(d, clock, 2.0)
    assert d.sm.state == State.GOAL and d.exit_code == 0 and np.all(joints.sent[-1] == 0)


def test_stop_request_goes_safe_within_one_tick(tmp_path):
    d, clock, _cam, _pan, joints, _rec = make(tmp_path)
    run_for(d, clock, 2.0)
    d.request_stop("signal SIGTERM")
    d.tick()
    assert d.sm.state == State.SAFE and np.all(joints.sent[-1] == 0)


def test_every_tick_is_recorded_with_the_telemetry_fields(tmp_path):
    d, clock, _cam, _pan, _joints, rec = make(tmp_path)
    run_for(d, clock, 1.0)
    assert len(rec.ticks) == d.tick_index == 50
    last = rec.ticks[-1]
    assert set(last) >= {"t_s", "tick", "state", "frame_id", "detections", "head_pose", "pan", "controller",
                         "joints", "timing"}
    assert len(last["joints"]["cmd_rad"]) == 8 and last["timing"]["compute_ms"] > 0
    assert sum(1 for t in rec.ticks if t["frame_id"] is not None) == pytest.approx(10, abs=1)


def test_every_state_has_one_handler_in_the_dispatch():
    from firmware_py.daemon.daemon import HANDLERS

    assert set(HANDLERS) == set(State)
    assert all(callable(getattr(Daemon, name)) for name in HANDLERS.values())


def test_a_handler_answers_with_the_next_state_and_makes_no_transition(tmp_path):
    d, clock, cam, _pan, _joints, rec = make(tmp_path)
    run_for(d, clock, 2.0)
    assert d.sm.state == State.FOLLOW
    cam.blind = True
    clock.advance(d.cfg.localization.fix_stop_after_s + 0.1)
    n_events = len(rec.events)
    go = d._follow(clock.now())
    assert go.state == State.ACQUIRE and "no marker fix" in go.reason
    assert d.sm.state == State.FOLLOW and len(rec.events) == n_events  # only the tick makes it
    d.tick()
    assert d.sm.state == State.ACQUIRE and states(rec)[-1] == ("follow", "acquire")


def test_the_goal_check_only_asks(tmp_path):
    d, clock, _cam, _pan, _joints, _rec = make(tmp_path)
    run_for(d, clock, 2.0)
    here = d.head_xy(clock.now())
    before = d.follower.path_state
    assert d.follower.goal_reached(here) is False and d.follower.goal_reached(here) is False
    assert d.follower.path_state is before  # asking twice changed nothing
    assert d.follower.advance(here) is d.follower.path_state is not before


def test_the_acquire_sweep_starts_where_the_pan_was_last_sent(tmp_path):
    cfg = scene_config(tmp_path, marker_xy=(1.0, 0.8))  # to the left: the pan aims ~0.7 rad
    clock, pan, joints = SimClock(), FakePan(), FakeJoints()
    cam = SceneCamera(cfg, pan, clock.now)
    d = Daemon(cfg, Devices(cam, pan, joints), PlainGait(0.0), build_localizer(cfg), clock, MemoryRecorder(),
               structlog.get_logger("test"))
    d.open()
    run_for(d, clock, 2.0)
    assert d.sm.state == State.FOLLOW
    cam.blind = True
    while d.sm.state == State.FOLLOW:
        run_for(d, clock, d.tick_period_s)
    assert d.sm.state == State.ACQUIRE
    last_aim = pan.goals[-1]  # the goal sent on the tick the fix was given up (still aiming)
    run_for(d, clock, 3 * d.tick_period_s)
    sweep = pan.goals[-3:]
    step = d.cfg.pan.acquire_sweep_rad_s * d.tick_period_s
    assert abs(last_aim) > 0.4  # so a sweep from the centre would not pass for one from the pan
    assert sweep[0] == pytest.approx(last_aim, abs=step + 1e-9)
    assert np.all(np.abs(np.diff([last_aim, *sweep])) <= step + 1e-9)  # on from there at the sweep rate

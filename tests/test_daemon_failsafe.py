"""The last line of defence with the in-process fakes: a bug outside the tick (`python -m firmware_py run`), a
fault path that itself fails, a safe-pose path that raises. Each ends with the safe pose sent where it can be,
SAFE, exit code 1 and the ports closed. (tests/test_faults_policy.py has the bugs inside the tick, on the
byte-level twins.)"""
import dataclasses
import json

import numpy as np
import structlog
import structlog.testing

from firmware_py import cli
from firmware_py.controllers.gait_only import PlainGait
from firmware_py.daemon.clock import SimClock
from firmware_py.daemon.daemon import Daemon, Devices
from firmware_py.daemon.factory import build_localizer
from firmware_py.daemon.recorder import MemoryRecorder
from firmware_py.daemon.states import State
from tests.daemon_fakes import FakeJoints, FakePan, SceneCamera, scene_config
from tests.test_daemon import run_for


class ClosingJoints(FakeJoints):
    closed = False

    def close(self):
        self.closed = True


class PacingBug(SimClock):
    """The robot's clock, simulated; its sleep (the loop's pacing, outside any tick) breaks after `n` ticks."""

    def __init__(self, n: int):
        super().__init__()
        self.n = n

    def sleep_until(self, t_s: float) -> None:
        self.n -= 1
        if self.n < 0:
            raise RuntimeError("a bug in the pacing (injected)")
        super().sleep_until(t_s)


def test_a_bug_around_the_tick_in_firmware_py_run_ends_in_the_safe_pose(tmp_path, monkeypatch):
    cfg = scene_config(tmp_path)
    cfg = cfg.replace(rates=dataclasses.replace(cfg.rates, tick_spin_ms=0.0))  # no spinning on a simulated clock
    pan, joints = FakePan(), ClosingJoints()
    clock = PacingBug(n=150)  # 3 s: following, the joints bent
    monkeypatch.setattr(cli, "load_config", lambda path: cfg)
    monkeypatch.setattr(cli, "build_controller", lambda c: PlainGait(0.0))
    monkeypatch.setattr(cli, "MonotonicClock", lambda: clock)
    monkeypatch.setattr(cli, "build_devices", lambda c, now: Devices(SceneCamera(c, pan, clock.now), pan, joints))
    monkeypatch.setattr(cli, "install_stop_handlers", lambda daemon: None)
    config_file = tmp_path / "robot.yaml"  # the run directory keeps a copy; load_config gives `cfg`
    config_file.write_text("# the scene config\n")
    code = cli.main(["run", "--config", str(config_file), "--run-root", str(tmp_path / "runs")])
    assert code == 1
    assert not np.allclose(joints.sent[-2], 0.0) and np.all(joints.sent[-1] == 0.0) and pan.goals[-1] == 0.0
    assert joints.closed
    (run_dir,) = (tmp_path / "runs").glob("2*")
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["faults"] == {"internal": 1} and summary["final_state"] == "safe"
    assert summary["transitions"][-1]["old"] == "fault"
    events = [json.loads(line) for line in (run_dir / "events.jsonl").read_text().splitlines()]
    (bug,) = [e for e in events if e["event"] == "internal_fault"]
    assert bug["stage"] == "run" and "a bug in the pacing" in bug["traceback"]


def make(tmp_path, recorder):
    cfg = scene_config(tmp_path)
    clock, pan, joints = SimClock(), FakePan(), ClosingJoints()
    d = Daemon(cfg, Devices(SceneCamera(cfg, pan, clock.now), pan, joints), PlainGait(0.0), build_localizer(cfg),
               clock, recorder, structlog.get_logger("test"))
    d.open()
    return d, clock, pan, joints


class BrokenTransitions(MemoryRecorder):
    """A recorder that breaks at the first transition into FAULT: the fault path itself raises."""

    def event(self, msg):
        if msg["to_state"] == "fault":
            raise RuntimeError("a bug in the recorder (injected)")
        super().event(msg)


def test_a_fault_path_that_raises_still_sends_the_safe_pose(tmp_path):
    d, clock, pan, joints = make(tmp_path, BrokenTransitions())
    run_for(d, clock, 3.0)
    assert d.sm.state == State.FOLLOW and not np.allclose(joints.sent[-1], 0.0)
    d.follower.joint_command = lambda t, scale: 1 / 0  # a bug in the gait
    d.tick()
    assert d.sm.state == State.SAFE and d.exit_code == 1 and d.summary()["faults"] == {"internal": 1}
    assert np.all(joints.sent[-1] == 0.0) and pan.goals[-1] == 0.0
    assert "ZeroDivisionError" in d.sm.history[-1].reason and "RuntimeError" in d.sm.history[-1].reason


class JointsDriverBug(ClosingJoints):
    """A joint driver whose send breaks for good after `n` frames (a bug, not a DeviceError)."""

    def __init__(self, n: int):
        super().__init__()
        self.n = n

    def send_angles(self, angles_rad):
        if len(self.sent) >= self.n:
            raise TypeError("a bug in the joint driver (injected)")
        super().send_angles(angles_rad)


def test_a_safe_pose_path_that_raises_still_centres_the_pan_and_stops(tmp_path):
    cfg = scene_config(tmp_path)
    clock, pan, joints = SimClock(), FakePan(), JointsDriverBug(n=150)
    d = Daemon(cfg, Devices(SceneCamera(cfg, pan, clock.now), pan, joints), PlainGait(0.0), build_localizer(cfg),
               clock, MemoryRecorder(), structlog.get_logger("test"))
    d.open()
    run_for(d, clock, 4.0)
    assert d.sm.state == State.SAFE and d.exit_code == 1 and d.summary()["faults"] == {"internal": 1}
    assert len(joints.sent) == 150 and pan.goals[-1] == 0.0  # the joints could not be told; the pan could
    assert d.sm.history[-2].reason.startswith("internal: joint_send: TypeError")


class BreakingRecorder(MemoryRecorder):
    """Records until `broken`; from then on every transition fails to record, SAFE's too."""

    broken = False

    def event(self, msg):
        if self.broken:
            raise RuntimeError("the recorder is broken (injected)")
        super().event(msg)


def test_a_stop_whose_transition_cannot_be_recorded_still_gets_the_safe_pose_out(tmp_path):
    rec = BreakingRecorder()
    d, clock, pan, joints = make(tmp_path, rec)
    run_for(d, clock, 3.0)
    assert d.sm.state == State.FOLLOW and not np.allclose(joints.sent[-1], 0.0)
    rec.broken = True
    d.request_stop("signal SIGTERM")
    with structlog.testing.capture_logs() as logs:
        d.tick()
    assert d.sm.state == State.SAFE and np.all(joints.sent[-1] == 0.0) and pan.goals[-1] == 0.0
    (bug,) = [e for e in logs if e["event"] == "internal_fault"]  # the broken recorder is in the log
    assert "the recorder is broken" in bug["traceback"]

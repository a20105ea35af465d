"""The control loop, as a state machine read top to bottom: the tick (sense → the handler of the current state
→ actuate → record), then one small handler per state (states.py has the diagram).

Each tick: newest frame → markers → head pose → the state's handler (pan command, controller every policy
period, gait angles for this instant) → joint bus and pan axis → telemetry. The device link rules (retries,
heartbeat, reconnects, the frozen-frame check) live beside the devices, in firmware_py.devices.supervision and
firmware_py.devices.frame_screen; they report through self.report. Nothing here reads the wall clock: time
comes from the injected clock, compute time from the injected perf counter (for the deadline statistics only).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from firmware_py.config import Config
from firmware_py.controllers.base import Controller, ControllerFault
from firmware_py.daemon.fault_report import FaultReport
from firmware_py.daemon.follow import PathFollower
from firmware_py.daemon.head_track import HeadEstimate, PanHistory, body_bend_rad
from firmware_py.daemon.links import Devices, supervise
from firmware_py.daemon.startup import ready_process, self_check
from firmware_py.daemon.states import TERMINAL, State, StateMachine
from firmware_py.daemon.summary import daemon_summary
from firmware_py.daemon.timing import OverrunWatch, TickPacer, TickTimes
from firmware_py.devices.base import DeviceError
from firmware_py.telemetry.tick_record import HeadFix, tick_message

__all__ = ["Daemon", "Devices", "TickRecord", "body_bend_rad"]


@dataclass
class TickRecord:
    compute: TickTimes = field(default_factory=TickTimes)
    deadline_misses: int = 0
    frames: int = 0
    fixes: int = 0
    policy_steps: int = 0
    faults: dict = field(default_factory=dict)  # faults that stopped the robot, by kind


class Daemon:
    def __init__(self, cfg: Config, devices: Devices, controller: Controller, localizer, clock,
                 recorder, log, notifier=None, perf_counter=time.perf_counter):
        self.cfg, self.dev, self.controller, self.loc = cfg, devices, controller, localizer
        self.clock, self.rec, self.log, self.notifier, self.perf = clock, recorder, log, notifier, perf_counter
        self.gait = cfg.gait
        self.tick_period_s = 1.0 / cfg.rates.tick_hz
        self.ticks_per_policy = cfg.ticks_per_policy_step
        self.follower = PathFollower(cfg)
        self.sm = StateMachine(log, on_change=self._on_transition)
        self.stats = TickRecord()
        self.tick_index = 0
        self.report = FaultReport(recorder, log, lambda: (self.tick_index, self.sm.state.value))
        self.links = supervise(cfg, devices, self.report)
        self.overrun = OverrunWatch(cfg.recovery.overrun_fault_after_s)
        self.head = HeadEstimate()
        self.pan_history = PanHistory()
        self.joint_cmd = np.zeros(self.gait.n_joints)
        self.pan_cmd_rad = 0.0
        self.pan_meas_rad: float | None = None
        self.fix_stale = False  # the gait is slowed for an ageing fix (reported once per episode)
        self.stop_requested: str | None = None
        self.frame_id: int | None = None
        self.new_fix = self.policy_step_ran = False  # on this tick, for /tick
        self.exit_code = 0

    @property
    def fix(self):
        """The newest head pose from a marker (None before the first)."""
        return self.head.fix

    @property
    def path_state(self):
        """Where the head is along the path at the last policy step (None before the first)."""
        return self.follower.path_state

    # ------------------------------------------------------------------------------------------ lifecycle
    def open(self) -> None:
        """Connect every device and self-check; STARTUP then straightens the body in the loop."""
        self.sm.since_s = self.clock.now()
        self_check(self.dev, self.log)
        ready_process(self.cfg, self.log)
        if self.notifier:
            self.notifier.ready()
            self.notifier.status(f"state={self.sm.state.value}")

    def request_stop(self, reason: str) -> None:
        """Called from a signal handler: the loop goes to SAFE at its next tick."""
        self.stop_requested = reason

    @property
    def finished(self) -> bool:
        return self.sm.state in TERMINAL

    def run(self, max_duration_s: float | None = None) -> int:
        """Real-time mode: tick at the configured rate until a terminal state, a stop request or the limit."""
        t_start = self.clock.now()
        self.pacer = TickPacer(self.tick_period_s, self.clock.now, self.clock.sleep_until,
                               spin_s=self.cfg.rates.tick_spin_ms * 1e-3)
        self.pacer.start()
        while not self.finished:
            if max_duration_s is not None and self.clock.now() - t_start >= max_duration_s:
                self.go_safe("run duration reached", code=0)
                break
            self.tick()
            self.pacer.wait()
        return self.exit_code

    # --------------------------------------------------------------------------------------------- the tick
    def tick(self) -> State:
        t = self.clock.now()
        p0 = self.perf()
        self.tick_index += 1
        self.new_fix = self.policy_step_ran = False
        try:
            if self.stop_requested:
                self.go_safe(self.stop_requested, code=0)
            else:
                self._step(t)
        except DeviceError as exc:
            self._fault(t, "device", f"{type(exc).__name__}: {exc}")
        except ControllerFault as exc:
            self.report.count("controller_output")
            self._fault(t, "controller", str(exc))
        compute_s = self.perf() - p0
        miss = compute_s > self.tick_period_s
        self.stats.compute.add(compute_s * 1e3)
        self.stats.deadline_misses += miss
        self._check_overrun(t, miss, compute_s)
        self._record(t, compute_s, miss)
        if self.notifier and not miss and self.sm.state not in (State.FAULT,):
            self.notifier.maybe_watchdog(t)  # only a healthy loop keeps systemd's watchdog fed
        return self.sm.state

    def _step(self, t: float) -> None:
        self._sense(t)
        HANDLERS.get(self.sm.state, Daemon._hold_safe_pose)(self, t)
        if self.sm.state == State.SAFE:
            return  # go_safe has sent the safe pose
        self._actuate(t)

    def _sense(self, t: float) -> None:
        """The newest frame (never waiting: the loop owns the time), the pan angle, and a fix if one came."""
        frame = self.links.frames.screen(t, self.dev.camera.read_latest(0.0))
        pan_now = self.links.pan.read_angle(t)
        if pan_now is not None:
            self.pan_meas_rad = pan_now
        elif self.pan_meas_rad is None:  # no reading yet: the pan holds the goal last sent
            self.pan_meas_rad = self.pan_cmd_rad
        self.pan_history.add(t, self.pan_meas_rad)
        self.frame_id = frame.frame_id if frame is not None else None
        if frame is None:
            return
        self.stats.frames += 1
        fix = self.loc.update(frame, self.pan_history.at(frame.stamp_s))  # the pan when it was exposed
        self.rec.frame(frame, self.loc.last_detections, fix)  # references: encoded off the tick, if recorded
        if fix is not None:
            self.stats.fixes += 1
            self.new_fix = True
            self.head.add_fix(fix, self.joint_cmd)

    def _actuate(self, t: float) -> None:
        """This tick's joint targets (the servos hold their last pulse while the bus is lost) and pan goal."""
        if self.sm.state != State.RECOVER and not self.links.joints.send(t, self.joint_cmd):
            self.sm.go(State.RECOVER, t, f"joint bus lost ({self.links.joints.health.last_error})")
            if self._give_up_on_joints(t):
                return
        self.links.pan.set_goal(t, self.pan_cmd_rad, self.cfg.pan.speed_rad_s)
        reason = self.links.pan.give_up_reason(t)
        if reason is not None:
            self._fault(t, "device", reason)

    # ------------------------------------------------------------------------------- one handler per state
    def _startup(self, t: float) -> None:
        # Hobby servos have no position feedback: command straight and give them time to get there slowly.
        self._hold_safe_pose(t)
        if self.follower.started:  # straightening after a reconnect: keep the camera on the marker meanwhile
            self._point_pan_at_marker(t)
        if self.sm.time_in_state(t) >= self.cfg.startup.straighten_time_s:
            self.sm.go(State.ACQUIRE, t, "self-check passed, body straight" if not self.follower.started
                       else "body straight again")

    def _acquire(self, t: float) -> None:
        self.joint_cmd = np.zeros(self.gait.n_joints)
        if self.fix_age_s(t) <= self.cfg.localization.fix_slow_after_s:
            self.follower.start(t, self.tick_index, np.array([self.fix.x_m, self.fix.y_m]), self.controller)
            self.sm.go(State.FOLLOW, t, f"marker {self.fix.marker_id} in view")
            self._follow(t)  # the first policy step happens on this tick
            return
        if self.sm.time_in_state(t) > self.cfg.startup.acquire_timeout_s:
            self.go_safe(f"no marker found within {self.cfg.startup.acquire_timeout_s} s", code=3)
            return
        self.pan_cmd_rad = self.loc.sweep_pan(self.sm.time_in_state(t), self.cfg.pan.limit_rad,
                                              self.cfg.pan.acquire_sweep_rad_s)

    def _follow(self, t: float) -> None:
        if not self._fix_fresh_enough(t):
            return
        if self.follower.policy_due(self.tick_index):
            self._policy_step(t)
            if self.sm.state != State.FOLLOW:
                return
        loc = self.cfg.localization
        scale = 1.0 if self.fix_age_s(t) <= loc.fix_slow_after_s else loc.slow_amplitude_scale
        self.joint_cmd = self.follower.joint_command(t, scale)
        self._point_pan_at_marker(t)  # a feed-forward of the bend just commanded

    def _recover(self, t: float) -> None:
        """Joint bus lost: retry with backoff (reopen the port after a disconnect); once it answers, the body
        is straightened (STARTUP) before the gait starts again from ACQUIRE."""
        self.joint_cmd = np.zeros(self.gait.n_joints)  # what goes out first when the link is back
        self._point_pan_at_marker(t)
        if self._give_up_on_joints(t):
            return
        outage = self.links.joints.reconnect(t, self.joint_cmd)
        if outage is not None:
            self.sm.go(State.STARTUP, t, f"joint bus back after {outage:.2f} s: straightening before moving on")
        else:
            self._give_up_on_joints(t)

    def _hold_safe_pose(self, t: float | None = None) -> None:
        """GOAL, FAULT, SAFE (and STARTUP's straightening): joints straight, pan centred."""
        self.joint_cmd = np.zeros(self.gait.n_joints)
        self.pan_cmd_rad = 0.0

    # ------------------------------------------------------------------------------------------ following
    def _fix_fresh_enough(self, t: float) -> bool:
        """The loss-of-fix rules: an ageing fix slows the gait; a lost one stops it and searches (ACQUIRE)."""
        loc, age = self.cfg.localization, self.fix_age_s(t)
        if age > loc.fix_stop_after_s:
            self.joint_cmd = np.zeros(self.gait.n_joints)
            self.report.count("fix_lost")
            self.fix_stale = False
            self.sm.go(State.ACQUIRE, t, f"no marker fix for {age:.2f} s: stopped, searching")
            return False
        if age > loc.fix_slow_after_s and not self.fix_stale:
            self.fix_stale = True
            self.report.count("fix_stale")
            self.report.event(t, "fix_stale", f"no marker fix for {age:.2f} s: gait slowed to "
                                              f"{loc.slow_amplitude_scale:.2f} amplitude", level="info")
        elif age <= loc.fix_slow_after_s:
            self.fix_stale = False
        return True

    def _policy_step(self, t: float) -> None:
        self.stats.policy_steps += 1
        self.policy_step_ran = True  # the step's head command is φ¹ at a policy step, goal or not
        if self.follower.goal_reached(self.head_xy(t)):
            self.joint_cmd = np.zeros(self.gait.n_joints)
            self.sm.go(State.GOAL, t, f"target reached (d_e = {self.path_state.d_e_m:.3f} m)")
            self.exit_code = 0
            return
        head_yaw = self.head.yaw_rad(self.joint_cmd)  # the estimate, carried since the fix
        self.follower.act(t, self.controller, head_yaw, self.joint_cmd)

    def _point_pan_at_marker(self, t: float) -> None:
        if self.fix is not None:
            self.pan_cmd_rad = self.loc.pan_command(self.head.yaw_rad(self.joint_cmd), self.cfg.pan.limit_rad,
                                                    self.head_xy(t))

    # ------------------------------------------------------------------------------------------- stopping
    def go_safe(self, reason: str, code: int) -> None:
        t = self.clock.now()
        self._hold_safe_pose()
        self.exit_code = code
        self.sm.go(State.SAFE, t, reason)
        self._send_safe_pose()

    def _send_safe_pose(self) -> None:
        try:
            self.dev.joints.send_angles(self.joint_cmd)
            self.dev.pan.set_goal(0.0, self.cfg.pan.speed_rad_s)
        except DeviceError as exc:  # the device that failed may be the one we need: log and carry on
            self.log.error("safe_pose_not_sent", error=str(exc))

    def _fault(self, t: float, kind: str, reason: str) -> None:
        if self.sm.state in TERMINAL:
            return
        self.stats.faults[kind] = self.stats.faults.get(kind, 0) + 1
        self.sm.go(State.FAULT, t, f"{kind}: {reason}")
        self.go_safe(f"after fault: {kind}", code=1)

    def _give_up_on_joints(self, t: float) -> bool:
        reason = self.links.joints.give_up_reason(t)
        if reason is not None:
            self._fault(t, "device", reason)
        return reason is not None

    def _check_overrun(self, t: float, miss: bool, compute_s: float) -> None:
        if miss:
            self.report.count("deadline_miss")
        late_s = self.overrun.late_for_s(t, miss)
        if late_s is not None and not self.finished:
            self._fault(t, "overrun", f"every tick over its {self.tick_period_s * 1e3:.0f} ms period for "
                                      f"{late_s:.2f} s (last {compute_s * 1e3:.1f} ms)")

    # -------------------------------------------------------------------------------------------- records
    def head_xy(self, t: float) -> np.ndarray | None:
        """The daemon's best estimate of the head position at time t (None before the first fix)."""
        return self.head.xy(t)

    def fix_age_s(self, t: float) -> float:
        return self.head.age_s(t)

    def _on_transition(self, tr) -> None:
        self.rec.event({"t_s": tr.t_s, "tick": self.tick_index, "event": "state_transition",
                        "from_state": tr.old.value, "to_state": tr.new.value, "reason": tr.reason})
        if self.notifier:
            self.notifier.status(f"state={tr.new.value} ({tr.reason})")

    def _record(self, t: float, compute_s: float, miss: bool) -> None:
        fix, ps = self.fix, self.path_state
        self.rec.tick(tick_message(
            t_s=t, tick=self.tick_index, state=self.sm.state.value, frame_id=self.frame_id,
            detection_ids=self.loc.last_detection_ids(),
            fix=None if fix is None else HeadFix(fix.marker_id, fix.stamp_s, fix.yaw_rad),
            head_xy_m=self.head_xy(t), pan_cmd_rad=self.pan_cmd_rad, pan_meas_rad=self.pan_meas_rad,
            controller_kind=self.controller.name, d_p_m=None if ps is None else ps.d_p_m,
            d_e_m=None if ps is None else ps.d_e_m, phi_o_rad=self.follower.output.gait_offset_rad,
            joint_cmd_rad=self.joint_cmd.tolist(), compute_s=compute_s, period_s=self.tick_period_s,
            deadline_miss=miss, policy_step=self.policy_step_ran, new_fix=self.new_fix))

    def summary(self) -> dict:
        return daemon_summary(self)


# The handler of each state; any other state (GOAL, FAULT, SAFE) holds the safe pose.
HANDLERS = {State.STARTUP: Daemon._startup, State.ACQUIRE: Daemon._acquire, State.FOLLOW: Daemon._follow,
            State.RECOVER: Daemon._recover}

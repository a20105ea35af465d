"""The control loop, a state machine read top to bottom: the tick, the one dispatch to the current state's
handler, the handlers in the order a run meets them, then what they use. docs/loop.md has the diagram.

Each tick: newest frame handed to the localisation worker, its newest result taken → the state's handler (pan command, controller every policy
period, gait angles for this instant) → joint bus and pan axis → telemetry. A handler returns the next state
(a Go, with its reason) or None to stay; helpers answer questions and return a Go at most, never make one:
transitions happen only in `_go`. FOLLOW, GOAL, FAULT and SAFE act on the tick they are entered (states.py
ACT_ON_ENTRY), so a fault reaches the safe pose on its own tick. The device link rules (retries, heartbeat,
reconnects, the frozen-frame check) live beside the devices, in firmware_py.devices.supervision and
firmware_py.devices.frame_screen; they report through self.report. Nothing here reads the wall clock: time
comes from the injected clock, compute time from the injected perf counter (for the deadline statistics only).
"""
from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from firmware_py.compute_scale import ComputeStretch
from firmware_py.config import Config
from firmware_py.controllers.base import Controller, ControllerFault
from firmware_py.daemon.fault_report import FaultReport
from firmware_py.daemon.fix_rules import FixAge, FixRules
from firmware_py.daemon.follow import PathFollower
from firmware_py.daemon.head_track import STILL, GaitInput, HeadEstimator, HeadPrediction, PanHistory
from firmware_py.daemon.links import Devices, supervise
from firmware_py.daemon.seams import Clock, EventLog, Localizer, Notifier, TelemetrySink
from firmware_py.daemon.stages import Stage
from firmware_py.daemon.startup import ready_process, self_check, start_localisation
from firmware_py.daemon.states import ACT_ON_ENTRY, TERMINAL, Go, State, StateMachine, Transition
from firmware_py.daemon.summary import daemon_summary, tick_record
from firmware_py.daemon.timing import OverrunWatch, TickPacer, TickTimes
from firmware_py.devices.base import DeviceError
from firmware_py.localization.estimator import HeadPose, PosePrior
from firmware_py.localization.localizer import Located
from firmware_py.path_tracker import PathState

__all__ = ["HANDLERS", "Daemon", "Devices", "TickRecord"]

# The one dispatch: each state's handler, a Daemon method below in this order. Each returns the next state (a Go,
# with its reason) or None to stay; FOLLOW, GOAL, FAULT and SAFE also run on the tick they are entered.
HANDLERS: dict[State, str] = {
    State.STARTUP: "_startup",  # straighten the body (the servos have no feedback: give them time)
    State.ACQUIRE: "_acquire",  # joints straight, the pan sweeps until a marker gives a fix
    State.FOLLOW: "_follow",  # the controller every policy period, the gait every tick, the pan on the board
    State.RECOVER: "_recover",  # joint bus lost: reconnect with backoff, then STARTUP
    State.GOAL: "_goal",  # target reached: joints straight (terminal)
    State.FAULT: "_fault",  # a fault: counted, then SAFE on the same tick
    State.SAFE: "_safe",  # the safe pose, straight to the drivers (terminal)
}


@dataclass
class TickRecord:
    compute: TickTimes = field(default_factory=TickTimes)
    # the tick thread's own CPU time: what the tick costs without the time the machine gave to others (a loaded
    # machine's preemptions are in `compute`, the deadline's wall time, not here)
    compute_cpu: TickTimes = field(default_factory=TickTimes)
    deadline_misses: int = 0
    frames: int = 0
    fixes: int = 0
    policy_steps: int = 0
    faults: dict[str, int] = field(default_factory=dict)  # faults that stopped the robot, by kind
    located: int = 0  # localisation results taken (a frame the worker dropped as stale never gives one)
    pose_age: TickTimes = field(default_factory=TickTimes)  # exposure → the tick that takes its result, ms
    localisation: TickTimes = field(default_factory=TickTimes)  # each result's own compute (detect + pose), ms


class Daemon:
    def __init__(self, cfg: Config, devices: Devices, controller: Controller, localizer: Localizer, clock: Clock,
                 recorder: TelemetrySink, log: EventLog, notifier: Notifier | None = None,
                 perf_counter: Callable[[], float] = time.perf_counter, compute_scale: float = 1.0):
        """`compute_scale` K: each stage of the tick stretched to K× its own compute (firmware_py/compute_scale.py,
        `sim_harness run --compute-scale`), to stand for a slower computer; 1 on the robot."""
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
        self.head, self.pan_history = HeadEstimator(yaw_filter=cfg.localization.gyro_filter), PanHistory()
        self.use_gyro = cfg.localization.gyro_filter != "off"
        self.gait_cmd: GaitInput = STILL  # what the gait commands on this tick (the head estimator's input)
        self.joint_cmd, self.pan_cmd_rad = np.zeros(self.gait.n_joints), 0.0
        self.pan_meas_rad: float | None = None
        self.fix_rules = FixRules(cfg.localization, self.report)
        self.stop_requested: str | None = None
        self.fault_kind = ""  # of the fault FAULT is handling
        self.frame_id: int | None = None
        self.located: Located | None = None  # the localisation result taken on this tick
        self.new_fix = self.policy_step_ran = False  # on this tick, for /tick
        self.exit_code = 0
        self.stretch = ComputeStretch(compute_scale)  # marked at every stage boundary of a tick
        self.stage = Stage.STARTUP  # where the loop is: an unexpected exception reports it

    # ------------------------------------------------------------------------------------------ lifecycle
    def open(self) -> None:
        """Connect every device and self-check; STARTUP then straightens the body in the loop."""
        self.sm.since_s = self.clock.now()
        self_check(self.dev, self.log)
        start_localisation(self.loc, self.log)  # warmed up before the first tick's deadline counts
        ready_process(self.cfg, self.log)
        if self.notifier:
            self.notifier.ready()
            self.notifier.status(f"state={self.sm.state.value}")

    def run(self, max_duration_s: float | None = None) -> int:
        """Real-time mode: tick at the configured rate until a terminal state, a stop request or the limit."""
        t_start = self.clock.now()
        pacer = TickPacer(self.tick_period_s, self.clock.now, self.clock.sleep_until,
                          spin_s=self.cfg.rates.tick_spin_ms * 1e-3)
        pacer.start()
        while not self.finished:
            if max_duration_s is not None and self.clock.now() - t_start >= max_duration_s:
                self.go_safe("run duration reached", code=0)
                break
            self.tick()
            self.stage = Stage.RUN
            pacer.wait()
        return self.exit_code

    def request_stop(self, reason: str) -> None:
        """Called from a signal handler: the loop goes to SAFE at its next tick."""
        self.stop_requested = reason

    def go_safe(self, reason: str, code: int) -> None:
        """Stop from outside the loop (the run's time limit, the harness's, a start-up failure)."""
        self._go(self.clock.now(), Go.to_safe(reason, code))

    def fail(self, exc: BaseException) -> int:
        """An exception outside the tick (start-up, the loop's pacing, the CLI around it): handled as in a tick,
        so the robot is left in the safe pose. Returns the exit code."""
        self._stop_on_exception(self.clock.now(), exc)
        return self.exit_code

    @property
    def finished(self) -> bool:
        return self.sm.state in TERMINAL

    @property
    def stage(self) -> Stage:
        return self._stage

    @stage.setter
    def stage(self, stage: Stage) -> None:
        """Entering a stage ends the one before: under a compute scale, that one is stretched now."""
        self._stage = stage
        self.stretch.mark()

    # --------------------------------------------------------------------------------------------- the tick
    def tick(self) -> State:
        t, p0, c0 = self.clock.now(), self.perf(), time.thread_time()
        self.tick_index += 1
        self.new_fix = self.policy_step_ran = False
        self.stretch.start()
        self._guarded(t, lambda: self._step(t))
        self.stretch.stop()
        compute_s = self.perf() - p0
        miss = compute_s > self.tick_period_s
        self.stats.compute.add(compute_s * 1e3)
        self.stats.compute_cpu.add((time.thread_time() - c0) * 1e3)
        self.stats.deadline_misses += miss
        self._guarded(t, lambda: self._go(t, self._overrun(t, miss, compute_s)))
        self._guarded(t, lambda: self._record(t, compute_s, miss))
        return self.sm.state

    def _step(self, t: float) -> None:
        if self.stop_requested:
            self._go(t, Go.to_safe(self.stop_requested, 0))
            return
        self._sense(t)
        self.gait_cmd = STILL  # joints straight, unless FOLLOW's gait says otherwise
        self._go(t, self._dispatch(t))
        self.head.command(t, self.gait_cmd)
        if self.sm.state is not State.SAFE:  # SAFE sent its pose to the drivers itself
            self._go(t, self._actuate(t))

    def _dispatch(self, t: float) -> Go | None:
        """The current state's handler (HANDLERS), which returns the next state or None to stay."""
        self.stage = Stage.STATE
        return getattr(self, HANDLERS[self.sm.state])(t)

    def _go(self, t: float, go: Go | None) -> None:
        """The only place transitions happen. A state that acts on entry runs its handler at once (and that
        even when recording the transition raised: the safe pose must not wait for the recorder)."""
        while go is not None and self.sm.state not in TERMINAL:
            self.fault_kind = go.fault or self.fault_kind
            self.exit_code = self.exit_code if go.exit_code is None else go.exit_code
            entering = go.state
            try:
                self.sm.go(entering, t, go.reason)  # logs and records it
            finally:
                go = self._dispatch(t) if self.sm.state is entering and entering in ACT_ON_ENTRY else None

    # ------------------------------------------------------------------------------- one handler per state
    def _startup(self, t: float) -> Go | None:
        # Hobby servos have no position feedback: command straight and give them time to get there slowly.
        self.joint_cmd, self.pan_cmd_rad = np.zeros(self.gait.n_joints), self.loc.pan.centre()
        if self.follower.started:  # straightening after a reconnect: keep the camera on the marker meanwhile
            self._point_pan_at_marker(t)
        if self.sm.time_in_state(t) < self.cfg.startup.straighten_time_s:
            return None
        return Go(State.ACQUIRE, "body straight again" if self.follower.started else "self-check passed, body straight")

    def _acquire(self, t: float) -> Go | None:
        self.joint_cmd = np.zeros(self.gait.n_joints)
        if self.fix is not None and self.head.age_s(t) <= self.cfg.localization.fix_slow_after_s:
            self.follower.start(t, self.tick_index, np.array([self.fix.x_m, self.fix.y_m]), self.controller)
            return Go(State.FOLLOW, f"marker {self.loc.pan.followed_id} in view")  # its first policy step: now
        if self.sm.time_in_state(t) > self.cfg.startup.acquire_timeout_s:
            return Go.to_safe(f"no marker found within {self.cfg.startup.acquire_timeout_s} s", 3)
        self.stage = Stage.PAN_AIM  # the sweep, from where the pan was last sent
        self.pan_cmd_rad = self.loc.pan.sweep(self.sm.time_in_state(t), self.cfg.pan.acquire_sweep_rad_s)
        return None

    def _follow(self, t: float) -> Go | None:
        """FOLLOW, in the sub-mode the fix's age gives (fix_rules.FixAge): FRESH, the pan on the board; AGEING,
        the gait slowed and the pan looking where the boards should be (PanAim.look); LOST, stop and search."""
        age_s = self.head.age_s(t)
        fix_age = self.fix_rules.judge(t, age_s)
        if fix_age is FixAge.LOST:
            self.joint_cmd = np.zeros(self.gait.n_joints)
            return Go(State.ACQUIRE, f"no marker fix for {age_s:.2f} s: stopped, searching")
        if self.follower.policy_due(self.tick_index):
            reached = self._policy_step(t)
            if reached is not None:
                return reached
        self.stage = Stage.GAIT
        scale = self.fix_rules.amplitude_scale(age_s)
        self.joint_cmd = self.follower.joint_command(t, scale)
        self.gait_cmd = self.follower.gait_input(t, scale)
        if fix_age is FixAge.AGEING:
            self._look_for_boards(t)
        else:
            self._point_pan_at_marker(t)  # a feed-forward of the bend just commanded
        return None

    def _recover(self, t: float) -> Go | None:
        """Joint bus lost: retry with backoff (reopen the port after a disconnect); once it answers, the body
        is straightened (STARTUP) before the gait starts again from ACQUIRE."""
        self.joint_cmd = np.zeros(self.gait.n_joints)  # what goes out first when the link is back
        self._point_pan_at_marker(t)
        given_up = self._joints_given_up(t)
        if given_up is not None:
            return given_up
        outage_s = self.links.joints.reconnect(t, self.joint_cmd)
        if outage_s is None:
            return self._joints_given_up(t)
        return Go(State.STARTUP, f"joint bus back after {outage_s:.2f} s: straightening before moving on")

    def _goal(self, t: float) -> None:
        """Target reached: the gait stops, the joints go straight; the pan keeps its last aim. Terminal."""
        self.joint_cmd = np.zeros(self.gait.n_joints)

    def _fault(self, t: float) -> Go:
        """A fault stopped the robot: count it, and SAFE (its safe pose) on this same tick."""
        self.stats.faults[self.fault_kind] = self.stats.faults.get(self.fault_kind, 0) + 1
        return Go.to_safe(f"after fault: {self.fault_kind}", 1)

    def _safe(self, t: float) -> None:
        """Gait stopped, joints straight, pan centred: sent on entry straight to the drivers. Terminal. (0, not
        the pan owner's centre(): this is also the last resort, which calls as little as it can.)"""
        self.joint_cmd, self.pan_cmd_rad = np.zeros(self.gait.n_joints), 0.0
        self.dev.send_safe_pose(self.gait.n_joints, self.cfg.pan.speed_rad_s, self.log)

    # ----------------------------------------------------------------------- what the handlers work with
    def _sense(self, t: float) -> None:
        """The newest frame (never waiting: the loop owns the time) and the pan angle; the frame goes to the
        localisation worker, and the newest result it finished comes back (never waiting for it either)."""
        self.stage = Stage.FRAME_READ
        frame = self.links.frames.screen(t, self.dev.camera.read_latest(0.0))
        self.stage = Stage.PAN_READ
        self.pan_meas_rad = self.pan_history.add_reading(t, self.links.pan.read_angle(t), self.pan_cmd_rad)
        self.head.advance(t, self.dev.camera.read_gyro() if self.use_gyro else (), self.pan_history.at)
        self.frame_id = frame.frame_id if frame is not None else None
        self.stats.frames += frame is not None
        self.stage = Stage.LOCALISATION
        # the pan when the frame was exposed; the prediction then (the solver's yaw prior, the fix gate)
        located = self.loc.exchange(frame, None if frame is None else self.pan_history.at(frame.stamp_s),
                                    None if frame is None else self._prior_at(frame.stamp_s))
        self.located = located
        if located is not None:
            self._take(t, located)

    def _take(self, t: float, located: Located) -> None:
        """A localisation result: its age and cost counted, the frame to the recorder, the fix to the estimate
        of the head, which carries it to now (its age drives the loss-of-fix rules)."""
        self.stats.located += 1
        self.stats.pose_age.add((t - located.frame.stamp_s) * 1e3)
        self.stats.localisation.add(located.compute_s * 1e3)
        self.stage = Stage.TELEMETRY
        self.rec.frame(located.frame, located.detections, located.fix)  # references: encoded off the tick
        if located.fix is not None:
            self.stats.fixes += 1
            self.new_fix = True
            self.head.add_fix(located.fix)

    def _prior_at(self, stamp_s: float) -> PosePrior | None:
        pose = self.head.pose_at(stamp_s)
        return None if pose is None else PosePrior(pose.x_m, pose.y_m, pose.yaw_rad, pose.sigma_xy_m, pose.sigma_yaw_rad)

    def _policy_step(self, t: float) -> Go | None:
        """The path task moved on to the head; GOAL if the target is reached, else the controller's step."""
        self.stats.policy_steps += 1
        self.policy_step_ran = True  # the step's head command is φ¹ at a policy step, goal or not
        here = self.head_xy(t)
        ps = self.follower.advance(here)
        if self.follower.goal_reached(here):
            return Go(State.GOAL, f"target reached (d_e = {ps.d_e_m:.3f} m)", exit_code=0)
        head_yaw = self.head.pose_at(t).yaw_rad  # the estimate, carried since the fix
        self.stage = Stage.CONTROLLER
        self.follower.act(t, self.controller, head_yaw, self.joint_cmd)
        return None

    def _point_pan_at_marker(self, t: float) -> None:
        """The pan's owner decides, from the head estimate now and what the camera last saw."""
        self.stage = Stage.PAN_AIM
        pose = self.head.pose_at(t)
        if pose is not None:
            self.pan_cmd_rad = self.loc.pan.command(t, pose.yaw_rad, pose.xy, self.loc.last_detection_ids(),
                                                    self.fix.marker_ids)

    def _look_for_boards(self, t: float) -> None:
        """A stale fix: the pan sweeps around the boards' predicted bearings, within the prediction's σ."""
        self.stage = Stage.PAN_AIM
        pose = self.head.pose_at(t)
        self.pan_cmd_rad = self.loc.pan.look(t, pose.yaw_rad, pose.xy, pose.sigma_xy_m, pose.sigma_yaw_rad)

    def _actuate(self, t: float) -> Go | None:
        """This tick's joint targets (the servos hold their last pulse while the bus is lost) and pan goal;
        RECOVER for a joint bus lost, FAULT for a device given up on."""
        lost = None
        self.stage = Stage.JOINT_SEND
        if self.sm.state is not State.RECOVER and not self.links.joints.send(t, self.joint_cmd):
            lost = self._joints_given_up(t) or Go(State.RECOVER, f"joint bus lost ({self.links.joints.health.last_error})")
            if lost.state is State.FAULT:
                return lost
        self.stage = Stage.PAN_SEND
        self.links.pan.set_goal(t, self.pan_cmd_rad, self.cfg.pan.speed_rad_s)
        reason = self.links.pan.give_up_reason(t)
        return Go.to_fault("device", reason) if reason is not None else lost

    def _joints_given_up(self, t: float) -> Go | None:
        reason = self.links.joints.give_up_reason(t)
        return None if reason is None else Go.to_fault("device", reason)

    def _overrun(self, t: float, miss: bool, compute_s: float) -> Go | None:
        if miss:
            self.report.count("deadline_miss")
        reason = self.overrun.fault_reason(t, miss, compute_s, self.tick_period_s)
        return None if reason is None else Go.to_fault("overrun", reason)

    # -------------------------------------------------------------------------- the last line of defence
    def _guarded(self, t: float, work: Callable[[], None]) -> None:
        """A device error and a bad controller output are faults of their kind; any other exception is a bug:
        an `internal` fault, its stage and traceback in the event log. Either way the robot goes to the safe
        pose on this tick; if that path itself raises, _last_resort still does."""
        try:
            work()
        except Exception as exc:  # noqa: BLE001 - this is the one place that catches everything
            self._stop_on_exception(t, exc)

    def _stop_on_exception(self, t: float, exc: BaseException) -> None:
        try:
            if isinstance(exc, DeviceError):
                self._go(t, Go.to_fault("device", f"{type(exc).__name__}: {exc}"))
            elif isinstance(exc, ControllerFault):
                self.report.count("controller_output")
                self._go(t, Go.to_fault("controller", str(exc)))
            else:
                self._go(t, Go.to_fault("internal", self.report.internal(t, self.stage.value, exc)))
        except Exception as fault_exc:  # noqa: BLE001 - the fault path failed: stop with nothing fancy
            self._last_resort(t, exc, fault_exc)

    def _last_resort(self, t: float, exc: BaseException, fault_exc: Exception) -> None:
        """The fault path raised too (a broken recorder, say): the safe pose straight to the drivers and SAFE,
        without the bookkeeping that just failed. The process then closes the ports and exits 1."""
        self.stats.faults.setdefault("internal", 1)  # (FAULT may have counted it before the path broke)
        self.exit_code = 1
        self._safe(t)
        self.sm.halt(t, f"internal: {type(exc).__name__}: {exc}; then in the fault path "
                        f"{type(fault_exc).__name__}: {fault_exc}")

    # -------------------------------------------------------------------------------------------- records
    @property
    def fix(self) -> HeadPose | None:
        """The newest head pose from a marker (None before the first)."""
        return self.head.fix

    @property
    def path_state(self) -> PathState | None:
        """Where the head is along the path at the last policy step (None before the first)."""
        return self.follower.path_state

    def head_xy(self, t: float) -> np.ndarray | None:
        """The daemon's best estimate of the head position at time t (None before the first fix)."""
        pose = self.head.pose_at(t)
        return None if pose is None else pose.xy

    def head_pose(self, t: float) -> HeadPrediction | None:
        """The daemon's best estimate of the head at time t, its age and σ (None before the first fix)."""
        return self.head.pose_at(t)

    def _on_transition(self, tr: Transition) -> None:
        self.rec.event({"t_s": tr.t_s, "tick": self.tick_index, "event": "state_transition",
                        "from_state": tr.old.value, "to_state": tr.new.value, "reason": tr.reason})
        if self.notifier:
            self.notifier.status(f"state={tr.new.value} ({tr.reason})")

    def _record(self, t: float, compute_s: float, miss: bool) -> None:
        self.stage = Stage.TELEMETRY
        self.rec.tick(tick_record(self, t, compute_s, miss))
        if self.notifier and not miss:
            self.notifier.maybe_watchdog(t)  # only a healthy loop keeps systemd's watchdog fed

    def summary(self) -> dict:
        return daemon_summary(self)

"""The control loop. Each tick: newest frame → markers → head pose → pan command → controller (every policy
period) → gait angles for this instant → joint bus → telemetry. Nothing here reads the wall clock: time comes
from the injected clock, compute time from the injected perf counter (for the deadline statistics only)."""
from __future__ import annotations

import gc
import math
import time
import zlib
from dataclasses import dataclass, field

import numpy as np

from firmware_py.config import Config
from firmware_py.controllers.base import ControlInput, Controller, ControllerFault, ControlOutput
from firmware_py.daemon.recovery import DeviceHealth, FaultLog
from firmware_py.daemon.head_track import HeadTrack, PanHistory
from firmware_py.daemon.memory import lock_memory
from firmware_py.daemon.timing import TickPacer, TickTimes
from firmware_py.daemon.states import TERMINAL, State, StateMachine
from firmware_py.devices.base import (
    Camera,
    DeviceDisconnected,
    DeviceError,
    DeviceNotFound,
    DeviceNotOpen,
    DeviceTimeout,
    JointBus,
    PanAxis,
    ProtocolError,
    ServoStatusError,
)
from firmware_py.devices.maestro.protocol import decode_errors
from firmware_py.gait import mean_link_yaw, start_ramp
from firmware_py.observation import build_observation, tangent_ahead
from firmware_py.paths import PathState, PathTracker, parse_path

# Failures the loop rides out with retries (each device has its own time limit); anything else is a fault.
TRANSIENT = (DeviceTimeout, ProtocolError, DeviceDisconnected, DeviceNotOpen, DeviceNotFound)
# AX-12A status bits that stop the robot at once: the servo is cooking or the battery is failing.
PAN_FATAL_FLAGS = ("overheating", "input_voltage")
HEARTBEAT_MISSES = 2  # Get Errors unanswered in a row before the joint bus counts as lost
FROZEN_SUBSAMPLE = 8  # every 8th row and column of a frame go into its signature (14 kB at 640×480)


@dataclass
class Devices:
    camera: Camera
    pan: PanAxis
    joints: JointBus

    def open_all(self) -> None:
        self.camera.open()
        self.pan.open()
        self.joints.open()

    def close_all(self) -> None:
        for dev in (self.camera, self.pan, self.joints):
            try:
                dev.close()
            except Exception:  # closing is best effort: we are already on the way out
                pass


def body_bend_rad(joint_cmd_rad: np.ndarray) -> float:
    """θ_head − θ̄ for these joint angles: how far the head points from the body's mean heading."""
    return -mean_link_yaw(0.0, joint_cmd_rad)


@dataclass
class TickRecord:
    compute: TickTimes = field(default_factory=TickTimes)
    deadline_misses: int = 0
    frames: int = 0
    fixes: int = 0
    policy_steps: int = 0
    faults: dict = field(default_factory=dict)  # faults that stopped the robot, by kind
    frozen_frames: int = 0


class Daemon:
    def __init__(self, cfg: Config, devices: Devices, controller: Controller, localizer, clock,
                 recorder, log, notifier=None, perf_counter=time.perf_counter):
        self.cfg, self.dev, self.controller, self.loc = cfg, devices, controller, localizer
        self.clock, self.rec, self.log, self.notifier, self.perf = clock, recorder, log, notifier, perf_counter
        self.gait = cfg.gait_params
        self.tick_period_s = 1.0 / cfg.rates.tick_hz
        self.ticks_per_policy = cfg.ticks_per_policy_step
        self.tracker = PathTracker(parse_path(cfg.task.path), cfg.task.target_distance_m)
        self.sm = StateMachine(log, on_change=self._on_transition)
        self.stats = TickRecord()
        self.tick_index = 0
        self.joint_cmd = np.zeros(self.gait.n_joints)
        self.pan_cmd_rad = 0.0
        self.fix = None  # the newest head pose from a marker
        self.track = HeadTrack()  # ... carried forward to the present between fixes
        self.pan_history = PanHistory()
        self.mean_yaw_at_fix = 0.0
        self.output = ControlOutput(gait_offset_rad=0.0)
        self.path_state: PathState | None = None
        self.follow_t0_s = 0.0
        self.follow_tick0 = 0
        self.tracker_started = False
        self.stop_requested: str | None = None
        self.frame_id: int | None = None
        self.pan_meas_rad: float | None = None
        self.exit_code = 0
        rc = cfg.recovery
        self.pan_health = DeviceHealth("pan", rc.retry_backoff_min_s, rc.retry_backoff_max_s, rc.pan_fault_after_s)
        self.joint_health = DeviceHealth("joints", rc.retry_backoff_min_s, rc.retry_backoff_max_s,
                                         rc.joint_bus_fault_after_s)
        self.fault_log = FaultLog()
        self._pan_torque_lost = False  # an overload alarm switched the pan torque off: switch it on again
        self._heartbeat_sent_s: float | None = None  # Get Errors sent, reply not yet collected
        self._heartbeat_misses = 0  # unanswered in a row
        self._next_heartbeat_s = 0.0
        self._frame_signature: int | None = None
        self._last_frame_s = 0.0
        self._frame_late = False  # the current gap between frames has been counted
        self._frozen_since_s: float | None = None
        self._overrun_since_s: float | None = None
        self._fix_stale = False
        self.policy_step_ran = False  # this tick: controller.act ran (recorded in /tick for the analysis)
        self.new_fix = False  # this tick: loc.update returned a new fix

    # ------------------------------------------------------------------------------------------ lifecycle
    def open(self) -> None:
        """Connect every device and self-check; STARTUP then straightens the body in the loop."""
        t = self.clock.now()
        self.sm.since_s = t
        self.dev.open_all()
        self.dev.pan.torque(True)
        errors = self.dev.joints.get_errors()
        if errors:
            self.log.warning("joint_bus_errors_at_startup", error_bits=errors)
        status = self.dev.pan.read_status()
        self.log.info("self_check", pan_angle_rad=status.angle_rad, pan_voltage_v=status.voltage_v,
                      pan_temperature_c=status.temperature_c, joint_bus_errors=errors)
        # Everything built so far lives for the whole run: move it out of the cyclic collector's reach. A full
        # collection walks every tracked object — measured 19 ms in the harness's process (71k objects),
        # 0.3 ms once they are frozen — and would land inside a tick whenever Python decides to run one.
        gc.collect()
        gc.freeze()
        if self.cfg.rates.lock_memory:
            why_not = lock_memory()
            if why_not:
                self.log.warning("memory_not_locked", reason=why_not)
            else:
                self.log.info("memory_locked")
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

    # --------------------------------------------------------------------------------------------- ticking
    def tick(self) -> State:
        t = self.clock.now()
        p0 = self.perf()
        self.tick_index += 1
        self.policy_step_ran = self.new_fix = False
        try:
            if self.stop_requested:
                self.go_safe(self.stop_requested, code=0)
            else:
                self._step(t)
        except DeviceError as exc:
            self._fault(t, "device", f"{type(exc).__name__}: {exc}")
        except ControllerFault as exc:
            self.fault_log.note("controller_output", t)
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
        frame = self._screen_frame(t, self.dev.camera.read_latest(0.0))  # never wait: the loop owns the time
        pan_now = self._pan_call(t, self.dev.pan.read_angle)
        if pan_now is not None:
            self.pan_meas_rad = pan_now
        elif self.pan_meas_rad is None:  # no reading yet: the pan holds the goal last sent
            self.pan_meas_rad = self.pan_cmd_rad
        pan_now = self.pan_meas_rad
        self.pan_history.add(t, pan_now)
        self.frame_id = frame.frame_id if frame is not None else None
        if frame is not None:
            self.stats.frames += 1
            fix = self.loc.update(frame, self.pan_history.at(frame.stamp_s))  # the pan when it was exposed
            if fix is not None:
                self.new_fix = True
                self.stats.fixes += 1
                self.fix = fix
                self.track.update(fix.x_m, fix.y_m, fix.stamp_s)
                self.mean_yaw_at_fix = fix.yaw_rad - body_bend_rad(self.joint_cmd)
        state = self.sm.state
        if state == State.STARTUP:
            self._startup(t)
        elif state == State.ACQUIRE:
            self._acquire(t)
        elif state == State.FOLLOW:
            self._follow(t)
        elif state == State.RECOVER:
            self._recover(t)
        else:
            self._hold_safe_pose()
        if self.sm.state == State.SAFE:
            return  # go_safe has sent the safe pose
        if self.sm.state != State.RECOVER:
            self._send_joints(t)
            if self.sm.state == State.SAFE:
                return
        self._pan_call(t, self.dev.pan.set_goal, self.pan_cmd_rad, self.cfg.pan.speed_rad_s)
        if not self.pan_health.ok and self.pan_health.expired(t):
            h = self.pan_health
            self._fault(t, "device", f"pan axis failing for {h.down_for_s(t):.2f} s "
                                     f"(limit recovery.pan_fault_after_s = {h.fault_after_s} s): {h.last_error}")

    # ------------------------------------------------------------------------------------- device faults
    def _event(self, t: float, event: str, reason: str, level: str = "warning", **detail) -> None:
        msg = {"t_s": t, "tick": self.tick_index, "event": event, "state": self.sm.state.value, "reason": reason,
               **detail}
        report = getattr(self.rec, "fault", None)  # /fault topic; a bare recorder without it just logs
        if report is not None:
            report(msg)
        getattr(self.log, level)(event, reason=reason, t_s=round(t, 4), **detail)

    def _note(self, t: float, kind: str, reason: str, **detail) -> None:
        """Count a fault condition; report it (event + log line) at most once a second per kind."""
        n = self.fault_log.note(kind, t)
        if n is not None:
            self._event(t, "fault_seen", reason, kind=kind, count_since_last_report=n, **detail)

    def _screen_frame(self, t: float, frame):
        """A frame bit-identical to the previous one is a frozen camera, not a new view: it is dropped here,
        so the fix ages and the loss-of-fix rules apply (a live sensor's noise never repeats a frame).
        A gap of more than 1.5 frame periods is counted as a late (dropped) frame."""
        if frame is None:
            gap_s = t - self._last_frame_s
            if gap_s > 1.5 / self.cfg.devices.camera.fps and not self._frame_late:
                self._frame_late = True
                self.fault_log.seen["camera_frame_late"] += 1
            return None
        self._last_frame_s, self._frame_late = t, False
        if not self.cfg.recovery.frozen_camera_detect:
            return frame
        sig = zlib.crc32(frame.image[::FROZEN_SUBSAMPLE, ::FROZEN_SUBSAMPLE].tobytes())
        if sig == self._frame_signature:
            self.stats.frozen_frames += 1
            if self._frozen_since_s is None:
                self._frozen_since_s = t
            self._note(t, "camera_frozen", f"frame {frame.frame_id} identical to the previous one: ignored",
                       frame_id=frame.frame_id)
            return None
        if self._frozen_since_s is not None:
            self._event(t, "fault_cleared", f"camera delivers new images again after "
                                            f"{t - self._frozen_since_s:.2f} s frozen", level="info",
                        kind="camera_frozen")
            self._frozen_since_s = None
        self._frame_signature = sig
        return frame

    def _pan_call(self, t: float, fn, *args):
        """One pan-axis transaction, ridden out on a transient failure: the loop carries on with the last
        measured angle and tries again with backoff (None = failed or skipped). Overheating and voltage
        error bits stop the robot at once (ServoStatusError propagates to the tick's fault handler)."""
        h = self.pan_health
        if not h.due(t):
            return None
        try:
            if not h.ok:
                h.retries += 1
                if h.needs_reopen:
                    self.dev.pan.close()
                    self.dev.pan.open()  # PING, model check, configuration
                    self._pan_torque_lost = True  # a servo power-cycled meanwhile would come back limp
                if self._pan_torque_lost:
                    self.dev.pan.torque(True)
                    self._pan_torque_lost = False
            out = fn(*args)
        except ServoStatusError as exc:
            fatal = [f for f in exc.flags if f in PAN_FATAL_FLAGS]
            for flag in exc.flags or ("unknown",):
                self.fault_log.seen[f"pan_{flag}"] += 1
            if fatal:
                raise
            if "overload" in exc.flags:
                self._pan_torque_lost = True  # the servo's alarm shutdown has switched its torque off
            self._pan_failed(t, exc)
            return None
        except TRANSIENT as exc:
            self.fault_log.seen[_kind("pan", exc)] += 1
            self._pan_failed(t, exc, reopen=isinstance(exc, (DeviceDisconnected, DeviceNotOpen, DeviceNotFound)))
            return None
        outage = h.recovered(t)
        if outage is not None:
            self._event(t, "device_recovered", f"pan axis answers again after {outage:.2f} s", level="info",
                        device="pan", outage_s=outage, retries=h.retries)
        return out

    def _pan_failed(self, t: float, exc: Exception, reopen: bool = False) -> None:
        h = self.pan_health
        err = f"{type(exc).__name__}: {exc}"
        if h.failed(t, err, reopen=reopen):
            self._event(t, "device_fault", f"pan axis: {err}; holding its last goal, retrying",
                        device="pan", error=err, retry_in_s=h.backoff_s, fault_after_s=h.fault_after_s)

    def _send_joints(self, t: float) -> None:
        """This tick's joint targets, and the link heartbeat. The Maestro never answers a write, so a dead
        radio link shows only as a Get Errors left unanswered: one is sent every joint_heartbeat_s and its
        reply collected on a later tick (no blocking round trip in a normal tick)."""
        joints = self.dev.joints
        try:
            joints.send_angles(self.joint_cmd)
            if not hasattr(joints, "request_errors"):  # a bus without split queries: a blocking round trip
                if t + 1e-9 >= self._next_heartbeat_s:
                    self._next_heartbeat_s = t + self.cfg.recovery.joint_heartbeat_s
                    self._joint_error_bits(t, joints.get_errors())
                return
            if self._heartbeat_sent_s is not None:
                bits = joints.poll_errors()
                if bits is not None:
                    self._heartbeat_sent_s, self._heartbeat_misses = None, 0
                    self._joint_error_bits(t, bits)
                elif t - self._heartbeat_sent_s > self.cfg.devices.joints.timeout_s + 1e-9:
                    # One lost query (a corrupted byte is enough) is not a lost link: ask again at once, and
                    # call the link lost only when HEARTBEAT_MISSES queries in a row go unanswered.
                    self._heartbeat_sent_s = None
                    self._heartbeat_misses += 1
                    self.fault_log.seen["joint_bus_heartbeat_missed"] += 1
                    if self._heartbeat_misses >= HEARTBEAT_MISSES:
                        raise DeviceTimeout(f"{getattr(joints, 'name', 'joint bus')}: {self._heartbeat_misses} "
                                            f"Get Errors in a row unanswered within "
                                            f"{self.cfg.devices.joints.timeout_s * 1e3:.0f} ms")
                    self._next_heartbeat_s = t
            if self._heartbeat_sent_s is None and t + 1e-9 >= self._next_heartbeat_s:
                self._next_heartbeat_s = t + self.cfg.recovery.joint_heartbeat_s
                joints.request_errors()
                self._heartbeat_sent_s = t
        except TRANSIENT as exc:
            self._joints_lost(t, exc)

    def _joint_error_bits(self, t: float, bits: int) -> None:
        """Errors the Maestro latched since the last read: a rejected (CRC) or garbled frame means the servos
        held their previous target for one servo frame; counted per flag, reported, and ridden out."""
        if bits:
            flags = decode_errors(bits) or (f"0x{bits:04x}",)
            for flag in flags[1:]:
                self.fault_log.seen[f"joint_bus_{flag}"] += 1
            self._note(t, f"joint_bus_{flags[0]}", f"Maestro error register 0x{bits:04x} ({', '.join(flags)}): "
                                                   "frames rejected, the servos held their previous targets",
                       error_bits=bits)

    def _joints_lost(self, t: float, exc: Exception) -> None:
        h = self.joint_health
        err = f"{type(exc).__name__}: {exc}"
        self.fault_log.seen[_kind("joint_bus", exc)] += 1
        self._heartbeat_sent_s, self._heartbeat_misses = None, 0
        reopen = isinstance(exc, (DeviceDisconnected, DeviceNotOpen, DeviceNotFound))
        if h.failed(t, err, reopen=reopen):
            self._event(t, "device_fault", f"joint bus: {err}; the servos hold their last pulse, reconnecting",
                        device="joints", error=err, retry_in_s=h.backoff_s, fault_after_s=h.fault_after_s)
            self.sm.go(State.RECOVER, t, f"joint bus lost ({err})")
        self._joints_give_up_if_expired(t)

    def _joints_give_up_if_expired(self, t: float) -> bool:
        h = self.joint_health
        if not h.expired(t):
            return False
        self._fault(t, "device", f"joint bus lost for {h.down_for_s(t):.2f} s "
                                 f"(limit recovery.joint_bus_fault_after_s = {h.fault_after_s} s): {h.last_error}")
        return True

    def _recover(self, t: float) -> None:
        """Joint bus lost: retry with backoff (reopen the port after a disconnect); once it answers, the body
        is straightened (STARTUP) before the gait starts again from ACQUIRE."""
        self.joint_cmd = np.zeros(self.gait.n_joints)  # what goes out first when the link is back
        self._point_pan_at_marker(t)
        h = self.joint_health
        if self._joints_give_up_if_expired(t) or not h.due(t):
            return
        h.retries += 1
        joints = self.dev.joints
        try:
            if h.needs_reopen:
                joints.close()
                joints.open()  # reads the error register: a presence check
            joints.send_angles(self.joint_cmd)
            self._joint_error_bits(t, joints.get_errors())
        except TRANSIENT as exc:
            self._joints_lost(t, exc)
            return
        outage = h.recovered(t)
        self._next_heartbeat_s = t + self.cfg.recovery.joint_heartbeat_s
        self._event(t, "device_recovered", f"joint bus answers again after {outage:.2f} s", level="info",
                    device="joints", outage_s=outage, retries=h.retries, reopened=True)
        self.sm.go(State.STARTUP, t, f"joint bus back after {outage:.2f} s: straightening before moving on")

    def _check_overrun(self, t: float, miss: bool, compute_s: float) -> None:
        """Single late ticks are ridden out (counted); a loop that is late on every tick for
        overrun_fault_after_s cannot keep the servo stream and stops safely (before systemd's watchdog)."""
        if not miss:
            self._overrun_since_s = None
            return
        self.fault_log.seen["deadline_miss"] += 1
        if self._overrun_since_s is None:
            self._overrun_since_s = t
        late_s = t - self._overrun_since_s
        if late_s + 1e-9 >= self.cfg.recovery.overrun_fault_after_s and not self.finished:
            self._fault(t, "overrun", f"every tick over its {self.tick_period_s * 1e3:.0f} ms period for "
                                      f"{late_s:.2f} s (last {compute_s * 1e3:.1f} ms)")

    def fix_age_s(self, t: float) -> float:
        return math.inf if self.fix is None else t - self.fix.stamp_s

    def _startup(self, t: float) -> None:
        # Hobby servos have no position feedback: command straight and give them time to get there slowly.
        self._hold_safe_pose()
        if self.tracker_started:  # straightening after a reconnect: keep the camera on the marker meanwhile
            self._point_pan_at_marker(t)
        if self.sm.time_in_state(t) >= self.cfg.startup.straighten_time_s:
            self.sm.go(State.ACQUIRE, t, "self-check passed, body straight" if not self.tracker_started
                       else "body straight again")

    def _point_pan_at_marker(self, t: float) -> None:
        if self.fix is not None:
            head_yaw = self.mean_yaw_at_fix + body_bend_rad(self.joint_cmd)
            self.pan_cmd_rad = self.loc.pan_command(head_yaw, self.cfg.pan.limit_rad, self.head_xy(t))

    def _acquire(self, t: float) -> None:
        self.joint_cmd = np.zeros(self.gait.n_joints)
        if self.fix_age_s(t) <= self.cfg.localization.fix_slow_after_s:
            self._start_follow(t)
            self._follow(t)  # the first policy step happens on this tick
            return
        if self.sm.time_in_state(t) > self.cfg.startup.acquire_timeout_s:
            self.go_safe(f"no marker found within {self.cfg.startup.acquire_timeout_s} s", code=3)
            return
        self.pan_cmd_rad = self.loc.sweep_pan(self.sm.time_in_state(t), self.cfg.pan.limit_rad,
                                              self.cfg.pan.acquire_sweep_rad_s)

    def _start_follow(self, t: float) -> None:
        if not self.tracker_started:  # the task starts where the robot first knows where it is
            self.tracker.reset(np.array([self.fix.x_m, self.fix.y_m]))
            self.tracker_started = True
        self.controller.reset()
        self.follow_t0_s, self.follow_tick0 = t, self.tick_index
        self.sm.go(State.FOLLOW, t, f"marker {self.fix.marker_id} in view")

    def _follow(self, t: float) -> None:
        loc = self.cfg.localization
        age = self.fix_age_s(t)
        if age > loc.fix_stop_after_s:
            self.joint_cmd = np.zeros(self.gait.n_joints)
            self.fault_log.seen["fix_lost"] += 1
            self._fix_stale = False
            self.sm.go(State.ACQUIRE, t, f"no marker fix for {age:.2f} s: stopped, searching")
            return
        if age > loc.fix_slow_after_s and not self._fix_stale:
            self._fix_stale = True
            self.fault_log.seen["fix_stale"] += 1
            self._event(t, "fix_stale", f"no marker fix for {age:.2f} s: gait slowed to "
                                        f"{loc.slow_amplitude_scale:.2f} amplitude", level="info")
        elif age <= loc.fix_slow_after_s:
            self._fix_stale = False
        if (self.tick_index - self.follow_tick0) % self.ticks_per_policy == 0:
            self._policy_step(t)
            if self.sm.state != State.FOLLOW:
                return
        scale = 1.0 if age <= loc.fix_slow_after_s else loc.slow_amplitude_scale
        ramp = start_ramp(self.gait, t - self.follow_t0_s)
        self.joint_cmd = self.output.joint_command(self.gait, t - self.follow_t0_s, scale * ramp)
        head_yaw = self.mean_yaw_at_fix + body_bend_rad(self.joint_cmd)  # feed-forward of the known bend
        self.pan_cmd_rad = self.loc.pan_command(head_yaw, self.cfg.pan.limit_rad, self.head_xy(t))

    def _policy_step(self, t: float) -> None:
        self.stats.policy_steps += 1
        self.policy_step_ran = True
        xy = self.head_xy(t)
        self.path_state = ps = self.tracker.update(xy)
        if self.tracker.reached(xy, ps, self.cfg.task.goal_tolerance_m):
            self.joint_cmd = np.zeros(self.gait.n_joints)
            self.sm.go(State.GOAL, t, f"target reached (d_e = {ps.d_e_m:.3f} m)")
            self.exit_code = 0
            return
        head_yaw = self.mean_yaw_at_fix + body_bend_rad(self.joint_cmd)  # the estimate, carried since the fix
        obs = build_observation(ps.d_p_m, ps.d_e_m, self.joint_cmd, self.cfg.observation.d_e_clip_m,
                                self.controller.obs_layout, head_yaw, ps.tangent_yaw_rad,
                                tangent_ahead(self.tracker.path, ps.s_m))
        inp = ControlInput(t - self.follow_t0_s, obs, ps, head_yaw, self.joint_cmd.copy())
        self.output = self.controller.act(inp).check_finite()

    # ------------------------------------------------------------------------------------------ safe state
    def _hold_safe_pose(self) -> None:
        self.joint_cmd = np.zeros(self.gait.n_joints)
        self.pan_cmd_rad = 0.0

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

    # ---------------------------------------------------------------------------------------------- records
    def _on_transition(self, tr) -> None:
        self.rec.event({"t_s": tr.t_s, "tick": self.tick_index, "event": "state_transition",
                        "from_state": tr.old.value, "to_state": tr.new.value, "reason": tr.reason})
        if self.notifier:
            self.notifier.status(f"state={tr.new.value} ({tr.reason})")

    def head_xy(self, t: float) -> np.ndarray | None:
        """The daemon's best estimate of the head position at time t (None before the first fix)."""
        return self.track.predict(t)

    def _record(self, t: float, compute_s: float, miss: bool) -> None:
        """One /tick message (schema: firmware_py/telemetry/schemas.py)."""
        fix, ps = self.fix, self.path_state
        ids = self.loc.last_detection_ids()
        xy = self.head_xy(t)  # once per tick: the estimate carried forward to now
        self.rec.tick({
            "t_s": t,
            "tick": self.tick_index,
            "state": self.sm.state.value,
            "policy_step": self.policy_step_ran,
            "new_fix": self.new_fix,
            "frame_id": self.frame_id,
            "detections": {"count": len(ids), "ids": ids, "used_id": None if fix is None else fix.marker_id,
                           "fix_age_s": None if fix is None else t - fix.stamp_s},
            "head_pose": {"valid": fix is not None,
                          "source": "none" if fix is None else ("marker" if fix.stamp_s == t else "predicted"),
                          "x_m": None if xy is None else float(xy[0]),
                          "y_m": None if xy is None else float(xy[1]),
                          "yaw_rad": None if fix is None else fix.yaw_rad},
            "pan": {"cmd_rad": self.pan_cmd_rad, "meas_rad": self.pan_meas_rad},
            "controller": {"kind": self.controller.name, "d_p_m": None if ps is None else ps.d_p_m,
                           "d_e_m": None if ps is None else ps.d_e_m, "phi_o_rad": self.output.gait_offset_rad},
            "joints": {"cmd_rad": self.joint_cmd.tolist()},
            "timing": {"compute_ms": compute_s * 1e3, "period_ms": self.tick_period_s * 1e3,
                       "deadline_miss": bool(miss)},
        })

    def summary(self) -> dict:
        ct = self.stats.compute
        return {
            "final_state": self.sm.state.value,
            "exit_code": self.exit_code,
            "ticks": self.tick_index,
            "frames": self.stats.frames,
            "fixes": self.stats.fixes,
            "policy_steps": self.stats.policy_steps,
            "deadline_misses": self.stats.deadline_misses,
            "tick_p50_ms": ct.percentile(50),
            "tick_p99_ms": ct.percentile(99),
            "tick_max_ms": ct.max_ms,
            "progress_m": None if self.path_state is None else self.path_state.progress_m,
            "faults": dict(self.stats.faults),
            "faults_seen": dict(sorted(self.fault_log.seen.items())),
            "retries": {"pan": self.pan_health.retries, "joints": self.joint_health.retries},
            "recoveries": {"pan": self.pan_health.recoveries, "joints": self.joint_health.recoveries},
            "frozen_frames": self.stats.frozen_frames,
            "transitions": [
                {"t_s": tr.t_s, "old": tr.old.value, "new": tr.new.value, "reason": tr.reason}
                for tr in self.sm.history
            ],
        }


def _kind(device: str, exc: Exception) -> str:
    """The fault kind a driver error counts as, e.g. joint_bus_timeout, pan_disconnected."""
    name = {DeviceTimeout: "timeout", ProtocolError: "bad_reply", DeviceDisconnected: "disconnected",
            DeviceNotOpen: "disconnected", DeviceNotFound: "not_found"}.get(type(exc), type(exc).__name__)
    return f"{device}_{name}"

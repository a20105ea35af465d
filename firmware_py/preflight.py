"""`python -m firmware_py check`: the robot's pre-flight.

Plain check loads and validates everything `run` would use (the controller, a policy against its model card
and the config, the intrinsics, the marker map) and opens each device with the real drivers. It moves
nothing: the only writes are the servo configuration `open()` writes where it differs, as `run` does.

`--exercise` also moves things, one at a time and slowly: the pan through ±30° (the AX-12A round trip
p50/p99 measured on the way, and the time each goal takes), then each joint a few degrees either way with
the Maestro's reported position read back, which shows a channel whose range clamps the command.

Each check is a row (name, ok, detail, figures); any failed row makes the exit code 1.
"""
from __future__ import annotations

import math
import time
import typing
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from firmware_py.config import Config
from firmware_py.daemon.factory import build_camera, build_controller, build_joints, build_pan
from firmware_py.devices.maestro import protocol as mp
from firmware_py.devices.realsense import RealsenseCamera, d435i
from firmware_py.localization.intrinsics import load_intrinsics
from firmware_py.localization.marker_map import load_marker_map
from firmware_py.observation import LAYOUTS

PAN_EXERCISE_RAD = math.radians(30.0)
PAN_EXERCISE_SPEED_RAD_S = 1.0  # slowly: 60° takes about a second
PAN_GOAL_TOLERANCE_RAD = math.radians(2.0)
PAN_GOAL_SLACK_S = 1.0  # on top of travel / speed before "did not reach its goal in time"
RTT_SAMPLES = 100
JOINT_STROKE_RAD = math.radians(5.0)
JOINT_RAMP_S = 0.5  # each stroke ramped over this long, at the tick rate
PULSE_READBACK_TOLERANCE_US = 1.0  # the Maestro reports quarter-µs; more than this off = clamped


@dataclass
class CheckRow:
    name: str
    ok: bool
    detail: str
    figures: dict = field(default_factory=dict)


@dataclass
class ExerciseSettings:
    pan_rad: float = PAN_EXERCISE_RAD
    pan_speed_rad_s: float = PAN_EXERCISE_SPEED_RAD_S
    joint_stroke_rad: float = JOINT_STROKE_RAD
    joint_ramp_s: float = JOINT_RAMP_S
    sleep: Callable[[float], None] = time.sleep
    clock: Callable[[], float] = time.monotonic


def _row(name: str, fn) -> CheckRow:
    """Run one check; any exception is its failure (a pre-flight reports every failure, whatever its type)."""
    try:
        return fn()
    except Exception as exc:  # noqa: BLE001 (any failure is this check's row, never the end of the report)
        return CheckRow(name, False, f"{type(exc).__name__}: {exc}")


# ------------------------------------------------------------------------------------------- the files
class _PolicyController(Protocol):
    """A controller that runs a policy file (it has a card): what the check reads of it."""

    card: dict
    path: str
    action_kind: str
    obs_layout: str

    def infer(self, obs: np.ndarray) -> np.ndarray: ...


def check_controller(cfg: Config) -> CheckRow:
    built = build_controller(cfg)  # a policy is checked against its card and the config here
    card = getattr(built, "card", None)
    if card is None:
        return CheckRow("controller", True, f"{cfg.controller.kind} (no policy file used)")
    controller = typing.cast(_PolicyController, built)
    action = controller.infer(np.zeros(LAYOUTS[controller.obs_layout].size, dtype=np.float32))
    if not np.all(np.isfinite(action)):
        return CheckRow("controller", False, f"{controller.path}: output on a zero observation is not finite: {action}")
    detail = (f"{controller.path}: card agrees with the config (rates, gait, observation layout "
              f"{controller.obs_layout}), output finite")
    return CheckRow("controller", True, detail, {"policy_file": controller.path, "action_kind": controller.action_kind,
                                                 "method": card.get("method")})


def check_intrinsics(cfg: Config) -> CheckRow:
    path = cfg.localization.intrinsics_file
    intr = load_intrinsics(path)
    cam = cfg.devices.camera
    figures = {"fx": intr.fx, "fy": intr.fy, "width": intr.width, "height": intr.height, "rms_px": intr.rms_px}
    if intr.width is not None and (intr.width, intr.height) != (cam.width, cam.height):
        return CheckRow("intrinsics", False, f"{path}: calibrated at {intr.width}×{intr.height}, but "
                        f"devices.camera is {cam.width}×{cam.height}", figures)
    return CheckRow("intrinsics", True, f"{path}: fx {intr.fx:.1f} fy {intr.fy:.1f} px", figures)


def check_marker_map(cfg: Config) -> CheckRow:
    path = cfg.localization.marker_map_file
    markers = load_marker_map(path)
    if len(markers) == 0:
        return CheckRow("marker_map", False, f"{path}: no markers")
    return CheckRow("marker_map", True, f"{path}: {len(markers)} {markers.tag_family} markers of "
                    f"{markers.tag_size_m:.3f} m", {"markers": len(markers), "tag_size_m": markers.tag_size_m})


# --------------------------------------------------------------------------------------------- devices
def _opened(make, probe):
    dev = make()
    try:
        dev.open()
        return probe(dev)
    finally:
        try:
            dev.close()
        except Exception:  # noqa: BLE001, S110 (a failing close must not hide the probe's own result)
            pass


def check_camera(cfg: Config, clock, wait=time.sleep, **camera_seams) -> CheckRow:
    """A frame within 2 s; for a RealSense also its exposure, its gyro, and its factory intrinsics against the
    configured file (`camera_seams`: the harness's software device, in tests)."""
    def probe(cam):
        frame = _first_frame(cam, wait)
        if frame is None:
            return CheckRow("camera", False, "opened, but no frame within 2 s")
        h, w = frame.image.shape[:2]
        row = CheckRow("camera", True, f"{w}×{h} frame", {"width": int(w), "height": int(h)})
        if isinstance(cam, RealsenseCamera):
            _add_realsense_checks(row, cam, cfg)
        return row

    return _opened(lambda: build_camera(cfg, clock, **camera_seams), probe)


def _first_frame(cam, wait, timeout_s: float = 2.0, poll_s: float = 0.02):
    """The V4L2 driver waits inside read_latest; the RealSense one never blocks, so poll it."""
    frame = cam.read_latest(timeout_s=timeout_s)
    for _ in range(int(timeout_s / poll_s)):
        if frame is not None:
            break
        wait(poll_s)
        frame = cam.read_latest(timeout_s=0.0)
    return frame


def _add_realsense_checks(row: CheckRow, cam: RealsenseCamera, cfg: Config) -> None:
    gyro = cam.read_gyro()
    row.figures.update(serial=cam.device_serial, exposure_ms=cam.exposure_ms_applied, has_gyro=cam.has_gyro,
                       gyro_samples=len(gyro))
    row.detail += f", exposure {cam.exposure_ms_applied:g} ms, gyro {'yes' if cam.has_gyro else 'none'}"
    ok, detail, figures = compare_intrinsics(load_intrinsics(cfg.localization.intrinsics_file),
                                             cam.factory_intrinsics(), cfg.localization.intrinsics_file)
    row.ok = row.ok and ok
    row.detail += f"; {detail}"
    row.figures["factory_intrinsics"] = figures


def compare_intrinsics(configured, factory, path: str) -> tuple[bool, str, dict]:
    """The configured file against the device's factory intrinsics: (ok, one line, figures). Beyond
    d435i.INTRINSICS_*_TOLERANCE the file is for another camera or mode (a chessboard calibration of the same
    camera lands well within)."""
    figures = {"fx": factory.fx, "fy": factory.fy, "cx": factory.cx, "cy": factory.cy,
               "coeffs": list(factory.coeffs), "model": factory.model}
    if configured.width is not None and (configured.width, configured.height) != (factory.width, factory.height):
        return False, (f"{path} is for {configured.width}×{configured.height}, the device streams "
                       f"{factory.width}×{factory.height}"), figures
    df = max(abs(configured.fx / factory.fx - 1.0), abs(configured.fy / factory.fy - 1.0))
    dc = max(abs(configured.cx - factory.cx), abs(configured.cy - factory.cy))
    figures.update(focal_rel_diff=df, centre_diff_px=dc)
    line = (f"{path} vs factory: focal {100 * df:.1f} % (≤ {100 * d435i.INTRINSICS_FOCAL_TOLERANCE:g} %), "
            f"centre {dc:.1f} px (≤ {d435i.INTRINSICS_CENTRE_TOLERANCE_PX:g} px)")
    ok = df <= d435i.INTRINSICS_FOCAL_TOLERANCE and dc <= d435i.INTRINSICS_CENTRE_TOLERANCE_PX
    if not ok:
        line += "; another camera's file? `python -m calibration intrinsics --from-device` writes the factory ones"
    return ok, line, figures


def check_pan(cfg: Config, exercise: ExerciseSettings | None = None) -> CheckRow:
    def probe(pan):
        status = pan.read_status()
        torque_limit, max_torque = pan.read_register("torque_limit"), pan.read_register("max_torque")
        figures = {"angle_rad": status.angle_rad, "voltage_v": status.voltage_v, "temperature_c": status.temperature_c,
                   "torque_limit": torque_limit, "max_torque": max_torque, "low_latency": pan.low_latency,
                   "reply_timeout_ms": pan.effective_reply_timeout_s * 1e3,
                   "status_return_level_at_open": pan.status_return_level_at_open}
        notes = [f"{status.angle_rad:+.3f} rad, {status.voltage_v:.1f} V, {status.temperature_c:.0f} °C"]
        if not pan.low_latency:
            notes.append(f"low latency not set: reply timeout lengthened to {pan.effective_reply_timeout_s * 1e3:.0f} ms")
        ok = True
        if exercise is not None:
            ok, text = _exercise_pan(pan, exercise, figures)
            notes.append(text)
        return CheckRow("pan", ok, "; ".join(notes), figures)

    return _opened(lambda: build_pan(cfg), probe)


def _exercise_pan(pan, ex: ExerciseSettings, figures: dict) -> tuple[bool, str]:
    pan.torque(True)
    rtt_ms = []
    for _ in range(RTT_SAMPLES):
        t0 = time.perf_counter()
        pan.read_angle()
        rtt_ms.append((time.perf_counter() - t0) * 1e3)
    figures["rtt_p50_ms"] = float(np.percentile(rtt_ms, 50))
    figures["rtt_p99_ms"] = float(np.percentile(rtt_ms, 99))
    reached, late = {}, []
    for goal in (ex.pan_rad, -ex.pan_rad, 0.0):
        start = pan.read_angle()
        allowed_s = abs(goal - start) / ex.pan_speed_rad_s + PAN_GOAL_SLACK_S
        pan.set_goal(goal, speed_rad_s=ex.pan_speed_rad_s)
        t0 = ex.clock()
        while abs(pan.read_angle() - goal) > PAN_GOAL_TOLERANCE_RAD:
            if ex.clock() - t0 > allowed_s:
                late.append(f"{goal:+.2f} rad not reached in {allowed_s:.1f} s")
                break
            ex.sleep(0.02)
        reached[f"{goal:+.3f}"] = ex.clock() - t0
    figures["goal_times_s"] = reached
    text = (f"round trip p50 {figures['rtt_p50_ms']:.2f} ms, p99 {figures['rtt_p99_ms']:.2f} ms; "
            f"±{math.degrees(ex.pan_rad):.0f}° " + ("; ".join(late) if late else "reached in time"))
    return not late, text


def check_joints(cfg: Config, exercise: ExerciseSettings | None = None) -> CheckRow:
    def probe(bus):
        errors = bus.get_errors()
        pulses = [bus.read_pulse_us(i) for i in range(bus.n_joints)]
        figures = {"error_bits": errors, "error_flags": list(mp.decode_errors(errors)), "pulses_us": pulses}
        notes = ["error register " + (", ".join(mp.decode_errors(errors)) or "clear")]
        off = [i + 1 for i, p in enumerate(pulses) if p == 0]
        if off:
            notes.append(f"joints {off} not pulsing yet")
        ok = True
        if exercise is not None:
            ok, text = _exercise_joints(bus, cfg, exercise, figures)
            notes.append(text)
        return CheckRow("joints", ok, "; ".join(notes), figures)

    return _opened(lambda: build_joints(cfg), probe)


def _exercise_joints(bus, cfg: Config, ex: ExerciseSettings, figures: dict) -> tuple[bool, str]:
    """Each joint in turn ramps to +stroke, −stroke and back to straight, the others held straight; at each
    end the Maestro's reported pulse must be the commanded one (a narrower channel range clamps it)."""
    tick_s = 1.0 / cfg.rates.tick_hz
    steps = max(1, round(ex.joint_ramp_s / tick_s))
    q = np.zeros(bus.n_joints)
    clamped = []
    for i, cal in enumerate(bus.calibrations):
        for end in (ex.joint_stroke_rad, -ex.joint_stroke_rad, 0.0):
            start = q[i]
            for k in range(1, steps + 1):
                q[i] = start + (end - start) * k / steps
                bus.send_angles(q)
                ex.sleep(tick_s)
            want_us, got_us = cal.pulse_us(end), bus.read_pulse_us(i)
            if abs(got_us - want_us) > PULSE_READBACK_TOLERANCE_US:
                clamped.append(f"joint {i + 1} (channel {cal.channel}) at {got_us:.0f} µs for {want_us:.0f} µs")
    figures["clamped"] = clamped
    needed_rad = cfg.gait.amplitude_rad + cfg.gait.offset_limit_rad
    text = f"±{math.degrees(ex.joint_stroke_rad):.0f}° each: " + ("; ".join(clamped) if clamped else "positions read back")
    if ex.joint_stroke_rad < needed_rad:
        lo, hi = (min(c.pulse_us(s * needed_rad) for c in bus.calibrations for s in (-1, 1)),
                  max(c.pulse_us(s * needed_rad) for c in bus.calibrations for s in (-1, 1)))
        text += (f"; the gait needs ±{needed_rad:.2f} rad ({lo:.0f}..{hi:.0f} µs): beyond the stroke the channel "
                 "ranges are not verified (Control Center, or a larger --stroke-deg)")
    return not clamped, text


# ------------------------------------------------------------------------------------------------ all
def run_preflight(cfg: Config, exercise: ExerciseSettings | None = None, clock=time.monotonic) -> list[CheckRow]:
    return [
        _row("controller", lambda: check_controller(cfg)),
        _row("intrinsics", lambda: check_intrinsics(cfg)),
        _row("marker_map", lambda: check_marker_map(cfg)),
        _row("camera", lambda: check_camera(cfg, clock)),
        _row("pan", lambda: check_pan(cfg, exercise)),
        _row("joints", lambda: check_joints(cfg, exercise)),
    ]


def format_table(rows: list[CheckRow]) -> str:
    width = max(len(r.name) for r in rows)
    lines = [f"{r.name:<{width}}  {'ok  ' if r.ok else 'FAIL'}  {r.detail}" for r in rows]
    failed = [r.name for r in rows if not r.ok]
    lines.append("all checks passed" if not failed else f"FAILED: {', '.join(failed)}")
    return "\n".join(lines)


def as_json(rows: list[CheckRow]) -> dict:
    return {r.name: {"ok": r.ok, "detail": r.detail, **r.figures} for r in rows}

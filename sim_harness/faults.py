"""Fault injection for the harness: `--faults SPEC` parsed, scheduled on the simulated clock and applied to the
twins, the camera and the controller before every daemon tick. Nothing here touches the daemon: it meets the
faults through its real drivers, as it would on the robot; the two exceptions wrap a part the daemon holds, as a
bug would sit inside it: `policy_nan` its controller, `bug` the part its stage names (BUG_SEAMS).
docs/faults.md has what the daemon does about each.

Spec: `KIND[:key=value,...]` joined by `;`, times in seconds of run time (the simulated clock), e.g.
`camera_drop:rate=0.3;marker_occlusion:t=10-13;joint_bus_timeout:t=20-20.5;policy_nan:t=30`.
`t=A-B` is the interval [A, B); `t=A` alone is the onset of a fault that lasts to the end of the run
(policy_nan: one NaN, at the first policy step at or after A). A fault without `t` lasts the whole run.

Random faults (rates) draw from generators seeded from `harness.seed`, so a run is reproducible.
"""
from __future__ import annotations

import math
import random
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from firmware_py.config import ConfigError
from firmware_py.controllers.base import ControlInput, Controller, ControlOutput
from firmware_py.daemon.stages import Stage
from firmware_py.devices.dynamixel import ax12a_table as ax

PAN_ERROR_BITS = {"overload": ax.ERR_OVERLOAD, "overheat": ax.ERR_OVERHEATING, "voltage": ax.ERR_INPUT_VOLTAGE}

# kind → (required keys, optional keys, what the injected count counts)
KINDS: dict[str, tuple[tuple[str, ...], tuple[str, ...], str]] = {
    "camera_drop": (("rate",), ("t",), "frames dropped"),
    "camera_freeze": (("t",), (), "frames repeated"),
    "marker_occlusion": (("t",), ("id",), "onsets"),
    "pan_timeout": (("t",), (), "onsets"),
    "pan_corrupt": (("rate",), ("t",), "bytes corrupted"),
    "pan_error": (("bit", "t"), (), "onsets"),
    "pan_unplug": (("t",), (), "unplugs"),
    "joint_bus_timeout": (("t",), (), "onsets"),
    "joint_bus_corrupt": (("rate",), ("t",), "bytes corrupted"),
    "joint_bus_unplug": (("t",), (), "unplugs"),
    "policy_nan": (("t",), (), "NaN outputs"),
    "overrun": (("t", "ms"), (), "ticks delayed"),
    "bug": (("stage", "t"), (), "exceptions raised"),
}

# bug:stage=… → the part of a harness's daemon whose method raises, and the method: each is what the daemon
# calls in that stage of its tick (firmware_py.daemon.stages.Stage)
BUG_SEAMS: dict[str, tuple[Callable[[Any], object], str]] = {
    Stage.FRAME_READ.value: (lambda h: h.camera, "read_latest"),
    Stage.LOCALISATION.value: (lambda h: h.daemon.loc, "exchange"),
    Stage.CONTROLLER.value: (lambda h: h.daemon.controller, "act"),
    Stage.GAIT.value: (lambda h: h.daemon.follower, "joint_command"),
    Stage.JOINT_SEND.value: (lambda h: h.daemon.links.joints, "send"),
    Stage.PAN_SEND.value: (lambda h: h.daemon.links.pan, "set_goal"),
    Stage.TELEMETRY.value: (lambda h: h.daemon.rec, "tick"),
}


class InjectedBug(RuntimeError):
    """What `bug:stage=…` raises: an exception of no kind the daemon handles, as a bug in that stage would."""


class FaultSpecError(ConfigError):
    """A bad --faults spec: one line naming the bad part and what is accepted (exit code 2 from the CLI)."""


@dataclass(frozen=True)
class Fault:
    kind: str
    t0_s: float = 0.0
    t1_s: float = math.inf
    point: bool = False  # `t=A` alone
    rate: float = 0.0
    bit: str = ""
    ms: float = 0.0
    marker_id: int | None = None
    stage: str = ""
    text: str = ""

    def active(self, t_s: float) -> bool:
        return self.t0_s - 1e-9 <= t_s < self.t1_s - 1e-9


def _fail(part: str, problem: str) -> FaultSpecError:
    return FaultSpecError(f"--faults: {part!r}: {problem}")


def _number(part: str, key: str, text: str, lo: float, hi: float) -> float:
    try:
        v = float(text)
    except ValueError:
        raise _fail(part, f"{key}={text!r}: expected a number in [{lo}, {hi}]") from None
    if not (lo <= v <= hi):
        raise _fail(part, f"{key}={text!r}: expected a number in [{lo}, {hi}]")
    return v


def _times(part: str, text: str) -> tuple[float, float, bool]:
    a, sep, b = text.partition("-")
    t0 = _number(part, "t", a, 0.0, 1e6) if a else None
    if t0 is None:
        raise _fail(part, f"t={text!r}: expected t=START or t=START-END in seconds of run time")
    if not sep:
        return t0, math.inf, True
    t1 = _number(part, "t", b, 0.0, 1e6)
    if t1 <= t0:
        raise _fail(part, f"t={text!r}: END must be after START")
    return t0, t1, False


def parse_faults(spec: str | None) -> list[Fault]:
    """`KIND[:key=value,...]` joined by `;` → faults. FaultSpecError (one line) on anything unexpected."""
    faults = []
    for part in (p.strip() for p in (spec or "").split(";")):
        if not part:
            continue
        kind, _, args = part.partition(":")
        kind = kind.strip()
        if kind not in KINDS:
            raise _fail(part, f"unknown fault kind {kind!r} (accepted: {', '.join(KINDS)})")
        kw: dict = {"kind": kind, "text": part, **_fault_fields(part, _key_values(part, kind, args))}
        if kind in ("camera_freeze", "marker_occlusion", "pan_timeout", "joint_bus_timeout", "overrun") and kw["point"]:
            raise _fail(part, f"{kind} needs an interval t=START-END")
        faults.append(Fault(**kw))
    return faults


def _key_values(part: str, kind: str, args: str) -> dict[str, str]:
    """The `key=value` items of one fault, each key one its kind accepts, every required one there."""
    required, optional, _ = KINDS[kind]
    accepted = ", ".join(required + optional) or "none"
    values: dict[str, str] = {}
    for item in (a.strip() for a in args.split(",") if a.strip()):
        key, eq, value = item.partition("=")
        key = key.strip()
        if not eq or not value.strip():
            raise _fail(part, f"{item!r}: expected key=value (keys for {kind}: {accepted})")
        if key not in required + optional:
            raise _fail(part, f"unknown key {key!r} for {kind} (accepted: {accepted})")
        values[key] = value.strip()
    missing = [k for k in required if k not in values]
    if missing:
        raise _fail(part, f"{kind} needs {', '.join(k + '=' for k in missing)} (keys: {accepted})")
    return values


def _fault_fields(part: str, values: dict[str, str]) -> dict:
    """The Fault fields of one fault's values, each checked against what it may be."""
    kw: dict = {"point": False}
    if "t" in values:
        kw["t0_s"], kw["t1_s"], kw["point"] = _times(part, values["t"])
    if "rate" in values:
        kw["rate"] = _number(part, "rate", values["rate"], 0.0, 1.0)
    if "ms" in values:
        kw["ms"] = _number(part, "ms", values["ms"], 0.0, 10_000.0)
    if "id" in values:
        kw["marker_id"] = int(_number(part, "id", values["id"], 0, 586))
    for key, choices in (("bit", PAN_ERROR_BITS), ("stage", BUG_SEAMS)):
        if key in values:
            if values[key] not in choices:
                raise _fail(part, f"{key}={values[key]!r}: expected one of {', '.join(choices)}")
            kw[key] = values[key]
    return kw


class NanController(Controller):
    """policy_nan: the daemon's controller, wrapped by the harness (the controller is behind an interface, so
    this is injection, not a daemon change). At the chosen times its output is NaN.

    Everything the daemon reads of a controller is delegated by name (no __getattr__: Controller's own class
    attributes, such as `obs_layout`, would answer for the wrapped controller and misreport it)."""

    def __init__(self, inner: Controller, faults: list[Fault], clock: Callable[[], float]):
        self.inner, self.faults, self.clock = inner, faults, clock
        self.name = inner.name
        self.obs_layout = inner.obs_layout  # the observation the wrapped policy reads (its card's layout)
        self.fired: set[Fault] = set()
        self.nan_outputs = 0

    @property
    def card(self) -> dict | None:
        """The wrapped policy's model card (None for a controller without one)."""
        return getattr(self.inner, "card", None)

    def reset(self) -> None:
        self.inner.reset()

    def act(self, inp: ControlInput) -> ControlOutput:
        out = self.inner.act(inp)
        t = self.clock()
        due = [f for f in self.faults if (f.point and f not in self.fired and t + 1e-9 >= f.t0_s)
               or (not f.point and f.active(t))]
        if not due:
            return out
        self.fired.update(due)
        self.nan_outputs += 1
        if out.joint_angles_rad is not None:
            return ControlOutput(joint_angles_rad=out.joint_angles_rad * math.nan)
        return ControlOutput(gait_offset_rad=math.nan)


class BugInjector:
    """bug: the method the stage names (BUG_SEAMS) raises InjectedBug on its first call at or after t=A, or
    on every call within t=A-B; the daemon's own method runs otherwise. Replaced on the instance only."""

    def __init__(self, harness: Any, faults: list[Fault], clock: Callable[[], float]):
        self.faults, self.clock = faults, clock
        self.fired: set[Fault] = set()
        self.raised = 0
        for stage in sorted({f.stage for f in faults}):
            part_of, method = BUG_SEAMS[stage]
            part = part_of(harness)
            setattr(part, method, self._raising(stage, getattr(part, method)))

    def _raising(self, stage: str, original: Callable[..., Any]) -> Callable[..., Any]:
        mine = [f for f in self.faults if f.stage == stage]

        def call(*args: Any, **kwargs: Any) -> Any:
            t = self.clock()
            due = [f for f in mine if (f.point and f not in self.fired and t + 1e-9 >= f.t0_s)
                   or (not f.point and f.active(t))]
            if not due:
                return original(*args, **kwargs)
            self.fired.update(due)
            self.raised += 1
            raise InjectedBug(f"bug injected in stage {stage} at t = {t:.2f} s ({due[0].text})")

        return call


@dataclass
class FaultScheduler:
    """Sets the fault hooks for the current simulated time; the harness calls apply() before each tick."""

    faults: list[Fault]
    seed: int = 0
    onsets: Counter = field(default_factory=Counter)
    _active: set = field(default_factory=set)
    _unplugged_by_us: set = field(default_factory=set)
    _nan: NanController | None = None
    _bugs: BugInjector | None = None
    delayed_ticks: int = 0

    def attach(self, harness) -> None:
        """Seed the random faults and wrap the controller if a policy_nan is scheduled."""
        for k, twin in enumerate((harness.pan_twin, harness.bus_twin)):
            if twin is not None:  # None: the device is real (hardware in the loop), nothing to inject into
                twin.rng = random.Random(self.seed * 1000 + 11 + k)
        harness.camera.rng = random.Random(self.seed * 1000 + 7)
        nan = [f for f in self.faults if f.kind == "policy_nan"]
        if nan:
            self._nan = NanController(harness.daemon.controller, nan, harness.clock.now)
            harness.daemon.controller = self._nan
        bugs = [f for f in self.faults if f.kind == "bug"]
        if bugs:  # after the NaN wrapper: a controller bug is raised from the controller the daemon holds
            self._bugs = BugInjector(harness, bugs, harness.clock.now)

    def apply(self, t_s: float, harness) -> None:
        cam, pan, bus = harness.camera, harness.pan_twin, harness.bus_twin
        active = [f for f in self.faults if f.active(t_s)]
        for f in active:
            if f not in self._active:
                self.onsets[f.kind] += 1
        self._active = set(active)
        kinds = {f.kind for f in active}

        def rate(kind: str) -> float:
            return max((f.rate for f in active if f.kind == kind), default=0.0)

        self._apply_camera(cam, active, kinds, rate)
        if pan is not None:
            self._apply_pan(pan, active, kinds, rate)
        if bus is not None:
            bus.ignore_commands = "joint_bus_timeout" in kinds
            bus.corrupt_rx_rate = rate("joint_bus_corrupt")
        for kind, twin in (("joint_bus_unplug", bus), ("pan_unplug", pan)):
            if twin is not None:
                self._apply_unplug(kind, twin, kinds)

    def _apply_camera(self, cam, active, kinds, rate) -> None:
        cam.drop_rate = rate("camera_drop")
        cam.frozen = "camera_freeze" in kinds
        hide = [f for f in active if f.kind == "marker_occlusion"]
        ids = None if any(f.marker_id is None for f in hide) else {f.marker_id for f in hide}
        if hide:
            if (ids is None and cam.occluded != frozenset(cam.tag_ids)) or (ids is not None and cam.occluded != ids):
                cam.occlude(ids)
        elif cam.occluded:
            cam.unocclude()
        delay = max((f.ms for f in active if f.kind == "overrun"), default=0.0) / 1e3
        cam.read_delay_s = delay
        self.delayed_ticks += delay > 0

    def _apply_unplug(self, kind: str, twin, kinds) -> None:
        """Unplug the twin while its fault is active, replug it after (only if this scheduler unplugged it)."""
        if kind in kinds and not twin.unplugged:
            twin.unplug()
            self._unplugged_by_us.add(kind)
        elif kind not in kinds and kind in self._unplugged_by_us and twin.unplugged:
            twin.replug()
            self._unplugged_by_us.discard(kind)

    @staticmethod
    def _apply_pan(pan, active, kinds, rate) -> None:
        pan.drop_replies = "pan_timeout" in kinds
        pan.corrupt_rx_rate = rate("pan_corrupt")
        bits = 0
        for f in active:
            if f.kind == "pan_error":
                bits |= PAN_ERROR_BITS[f.bit]
        pan.fault_error_bits = bits

    def injected(self, harness) -> dict:
        """What was injected, by kind (the unit per kind is KINDS[kind][2]; docs/faults.md)."""
        out: dict[str, int] = {}
        for kind in sorted({f.kind for f in self.faults}):
            if kind == "camera_drop":
                out[kind] = harness.camera.frames_dropped
            elif kind == "camera_freeze":
                out[kind] = harness.camera.frames_frozen
            elif kind == "pan_corrupt":
                out[kind] = harness.pan_twin.bytes_corrupted
            elif kind == "joint_bus_corrupt":
                out[kind] = harness.bus_twin.bytes_corrupted
            elif kind == "policy_nan":
                out[kind] = self._nan.nan_outputs if self._nan else 0
            elif kind == "overrun":
                out[kind] = self.delayed_ticks
            elif kind == "bug":
                out[kind] = self._bugs.raised if self._bugs else 0
            else:
                out[kind] = self.onsets[kind]
        return out

"""Loading one recorded run: its directory, its config (the project's loader), its telemetry as arrays.

The /tick messages say themselves which ticks ran a controller step (`policy_step`) and which brought a new
marker fix (`new_fix`); a log recorded before the daemon wrote them is refused with a one-line
MissingFieldError rather than re-derived.
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from firmware_py.config import Config, load_config
from firmware_py.telemetry import iter_telemetry
from firmware_py.telemetry.rundir import RunDirectory, latest_run

MCAP_MAGIC = b"\x89MCAP0\r\n"


class NotARunError(ValueError):
    """The run directory's telemetry is not MCAP at all (a truncated MCAP file is fine: read up to the cut)."""


class MissingFieldError(ValueError):
    """A /tick message lacks a field the analysis reads instead of re-deriving it."""


@dataclass
class Run:
    path: Path
    config: Config
    ticks: list[dict] = field(default_factory=list)
    events: list[dict] = field(default_factory=list)
    faults: list[dict] = field(default_factory=list)  # /fault: device faults, recoveries, fix_stale, ...
    truth: list[dict] = field(default_factory=list)
    telemetry_complete: bool = False  # the file ends with the MCAP footer magic (writer closed normally)
    recorded_summary: dict | None = None

    @property
    def name(self) -> str:
        return self.path.name

    @property
    def is_harness(self) -> bool:
        return bool(self.truth)

    @property
    def telemetry_file(self) -> Path:
        return self.path / RunDirectory.TELEMETRY


def resolve_run_dir(path: str | os.PathLike) -> Path:
    p = Path(path)
    if p.is_file() and p.name.endswith(".mcap"):
        return p.parent
    if (p / RunDirectory.TELEMETRY).is_file():
        return p.resolve() if p.is_symlink() else p
    if p.is_dir():
        run = latest_run(p)
        if run is not None and (run / RunDirectory.TELEMETRY).is_file():
            return run
    raise FileNotFoundError(f"{path}: not a run directory (no {RunDirectory.TELEMETRY}) nor a directory of runs")


def load_run(path: str | os.PathLike) -> Run:
    """The run at `path` (resolve_run_dir). Its config copy goes through the project's loader (ConfigError,
    one line), without requiring the files it names: a robot's run is analysed on another machine."""
    d = resolve_run_dir(path)
    tel = d / RunDirectory.TELEMETRY
    _check_mcap_magic(tel)  # first: a directory of anything else is not a run, whatever its config.yaml
    run = Run(d, load_config(str(d / RunDirectory.CONFIG), require_files=False))
    for topic, _t, msg in iter_telemetry(tel):  # stops quietly at a truncated or corrupt record
        if topic == "/tick":
            run.ticks.append(msg)
        elif topic == "/event":
            run.events.append(msg)
        elif topic == "/fault":
            run.faults.append(msg)
        elif topic == "/truth":
            run.truth.append(msg)
    run.telemetry_complete = _ends_with_mcap_magic(tel)
    try:
        run.recorded_summary = json.loads((d / RunDirectory.SUMMARY).read_text())
    except (OSError, ValueError):
        run.recorded_summary = None
    return run


def _check_mcap_magic(tel: Path) -> None:
    # a run cut within its first 8 bytes is still a run (tested); a file of anything else is not, and would
    # otherwise "analyse" as an empty one
    with open(tel, "rb") as fh:
        if not MCAP_MAGIC.startswith(fh.read(len(MCAP_MAGIC))):
            raise NotARunError(f"{tel}: not an MCAP file (it does not start with the MCAP magic bytes)")


def _ends_with_mcap_magic(tel: Path) -> bool:
    with open(tel, "rb") as fh:
        fh.seek(0, os.SEEK_END)
        if fh.tell() < 2 * len(MCAP_MAGIC):
            return False
        fh.seek(-len(MCAP_MAGIC), os.SEEK_END)
        return fh.read() == MCAP_MAGIC


# -------------------------------------------------------------------------------------------- series
def number(v) -> float:
    """v as a float; NaN for anything that is not a number (None, a bool, a string)."""
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else math.nan


def field_of(msgs: list[dict], dotted: str) -> np.ndarray:
    """The number at `dotted` (e.g. head_pose.x_m) in each message, NaN where absent."""
    keys = dotted.split(".")
    out = np.full(len(msgs), math.nan)
    for i, m in enumerate(msgs):
        v = m
        for k in keys:
            v = v.get(k) if isinstance(v, dict) else None
        out[i] = number(v)
    return out


def tick_flag(run: Run, name: str) -> np.ndarray:
    """The boolean /tick field `name` of every tick; MissingFieldError (one line) on the first tick without."""
    for m in run.ticks:
        if not isinstance(m.get(name), bool):
            raise MissingFieldError(f"{run.telemetry_file}: /tick message of tick {m.get('tick')} has no boolean "
                                    f"`{name}` field (recorded by a daemon that did not write it)")
    return np.array([m[name] for m in run.ticks], dtype=bool)


def transitions_of(events: list[dict]) -> list[dict]:
    return [{"t_s": e.get("t_s"), "tick": e.get("tick"), "from": e.get("from_state"), "to": e.get("to_state"),
             "reason": e.get("reason")} for e in events if e.get("event") == "state_transition"]


@dataclass
class Series:
    """Everything the plots and the summary need, as arrays over ticks (NaN = not available)."""

    t: np.ndarray
    state: list[str]
    est_xy: np.ndarray  # (N, 2), NaN rows before the first fix
    head_cmd: np.ndarray  # joints.cmd_rad[0]
    phi_o: np.ndarray
    pan_cmd: np.ndarray
    pan_meas: np.ndarray
    det_count: np.ndarray
    fix_age: np.ndarray
    has_frame: np.ndarray  # bool: a frame was handed to localisation on the tick
    located: np.ndarray  # bool: a localisation result (the tick's detections) was taken on the tick
    new_fix: np.ndarray  # bool: the localizer returned a new fix this tick (/tick new_fix)
    compute_ms: np.ndarray
    period_ms: float
    deadline_miss: np.ndarray  # bool
    policy_step: np.ndarray  # bool: a controller step ran this tick (/tick policy_step)
    transitions: list[dict]
    truth_t: np.ndarray
    truth_xy: np.ndarray  # (M, 2)
    truth_pan: np.ndarray


def _estimated_xy(ticks: list[dict]) -> np.ndarray:
    if not ticks:
        return np.zeros((0, 2))
    valid = np.array([bool((m.get("head_pose") or {}).get("valid")) for m in ticks], dtype=bool)
    est = np.column_stack([field_of(ticks, "head_pose.x_m"), field_of(ticks, "head_pose.y_m")])
    est[~valid] = math.nan
    return est


def _period_ms(ticks: list[dict], cfg: Config) -> float:
    period = field_of(ticks, "timing.period_ms")
    return float(np.nanmedian(period)) if np.isfinite(period).any() else 1e3 / cfg.rates.tick_hz


def _located(ticks: list[dict]) -> np.ndarray:
    """[ticks] bool: a localisation result was taken on the tick (its detections are the tick's). Logs from
    before the worker (no detections.frame_id) located each frame on the tick that handed it over."""
    if not any("frame_id" in (m.get("detections") or {}) for m in ticks):
        return np.array([m.get("frame_id") is not None for m in ticks], dtype=bool)
    return np.array([(m.get("detections") or {}).get("frame_id") is not None for m in ticks], dtype=bool)


def series_of(run: Run) -> Series:
    ticks, truth = run.ticks, run.truth
    return Series(
        t=field_of(ticks, "t_s"),
        state=[str(m.get("state")) for m in ticks],
        est_xy=_estimated_xy(ticks),
        head_cmd=np.array([number(((m.get("joints") or {}).get("cmd_rad") or [None])[0]) for m in ticks]),
        phi_o=field_of(ticks, "controller.phi_o_rad"),
        pan_cmd=field_of(ticks, "pan.cmd_rad"),
        pan_meas=field_of(ticks, "pan.meas_rad"),
        det_count=field_of(ticks, "detections.count"),
        fix_age=field_of(ticks, "detections.fix_age_s"),
        has_frame=np.array([m.get("frame_id") is not None for m in ticks], dtype=bool),
        located=_located(ticks),
        new_fix=tick_flag(run, "new_fix"),
        compute_ms=field_of(ticks, "timing.compute_ms"),
        period_ms=_period_ms(ticks, run.config),
        deadline_miss=np.array([bool((m.get("timing") or {}).get("deadline_miss")) for m in ticks], dtype=bool),
        policy_step=tick_flag(run, "policy_step"),
        transitions=transitions_of(run.events),
        truth_t=field_of(truth, "t_s"),
        truth_xy=np.column_stack([field_of(truth, "x_m"), field_of(truth, "y_m")]) if truth else np.zeros((0, 2)),
        truth_pan=field_of(truth, "pan_rad"),
    )

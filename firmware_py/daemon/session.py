"""A run's records: the run directory, the structlog events and the MCAP telemetry, opened and finished in
one place for the robot (`python -m firmware_py run`) and the harness (`python -m sim_harness run`)."""
from __future__ import annotations

import hashlib
import math
import os
import sys
import time
import typing
from collections.abc import Callable
from dataclasses import dataclass

import structlog

from firmware_py import strict_json
from firmware_py.config import Config, with_changes
from firmware_py.daemon.recorder import Recorder
from firmware_py.daemon.seams import EventLog
from firmware_py.git_commit import git_commit
from firmware_py.paths import Circle, PathSpecError, parse_path
from firmware_py.telemetry import foxglove as fox
from firmware_py.telemetry.camera_log import CameraLog, CameraLogSettings
from firmware_py.telemetry.eventlog import configure_logging
from firmware_py.telemetry.live import LiveFeed, parse_live_address
from firmware_py.telemetry.mcap_log import TelemetryWriter
from firmware_py.telemetry.rundir import RunDirectory, prune_runs, runs_size_bytes


@dataclass
class Session:
    run_dir: RunDirectory | None
    recorder: Recorder
    log: EventLog

    def finish(self, summary: dict) -> None:
        """Write the summary (with the camera log's and live view's figures under `recording`, once the frames
        still queued are written) and close the telemetry; never raises (this is the shutdown path)."""
        self.recorder.finish_frames()
        recording = self.recorder.stats()
        if recording:
            summary["recording"] = recording
        if self.run_dir is not None:
            self.run_dir.write_summary(summary)
        self.recorder.close()


def with_logging_overrides(cfg: Config, live: str | None = None, camera_every_n: int | None = None) -> Config:
    """The config with the --live and --camera-frames flags applied (None: the config's own value), validated
    as the config file is (firmware_py.config.with_changes)."""
    changes = {k: v for k, v in (("logging.live", live), ("logging.camera_every_n", camera_every_n)) if v is not None}
    return with_changes(cfg, changes, "--live / --camera-frames") if changes else cfg


def start_live(cfg: Config, address: str | None = None) -> LiveFeed | None:
    """The live view at `address` (the --live flag), else at `logging.live`; None when neither asks for one.
    LiveUnavailable (one line) when it cannot start: foxglove-sdk missing, the address taken."""
    text = address or cfg.logging.live
    return LiveFeed(parse_live_address(text)) if text else None


def open_session(cfg: Config, config_path: str, policy_card: dict | None = None, run_root: str | None = None,
                 stream: typing.TextIO = sys.stdout, clock_now: Callable[[], float] = time.monotonic,
                 live: LiveFeed | None = None) -> Session:
    """Create the run directory; if that fails the run goes on without files, after one warning.
    `clock_now`: the loop's injected clock (telemetry times are wall-clock instants derived from it);
    `live`: the live view (start_live), fed every message the run's telemetry writes."""
    root = run_root or cfg.logging.run_root_dir
    try:
        run_dir = RunDirectory.create(root, config_path=config_path, policy_card=policy_card)
    except OSError as exc:
        configure_logging(None, stream=stream)
        log = structlog.get_logger("firmware_py")
        if live is not None:
            live.announce()
        log.warning("run_directory_unavailable", root=str(root), error=str(exc),
                    consequence="control runs, nothing is recorded (nor served live)")
        return Session(None, Recorder(None, live=live), log)
    configure_logging(run_dir.path, stream=stream)
    log = structlog.get_logger("firmware_py")
    if live is not None:
        live.announce()
    try:
        removed = prune_runs(root, keep_count=cfg.logging.keep_runs, max_total_mb=cfg.logging.max_total_mb,
                             current=run_dir.path)
        if removed:
            log.info("old_runs_pruned", count=len(removed))
    except OSError as exc:
        log.warning("prune_failed", error=str(exc))
    writer = run_dir.open_telemetry(flush_period_s=cfg.logging.flush_period_s, clock_now=clock_now,
                                    metadata=run_metadata(config_path, policy_card))
    if live is not None:
        writer.add_tap(live)
    write_path_scene(writer, cfg, clock_now())
    log.info("run_started", run_dir=str(run_dir.path), config=config_path)
    camera = open_camera_log(cfg, writer, root, run_dir)
    return Session(run_dir, Recorder(writer, cfg.robot.camera_height_m, cfg.robot.camera_ahead_of_pan_axis_m,
                                     camera=camera, live=live), log)


def open_camera_log(cfg: Config, writer: TelemetryWriter, root: str | os.PathLike, run_dir: RunDirectory) -> CameraLog | None:
    """The camera frame log (logging.camera_*), or None when neither every-N frames nor the ring is on. Its
    byte limit is logging.max_total_mb less what the other runs under `root` hold."""
    lg = cfg.logging
    if lg.camera_every_n == 0 and lg.camera_ring_s == 0.0:
        return None
    others_bytes = runs_size_bytes(root, exclude=run_dir.path)
    return CameraLog(writer, CameraLogSettings(
        every_n=lg.camera_every_n, ring_s=lg.camera_ring_s, fps=cfg.devices.camera.fps,
        jpeg_quality=lg.camera_jpeg_quality, limit_bytes=lg.max_total_mb * 1e6 - others_bytes))


def run_metadata(config_path: str, policy_card: dict | None) -> dict[str, str]:
    """The MCAP `run` record's fields beside the start time: which code, which config, which policy."""
    try:
        with open(config_path, "rb") as fh:
            config_hash = hashlib.sha256(fh.read()).hexdigest()
    except OSError:
        config_hash = "unknown"
    return {"commit": git_commit(), "config_sha256": config_hash, "config": str(config_path),
            "policy_card": strict_json.dumps(policy_card, sort_keys=True, default=str) if policy_card else ""}


def write_path_scene(writer: TelemetryWriter, cfg: Config, t_s: float) -> None:
    """The desired path as a foxglove.SceneUpdate line strip, once at the start (it never changes)."""
    try:
        path = parse_path(cfg.task.path)
    except PathSpecError:  # load_config checked it; a hand-made Config might not be
        return
    if isinstance(path, Circle):
        s_m = (0.0, 2 * math.pi * path.r_m)
    else:  # lines and sines are parametrised by x: from behind the start to past the target
        s_m = (-2.0, cfg.task.target_distance_m + 2.0)
    points = path.sample(*s_m, step_m=0.05)
    writer.write("/path", t_s, fox.path_scene(writer.wall_ns(t_s), points))

"""lost_fix_frames.png: a contact sheet of the recorded camera frames around each lost fix, one row per loss.

A loss is where the daemon reported it: a /fault `fix_stale` report (the fix aged past fix_slow_after_s) or a
follow → acquire transition (no fix for fix_stop_after_s). Losses within one window of each other are one
row. Each row shows up to COLUMNS frames, evenly spread over the frames recorded from `logging.camera_ring_s`
before the loss to half that after (what the camera log's ring writes, telemetry/camera_log.py), with the
tags as the run recorded them (/camera/annotations: orange the marker the pan follows, green the others the
pose used, red unused) and the time from the loss in each title. Written only when the run has such frames.
"""
from __future__ import annotations

import base64
import json
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from firmware_py.daemon.states import State
from firmware_py.telemetry import iter_telemetry
from sim_harness.analysis.load import Run, number

FIGURE = "lost_fix_frames.png"
COLUMNS = 8
MAX_ROWS = 8


@dataclass
class LossEpisode:
    t_s: float  # the first report of the loss
    kinds: list[str]
    window_s: tuple[float, float]
    frames: list[tuple[float, np.ndarray]] = field(default_factory=list)  # (run time, BGR image with outlines)

    def as_dict(self) -> dict:
        return {"t_s": self.t_s, "kinds": self.kinds, "frames": len(self.frames)}


def fix_losses(run: Run) -> list[tuple[float, str]]:
    """(run time, fix_stale | fix_lost) of every loss the daemon reported, in time order."""
    stale = [(number(f.get("t_s")), "fix_stale") for f in run.faults if f.get("event") == "fix_stale"]
    lost = [(number(e.get("t_s")), "fix_lost") for e in run.events if e.get("event") == "state_transition"
            and e.get("from_state") == State.FOLLOW.value and e.get("to_state") == State.ACQUIRE.value]
    return sorted(stale + lost)


def episodes_of(losses: list[tuple[float, str]], ring_s: float, lag_s: float = 0.0) -> list[LossEpisode]:
    """Losses grouped: one episode while each falls inside the window of the one before. `lag_s`: how much older
    than the report the ring's newest frame may be (the loop takes a frame's result from the localisation
    worker a tick or more after its exposure: one camera period covers it), so the window opens that early."""
    out: list[LossEpisode] = []
    for t, kind in losses:
        if out and t <= out[-1].window_s[1] + ring_s:
            ep = out[-1]
            ep.kinds.append(kind)
            ep.window_s = (ep.window_s[0], t + ring_s / 2)
        else:
            out.append(LossEpisode(t, [kind], (t - ring_s - lag_s, t + ring_s / 2)))
    return out


def _outlined(image_msg: dict, notes: dict | None) -> np.ndarray:
    image = cv2.imdecode(np.frombuffer(base64.b64decode(image_msg["data"]), np.uint8), cv2.IMREAD_COLOR)
    for outline in (notes or {}).get("points", []):
        c = outline["outline_color"]
        pts = np.array([[p["x"] - 0.5, p["y"] - 0.5] for p in outline["points"]], dtype=np.int32)
        cv2.polylines(image, [pts], True, (int(255 * c["b"]), int(255 * c["g"]), int(255 * c["r"])), 2)
    return image


def collect_frames(run: Run, episodes: list[LossEpisode]) -> None:
    """Each episode's frames (with their annotations drawn), read from the run's MCAP in one pass."""
    images, notes = {}, {}
    for topic, t, msg in iter_telemetry(run.telemetry_file):
        if topic in ("/camera", "/camera/annotations") and any(lo <= t <= hi for lo, hi in
                                                                 (e.window_s for e in episodes)):
            (images if topic == "/camera" else notes)[json.dumps(msg["timestamp"])] = (t, msg)
    for key, (t, msg) in sorted(images.items(), key=lambda kv: kv[1][0]):
        for ep in episodes:
            if ep.window_s[0] <= t <= ep.window_s[1]:
                ep.frames.append((t, _outlined(msg, notes.get(key, (None, None))[1])))


def _spread(frames: list, n: int) -> list:
    if len(frames) <= n:
        return frames
    return [frames[round(float(i))] for i in np.linspace(0, len(frames) - 1, n)]


def write_contact_sheet(run: Run, out: Path, plt) -> tuple[Path | None, list[dict]]:
    """The PNG (None when no recorded frame is near a loss) and the episodes for the summary."""
    episodes = episodes_of(fix_losses(run), run.config.logging.camera_ring_s,
                           1.0 / run.config.devices.camera.fps)[:MAX_ROWS]
    if not episodes:
        return None, []
    collect_frames(run, episodes)
    shown = [ep for ep in episodes if ep.frames]
    if not shown:
        return None, [ep.as_dict() for ep in episodes]
    fig, axes = plt.subplots(len(shown), COLUMNS, figsize=(2.4 * COLUMNS, 2.1 * len(shown) + 0.6), dpi=100,
                             squeeze=False)
    for row, ep in zip(axes, shown):
        picks = _spread(ep.frames, COLUMNS)
        for ax, (t, image) in zip(row, picks):
            ax.imshow(image[:, :, ::-1])
            ax.set_title(f"{t - ep.t_s:+.2f} s", fontsize=9, color="tab:red" if t > ep.t_s else "black")
        for ax in row:
            ax.axis("off")
        row[0].text(-0.08, 0.5, f"{' + '.join(dict.fromkeys(ep.kinds))}\nat {ep.t_s:.2f} s", fontsize=9,
                    transform=row[0].transAxes, ha="right", va="center")
    fig.suptitle(f"{run.name}: camera frames around each lost fix (time from the first report; red: after it)")
    path = out / FIGURE
    fig.savefig(path, bbox_inches="tight")
    plt.close(fig)
    return path, [ep.as_dict() for ep in episodes]

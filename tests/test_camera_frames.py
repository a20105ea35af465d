"""Camera frames in the run log (issue 27): every N-th frame as JPEG on /camera with the tags on
/camera/annotations, the ring of frames around a lost fix whatever N is, both valid against the official
@foxglove/schemas JSON schemas; the JPEG is encoded on the camera log's thread, never the caller's; frames
stop at logging.max_total_mb while the loop's messages go on.

Real harness runs (the daemon, real frames through the real detector), the real TelemetryWriter and reader;
the official schemas are @foxglove/schemas 2.1.0's (tests/data/foxglove_schemas.json)."""
from __future__ import annotations

import base64
import json
import os
import threading
from pathlib import Path

import cv2
import jsonschema
import numpy as np
import pytest

from firmware_py.config import load_config
from firmware_py.telemetry import TelemetryWriter, read_telemetry
from firmware_py.telemetry import camera_log as camera_log_module
from firmware_py.telemetry.camera_log import CameraLog, CameraLogSettings
from firmware_py.telemetry.foxglove import FOXGLOVE_TOPICS
from firmware_py.telemetry.mcap_log import iter_telemetry
from sim_harness.harness import DEFAULT_CONFIG, run_harness

OFFICIAL = json.loads((Path(__file__).parent / "data" / "foxglove_schemas.json").read_text())
CFG = load_config(DEFAULT_CONFIG)


def _run(tmp_path_factory, **kw):
    return run_harness(out_dir=str(tmp_path_factory.mktemp("runs")), controller="los", path="line:y=0.3",
                       log_stream=open(os.devnull, "w"), **kw)


@pytest.fixture(scope="module")
def every_3rd(tmp_path_factory):
    run = _run(tmp_path_factory, duration=4.0, camera_frames=3)
    return run, Path(run.run_dir) / "telemetry.mcap"


@pytest.fixture(scope="module")
def fix_lost(tmp_path_factory):
    """No every-N frames; the markers hidden from 3 s to 6 s: the fix ages (0.5 s) and is lost (2 s)."""
    run = _run(tmp_path_factory, duration=7.0, camera_frames=0, faults="marker_occlusion:t=3-6")
    return run, Path(run.run_dir) / "telemetry.mcap"


def decode(msg: dict) -> np.ndarray:
    return cv2.imdecode(np.frombuffer(base64.b64decode(msg["data"]), np.uint8), cv2.IMREAD_COLOR)


def official(name: str):
    return jsonschema.Draft202012Validator(OFFICIAL[name])


def test_every_nth_frame_is_a_jpeg_at_the_cameras_size(every_3rd):
    run, mcap = every_3rd
    images = read_telemetry(mcap, "/camera")
    rec = run.summary["recording"]
    assert not rec["camera_ring_dumps"]  # a clean run: only the every-N frames
    assert rec["camera_frames_written"] + rec["camera_frames_dropped_busy"] == run.summary["daemon"]["frames"] // 3
    assert len(images) == rec["camera_frames_written"] > 5
    cam = CFG.devices.camera
    for msg in images:
        assert msg["format"] == "jpeg" and msg["frame_id"] == "camera"
        assert decode(msg).shape == (cam.height, cam.width, 3)


def test_annotations_outline_each_tag_with_four_corners_at_the_images_time(every_3rd):
    _, mcap = every_3rd
    images, notes = read_telemetry(mcap, "/camera"), read_telemetry(mcap, "/camera/annotations")
    assert [n["timestamp"] for n in notes] == [i["timestamp"] for i in images]  # the Image panel pairs them
    roles = set()
    for note in notes:
        assert len(note["points"]) == len(note["texts"])
        for outline, label in zip(note["points"], note["texts"]):
            assert outline["type"] == 2 and len(outline["points"]) == 4  # LINE_LOOP of the 4 corners
            assert all(0 <= p["x"] <= CFG.devices.camera.width and 0 <= p["y"] <= CFG.devices.camera.height
                       for p in outline["points"])
            roles.add(label["text"].split()[1])
    assert "pan" in roles  # the marker the pan follows is told apart


def test_the_tags_drawn_are_the_tags_the_loop_detected(every_3rd):
    _, mcap = every_3rd
    stamps_of = {}
    for topic, _, msg in iter_telemetry(mcap):
        if topic == "/camera/annotations":
            stamps_of[json.dumps(msg["timestamp"])] = sorted(int(t["text"].split()[0]) for t in msg["texts"])
    seen = {tuple(sorted(m["detections"]["ids"] or [])) for m in read_telemetry(mcap, "/tick") if m["frame_id"]}
    assert stamps_of and {tuple(ids) for ids in stamps_of.values()} <= seen


def test_camera_messages_validate_against_the_official_schemas(every_3rd):
    _, mcap = every_3rd
    checked = 0
    for topic, (name, _) in FOXGLOVE_TOPICS.items():  # the older foxglove.* channels too
        for msg in read_telemetry(mcap, topic):
            official(name).validate(msg)
            checked += 1
    assert checked > 200
    assert official("foxglove.CompressedImage").is_valid(read_telemetry(mcap, "/camera")[0])
    assert not official("foxglove.CompressedImage").is_valid({"format": "jpeg"})  # the check can fail


def test_a_lost_fix_writes_the_frames_around_it_whatever_n_is(fix_lost):
    run, mcap = fix_lost
    rec = run.summary["recording"]
    assert set(rec["camera_ring_dumps"]) == {"fix_stale", "fix_lost"}
    stale_t = [m["t_s"] for m in read_telemetry(mcap, "/fault") if m["event"] == "fix_stale"]
    assert len(stale_t) == 1
    frames_t = [t for _, t, _ in iter_telemetry(mcap, "/camera")]
    ring_s, period_s = CFG.logging.camera_ring_s, 1.0 / CFG.devices.camera.fps
    before = [t for t in frames_t if t <= stale_t[0]]
    assert len(before) >= ring_s / period_s - 1  # the ring's seconds before the fix went stale
    assert min(frames_t) >= stale_t[0] - ring_s - period_s
    lost_t = max(m["t_s"] for m in read_telemetry(mcap, "/event") if m.get("to_state") == "acquire")
    assert max(frames_t) <= lost_t + ring_s / 2 + period_s  # and no more than ring_s / 2 after
    assert len(frames_t) == len(set(frames_t)) == rec["camera_frames_written"]  # no frame twice


def _frames(n: int):
    gradient = np.tile(np.linspace(0, 255, 640, dtype=np.uint8), (480, 1))
    for i in range(n):
        yield i * 0.1, i + 1, np.dstack([gradient, np.roll(gradient, 7 * i, axis=1), gradient])


def test_jpeg_encoding_runs_on_the_camera_thread_not_the_callers(tmp_path, monkeypatch):
    threads = []
    real = cv2.imencode
    monkeypatch.setattr(camera_log_module.cv2, "imencode",
                        lambda *a, **k: (threads.append(threading.current_thread().name), real(*a, **k))[1])
    with TelemetryWriter(tmp_path / "t.mcap") as writer:
        log = CameraLog(writer, CameraLogSettings(every_n=1, ring_s=0.0))
        for stamp, frame_id, image in _frames(10):
            log.offer(stamp, frame_id, image, [], None, ())
        log.close()
    assert threads == ["telemetry-camera"] * 10
    assert len(read_telemetry(tmp_path / "t.mcap", "/camera")) == 10


def test_frames_stop_at_the_byte_limit_and_the_loop_messages_go_on(tmp_path):
    with TelemetryWriter(tmp_path / "t.mcap") as writer:
        log = CameraLog(writer, CameraLogSettings(every_n=1, ring_s=0.0, limit_bytes=writer.bytes_written + 200_000))
        for stamp, frame_id, image in _frames(40):
            log.offer(stamp, frame_id, image, [], None, ())
            writer.write("/tick", stamp, {"t_s": stamp, "tick": frame_id, "state": "FOLLOW"})
            writer.flush()  # as the flusher would between frames: bytes_written follows the file
        log.close()
    s = log.stats
    assert 0 < s.written < 40 and s.dropped_budget > 0 and s.written + s.dropped_budget + s.dropped_busy == 40
    assert (tmp_path / "t.mcap").stat().st_size < 200_000 + writer.bytes_written // 4
    assert len(read_telemetry(tmp_path / "t.mcap", "/tick")) == 40


def test_make_analyze_shows_the_frames_around_each_lost_fix(fix_lost, every_3rd, tmp_path):
    import matplotlib.image as mpimg

    from sim_harness.analysis import analyze

    run, _ = fix_lost
    res = analyze.analyze(run.run_dir, tmp_path / "lost")
    assert "lost_fix_frames.png" in res["figures"]
    (episode,) = res["lost_fix_episodes"]  # fix_stale then fix_lost: one loss, one row
    assert episode["kinds"] == ["fix_stale", "fix_lost"] and episode["frames"] == \
        run.summary["recording"]["camera_frames_written"]
    sheet = mpimg.imread(tmp_path / "lost" / "lost_fix_frames.png")[..., :3]
    assert sheet.shape[1] > 1000 and sheet.std() > 0.05  # frames, not a blank page
    clean = analyze.analyze(every_3rd[0].run_dir, tmp_path / "clean")
    assert "lost_fix_frames.png" not in clean["figures"] and clean["lost_fix_episodes"] == []

"""Crash safety: a writer SIGKILLed at a random moment loses at most the last second; any truncation reads."""

import os
import random
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

from firmware_py.telemetry import TelemetryWriter, read_telemetry

REPO = Path(__file__).resolve().parents[1]

# The child stamps each tick with its own CLOCK_MONOTONIC, which is system-wide on Linux, so the parent's
# time.monotonic() at the kill is on the same clock.
CHILD = textwrap.dedent("""
    import sys, time
    from firmware_py.telemetry import TelemetryWriter
    w = TelemetryWriter(sys.argv[1], flush_period_s=0.5)
    t0 = time.monotonic()
    i = 0
    while True:
        w.write("/tick", time.monotonic(), {"t_s": time.monotonic(), "tick": i, "state": "RUNNING",
                                             "joints": {"cmd_rad": [0.1] * 8}})
        if i == 0:
            print("ready", flush=True)
        i += 1
        time.sleep(max(0.0, t0 + i / 50 - time.monotonic()))
""")


def test_sigkill_at_random_moments_loses_at_most_one_second(tmp_path):
    rng = random.Random()
    env = dict(os.environ, PYTHONPATH=str(REPO))
    procs = []
    for k in range(3):  # in parallel: three random kill moments for the price of one
        path = tmp_path / f"k{k}.mcap"
        p = subprocess.Popen([sys.executable, "-c", CHILD, str(path)], stdout=subprocess.PIPE, env=env, text=True)
        procs.append((p, path))
    for p, _ in procs:
        assert p.stdout.readline().strip() == "ready"
    start = time.monotonic()
    plan = sorted((start + rng.uniform(1.2, 3.0), i) for i in range(len(procs)))
    kills = {}
    for at, i in plan:
        time.sleep(max(0.0, at - time.monotonic()))
        kills[i] = time.monotonic()
        procs[i][0].send_signal(signal.SIGKILL)
    for p, _ in procs:
        p.wait(timeout=10)
        p.stdout.close()
    for i, (p, path) in enumerate(procs):
        assert p.returncode == -signal.SIGKILL
        ticks = read_telemetry(path, "/tick")  # no footer, maybe a partial chunk: must not raise
        assert ticks, f"nothing readable from {path}"
        assert [m["tick"] for m in ticks] == list(range(len(ticks)))
        lost_s = kills[i] - ticks[-1]["t_s"]
        assert lost_s <= 1.0, f"kill {i}: last readable tick {lost_s:.3f} s before the kill"
        print(f"kill {i}: {len(ticks)} ticks readable, loss window {lost_s * 1000:.0f} ms")


def test_reader_tolerates_truncation_at_any_byte(tmp_path):
    p = tmp_path / "full.mcap"
    with TelemetryWriter(p, flush_period_s=3600) as w:
        for i in range(120):
            w.write("/tick", i * 0.02, {"t_s": i * 0.02, "tick": i, "state": "RUNNING"})
            if i % 10 == 9:
                w.flush()  # 12 chunks
    data = p.read_bytes()
    cut = tmp_path / "cut.mcap"
    previous = 0
    for n in list(range(0, len(data), 53)) + [len(data)]:
        cut.write_bytes(data[:n])
        got = [m["tick"] for m in read_telemetry(cut, "/tick")]
        assert got == list(range(len(got))) and len(got) >= previous  # a growing clean prefix
        previous = len(got)
    assert previous == 120


CAMERA_CHILD = textwrap.dedent("""
    import sys, time
    import numpy as np
    from firmware_py.telemetry import TelemetryWriter
    from firmware_py.telemetry.camera_log import CameraLog, CameraLogSettings
    w = TelemetryWriter(sys.argv[1], flush_period_s=0.5)
    cam = CameraLog(w, CameraLogSettings(every_n=1, ring_s=0.0, fps=10))
    gradient = np.tile(np.linspace(0, 255, 640, dtype=np.uint8), (480, 1))
    t0 = time.monotonic()
    i = 0
    while True:
        now = time.monotonic()
        w.write("/tick", now, {"t_s": now, "tick": i, "state": "RUNNING"})
        if i % 5 == 0:  # a 10 fps camera beside the 50 Hz loop
            cam.offer(now, i // 5 + 1, np.dstack([gradient, np.roll(gradient, i, axis=1), gradient]), [], None, ())
        if i == 0:
            print("ready", flush=True)
        i += 1
        time.sleep(max(0.0, t0 + i / 50 - time.monotonic()))
""")


def test_camera_frames_keep_the_log_crash_safe(tmp_path):
    """Frames (tens of kB each, written from the camera log's thread) beside the ticks: a SIGKILL still leaves
    every tick but the last second readable, and every frame that reads decodes."""
    import base64

    import cv2
    import numpy as np

    env = dict(os.environ, PYTHONPATH=str(REPO))
    procs = [(subprocess.Popen([sys.executable, "-c", CAMERA_CHILD, str(tmp_path / f"c{k}.mcap")],
                               stdout=subprocess.PIPE, env=env, text=True), tmp_path / f"c{k}.mcap") for k in range(2)]
    for p, _ in procs:
        assert p.stdout.readline().strip() == "ready"
    kills = {}
    for i, (p, _) in enumerate(procs):
        time.sleep(random.uniform(1.5, 2.5))
        kills[i] = time.monotonic()
        p.send_signal(signal.SIGKILL)
    for i, (p, path) in enumerate(procs):
        p.wait(timeout=10)
        p.stdout.close()
        ticks = read_telemetry(path, "/tick")
        assert [m["tick"] for m in ticks] == list(range(len(ticks)))
        assert kills[i] - ticks[-1]["t_s"] <= 1.0
        frames = read_telemetry(path, "/camera")
        assert frames
        for msg in frames:
            image = cv2.imdecode(np.frombuffer(base64.b64decode(msg["data"]), np.uint8), cv2.IMREAD_COLOR)
            assert image.shape == (480, 640, 3)

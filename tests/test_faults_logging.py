"""Nothing lost: a harness run SIGKILLed at a random moment leaves telemetry readable up to at most one second
before the kill, and `make analyze` reads it; a full disk or an unwritable run directory degrades logging with
one warning while control goes on, and what was written before stays readable.

"One second before the kill" is wall-clock time: the telemetry flusher hands a closed chunk to the OS every
logging.flush_period_s (0.5 s) of wall time, whatever the loop does. On the robot the daemon's clock is
CLOCK_MONOTONIC, so that is also a second of run time. In the lock-step harness simulated time runs at its own
pace (here about real time, faster on a quick machine), so the test reads the wall time of each tick from the
harness's /truth messages (`mono_s`, CLOCK_MONOTONIC, system-wide, so comparable with the kill time taken here)
and also reports the loss in run time: wall loss × simulated seconds per wall second.
"""
import errno
import io
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from firmware_py.telemetry import read_telemetry
from firmware_py.telemetry.mcap_log import _open_raw
from firmware_py.telemetry.rundir import RunDirectory
from sim_harness.harness import run_harness

REPO = Path(__file__).resolve().parents[1]


def _wait_for_ticks(root: Path, proc, timeout_s=60.0) -> Path:
    """The run directory once its telemetry holds the first flushed ticks (the loop is running)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        assert proc.poll() is None, "the harness exited early"
        runs = list(root.glob("*/telemetry.mcap"))
        if runs and read_telemetry(runs[0], "/tick"):
            return runs[0].parent
        time.sleep(0.1)
    raise AssertionError("no ticks in the telemetry within 60 s")


@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_sigkill_at_a_random_moment_loses_at_most_one_second(tmp_path, mode):
    root = tmp_path / "runs"
    env = dict(os.environ, PYTHONPATH=str(REPO), MUJOCO_GL="egl")
    extra = ["--realtime"] if mode == "realtime" else []
    with open(tmp_path / "stderr.log", "w") as err:
        proc = subprocess.Popen([sys.executable, "-m", "sim_harness", "run", "--path", "line:y=0.5",
                                 "--duration", "120", "--faults", "camera_drop:rate=0.1", "--out", str(root),
                                 "--json", *extra], stdout=subprocess.DEVNULL, stderr=err, env=env, cwd=REPO)
        try:
            run_dir = _wait_for_ticks(root, proc)
            time.sleep(random.uniform(1.0, 3.0))
            killed_at = time.monotonic()
            proc.send_signal(signal.SIGKILL)
            proc.wait(timeout=10)
        finally:
            if proc.poll() is None:
                proc.kill()
    assert proc.returncode == -signal.SIGKILL
    mcap = run_dir / "telemetry.mcap"
    ticks = read_telemetry(mcap, "/tick")  # no footer, maybe a partial chunk: must not raise
    truth = read_telemetry(mcap, "/truth")
    assert ticks and truth and not (run_dir / "summary.json").exists()
    assert [m["tick"] for m in ticks] == list(range(1, len(ticks) + 1))  # a clean prefix, nothing damaged
    lost_wall_s = killed_at - truth[-1]["mono_s"]
    rate = (truth[-1]["t_s"] - truth[0]["t_s"]) / max(truth[-1]["mono_s"] - truth[0]["mono_s"], 1e-9)
    print(f"\nkilled at run time ~{ticks[-1]['t_s'] + lost_wall_s * rate:.2f} s; last readable tick "
          f"t_s = {ticks[-1]['t_s']:.2f} s; loss {lost_wall_s * 1e3:.0f} ms wall = {lost_wall_s * rate:.2f} s of run "
          f"time at {rate:.2f} simulated s per wall s")
    assert 0.0 <= lost_wall_s <= 1.0
    if mode == "realtime":  # run time paced at (at most) wall time: the loss in run time is within 1 s too
        assert rate <= 1.05 and lost_wall_s * rate <= 1.0
    # make analyze on the truncated run
    out = tmp_path / "analysis"
    p = subprocess.run([sys.executable, "-m", "sim_harness.analysis.analyze", str(run_dir), "--out", str(out),
                        "--no-plots"], capture_output=True, text=True, env=env, cwd=REPO, timeout=120, check=False)
    assert p.returncode == 0, p.stderr[-2000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary  # figures up to the last complete chunk


class FullDisk:
    """A telemetry file on a disk that fills up after `budget` bytes: writes past it fail with ENOSPC."""

    def __init__(self, path, budget):
        self.f, self.left = _open_raw(path), budget

    def write(self, data):
        if len(data) > self.left:
            raise OSError(errno.ENOSPC, "No space left on device")
        self.left -= len(data)
        return self.f.write(data)

    def fileno(self):
        return self.f.fileno()

    def close(self):
        self.f.close()


def test_full_disk_degrades_logging_once_and_control_goes_on(tmp_path, monkeypatch):
    real = RunDirectory.open_telemetry

    def on_small_disk(self, **kw):
        # 200 kB of the ~530 kB a full 5 s run writes: the disk fills mid-run, after some chunks of ticks
        return real(self, opener=lambda p: FullDisk(p, 200_000), **kw)

    monkeypatch.setattr(RunDirectory, "open_telemetry", on_small_disk)
    log = io.StringIO()
    r = run_harness(out_dir=str(tmp_path), path="line:y=0.1", duration=5, log_stream=log)  # on the line: see test_faults
    s = r.summary
    # control went on: followed to the end of the run, normally
    assert s["daemon"]["transitions"][-1]["reason"] == "harness duration reached" and s["faults"] == {}
    assert s["progress_m"] > 0.2 and s["daemon"]["ticks"] == 250
    warnings = [json.loads(ln) for ln in log.getvalue().splitlines()
                if ln.startswith("{") and "telemetry writing stopped" in ln]
    assert len(warnings) == 1 and warnings[0]["errno"] == errno.ENOSPC  # one warning
    mcap = Path(r.run_dir) / "telemetry.mcap"
    assert mcap.stat().st_size <= 200_000
    ticks = read_telemetry(mcap, "/tick")
    assert 0 < len(ticks) < 250 and [m["tick"] for m in ticks] == list(range(1, len(ticks) + 1))  # intact prefix
    assert json.loads((Path(r.run_dir) / "summary.json").read_text())["final_state"] == "safe"


def test_unwritable_run_root_runs_without_records(tmp_path):
    blocker = tmp_path / "not-a-directory"
    blocker.write_text("a file where the run root should be\n")
    log = io.StringIO()
    r = run_harness(out_dir=str(blocker / "runs"), path="line:y=0.5", duration=4, log_stream=log)
    assert r.run_dir is None
    assert r.summary["daemon"]["transitions"][-1]["reason"] == "harness duration reached"
    assert ("acquire", "follow") in [(t["old"], t["new"]) for t in r.summary["daemon"]["transitions"]]
    assert log.getvalue().count("run_directory_unavailable") == 1
    assert blocker.read_text() == "a file where the run root should be\n"  # nothing damaged

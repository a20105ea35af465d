"""make logs / make analyze: fetching runs (local directory, a stand-in ssh) and analysing one run, complete or
cut off at a random byte."""
import json
import math
import os
import random
import shutil
import stat
from pathlib import Path

import numpy as np
import pytest

from firmware_py.telemetry import TelemetryWriter, iter_telemetry, read_telemetry
from sim_harness.analysis import analyze as an
from sim_harness.analysis import fetch_logs as fl
from sim_harness.analysis import load, summary

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
HAS_RSYNC = shutil.which("rsync") is not None
METHODS = [pytest.param(True, id="rsync", marks=pytest.mark.skipif(not HAS_RSYNC, reason="rsync not installed")),
           pytest.param(False, id="python")]
# the figures of the harness summary that the analysis recomputes from the MCAP file alone
SHARED = ["path", "controller", "duration_s", "converged", "convergence_time_s", "cross_track_mean_m",
          "cross_track_p95_m", "cross_track_max_m", "head_swing_p95_rad", "progress_m", "pan_abs_max_rad",
          "marker_visible_frac", "localization_error_mean_m", "localization_error_p95_m", "tick_p99_ms",
          "deadline_misses", "final_state", "faults"]


@pytest.fixture(scope="module")
def harness_run(tmp_path_factory):
    from sim_harness.harness import run_harness

    tmp = tmp_path_factory.mktemp("runs")
    with open(os.devnull, "w") as sink:
        r = run_harness(out_dir=str(tmp), path="line:y=0.5", duration=6.0, controller="los", log_stream=sink)
    assert r.run_dir is not None
    return r


@pytest.fixture(scope="module")
def analysed(harness_run, tmp_path_factory):
    out = tmp_path_factory.mktemp("analysis")
    return an.analyze(harness_run.run_dir, out), out


def _same(a, b, key):
    if key.startswith("tick_") and key.endswith("_ms"):
        # the daemon keeps a 10 µs histogram (nearest rank), the analysis has every tick (interpolated):
        # in the tail of a short run the two estimators differ by up to a sample gap
        assert a == pytest.approx(b, rel=0.05, abs=0.02), key
    elif isinstance(b, float) and a is not None:
        assert a == pytest.approx(b, rel=1e-6, abs=1e-9), key
    else:
        assert a == b, key


# ------------------------------------------------------------------------------------------- analysis
def test_plots_are_real_images(analysed):
    import matplotlib.image as mpimg

    res, out = analysed
    assert res["figures"] == list(an.FIGURES)
    for name in an.FIGURES:
        p = out / name
        assert p.read_bytes()[:8] == PNG_MAGIC, name
        assert p.stat().st_size > 20_000, f"{name} is suspiciously small"
        img = mpimg.imread(p)
        assert img.shape[0] >= 400 and img.shape[1] >= 600, name
        rgb = img[..., :3]
        assert rgb.std() > 0.05, f"{name} looks blank"
        assert (rgb < 0.5).mean() > 0.005, f"{name} has almost nothing drawn"


def test_summary_json_agrees_with_the_harness(analysed, harness_run):
    _res, out = analysed
    data = json.loads((out / "summary.json").read_text())
    ref = harness_run.summary
    assert data["source"] == "harness" and data["cross_track_source"] == "truth"
    assert data["telemetry_complete"] and data["summary_json_present"]
    assert data["cross_track_mean_m"] == pytest.approx(ref["cross_track_mean_m"], abs=1e-6)
    for key in SHARED:
        _same(data[key], ref[key], key)
    d = ref["daemon"]
    for key in ("ticks", "frames", "fixes", "policy_steps"):
        assert data[key] == d[key], key
    for key in ("tick_p50_ms", "tick_p99_ms", "tick_max_ms"):
        _same(data[key], d[key], key)
    got = [(t["from"], t["to"], t["reason"]) for t in data["transitions"]]
    assert got == [(t["old"], t["new"], t["reason"]) for t in d["transitions"]]
    assert {"converged", "cross_track_mean_m", "progress_m"} <= set(data["estimated"])


def test_policy_steps_and_head_swing_match_the_harness(harness_run):
    """The ticks /tick marks as controller steps are the ones the harness saw (via the head command)."""
    s = load.series_of(load.load_run(harness_run.run_dir))
    np.testing.assert_allclose(s.head_cmd[s.policy_step], harness_run.truth.head_cmd_rad)
    np.testing.assert_allclose(s.t[s.policy_step], harness_run.truth.policy_t_s, atol=1e-9)


def test_cross_track_is_the_path_trackers(harness_run):
    from firmware_py.path_tracker import PathTracker
    from firmware_py.paths import parse_path

    _res, analysis = summary.summarize(load.load_run(harness_run.run_dir))
    d_p = analysis.true.track.d_p_m
    xy = np.array(harness_run.truth.xy)
    tracker = PathTracker(parse_path("line:y=0.5"), 5.0)
    tracker.reset(xy[0])
    np.testing.assert_allclose(d_p, [tracker.update(p).d_p_m for p in xy])
    assert d_p[0] == pytest.approx(-0.5, abs=0.01)  # started on y = 0, path at y = 0.5: right of it


def _copy_run(harness_run, tmp_path) -> Path:
    d = tmp_path / "20260101T000000Z-abcdef"
    shutil.copytree(harness_run.run_dir, d)
    return d


def _rewrite_ticks(run_dir: Path, change) -> None:
    """The run's telemetry rewritten with change(message) applied to every /tick message."""
    msgs = list(iter_telemetry(run_dir / "telemetry.mcap"))
    (run_dir / "telemetry.mcap").unlink()
    writer = TelemetryWriter(str(run_dir / "telemetry.mcap"))
    for topic, t, msg in msgs:
        writer.write(topic, t, change(msg) if topic == "/tick" else msg)
    writer.close()


@pytest.mark.parametrize("missing", ["policy_step", "new_fix"])
def test_a_log_without_the_tick_flags_is_refused_in_one_line(harness_run, tmp_path, capsys, missing):
    d = _copy_run(harness_run, tmp_path)
    _rewrite_ticks(d, lambda m: {k: v for k, v in m.items() if k != missing})
    assert an.main([str(d), "--no-plots"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "telemetry.mcap" in err and f"`{missing}`" in err


def test_the_runs_config_is_read_by_the_config_loader(harness_run, tmp_path, capsys):
    d = _copy_run(harness_run, tmp_path)
    text = (d / "config.yaml").read_text()
    (d / "config.yaml").write_text(text.replace("tick_hz:", "tick_hz: -1 #", 1))
    assert an.main([str(d), "--no-plots"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "config.yaml" in err and "rates.tick_hz" in err
    (d / "config.yaml").unlink()
    assert an.main([str(d), "--no-plots"]) == 2
    assert "config.yaml" in capsys.readouterr().err


def test_a_robot_runs_config_may_name_files_that_are_not_here(harness_run, tmp_path):
    """A robot's run is analysed on another machine: its marker map and policy paths need not exist here."""
    d = _copy_run(harness_run, tmp_path)
    text = (d / "config.yaml").read_text()
    (d / "config.yaml").write_text(text.replace("marker_map_file: ", "marker_map_file: /nonexistent", 1))
    assert load.load_run(d).config.localization.marker_map_file.startswith("/nonexistent")


def test_truncated_run_is_analysed(harness_run, tmp_path):
    """A writer killed at any moment: the MCAP cut at a random byte, no summary.json."""
    seed = int.from_bytes(os.urandom(4), "little")
    rng = random.Random(seed)
    src = Path(harness_run.run_dir)
    full = read_telemetry(src / "telemetry.mcap", "/tick")
    size = (src / "telemetry.mcap").stat().st_size
    for k, offset in enumerate([rng.randrange(size // 4, size), rng.randrange(0, size), 0, 7]):
        d = tmp_path / f"20260101T000000Z-00000{k}"
        shutil.copytree(src, d)
        (d / "summary.json").unlink()
        with open(d / "telemetry.mcap", "r+b") as fh:
            fh.truncate(offset)
        out = tmp_path / f"out{k}"
        res = an.analyze(d, out, plots=(k == 0))
        msg = f"seed {seed}, offset {offset} of {size}"
        assert not res["telemetry_complete"] and not res["summary_json_present"], msg
        ticks = read_telemetry(d / "telemetry.mcap", "/tick")
        assert res["ticks"] == len(ticks) <= len(full), msg
        assert [m["tick"] for m in ticks] == [m["tick"] for m in full[:len(ticks)]], msg
        data = json.loads((out / "summary.json").read_text())
        assert data["ticks"] == res["ticks"], msg
        if ticks:
            assert data["tick_p99_ms"] is not None, msg
        if k == 0:
            assert all((out / f).stat().st_size > 10_000 for f in an.FIGURES), msg


def test_cli(harness_run, tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        an.main(["--help"])
    assert e.value.code == 0
    assert "RUN_DIR" in capsys.readouterr().out
    # a directory of runs means its latest run; --no-plots writes only the summary
    assert an.main([str(Path(harness_run.run_dir).parent), "--out", str(tmp_path), "--no-plots"]) == 0
    text = capsys.readouterr().out
    assert "cross_track_mean_m" in text and "summary.json" in text
    assert json.loads((tmp_path / "summary.json").read_text())["run"] == Path(harness_run.run_dir).name
    assert an.main([str(tmp_path / "nothing-here")]) == 2


# ---------------------------------------------------------------------------------------------- fetch
RUN_A, RUN_B, RUN_C = "20260101T000000Z-aaaaaa", "20260101T000100Z-bbbbbb", "20260101T000200Z-cccccc"


def _robot_dir(harness_run, root: Path) -> Path:
    """A robot's runs/: two runs (B still being written: its telemetry is a prefix), latest, and clutter."""
    src = Path(harness_run.run_dir)
    root.mkdir()
    for name in (RUN_A, RUN_B):
        shutil.copytree(src, root / name)
    tel = root / RUN_B / "telemetry.mcap"
    data = tel.read_bytes()
    tel.write_bytes(data[: int(len(data) * 0.7)])
    (root / RUN_B / "summary.json").unlink()
    (root / RUN_B / ".summary.json.tmp").write_text("{}")  # an atomic write in progress: never copied
    os.symlink(RUN_B, root / "latest")
    (root / "not-a-run").mkdir()
    (root / "stray.txt").write_text("x")
    return root


def _fake_ssh(tmp_path: Path) -> str:
    """Stands in for ssh: drops the options and the host, runs the command here (rsync's too)."""
    p = tmp_path / "fake-ssh"
    p.write_text('#!/bin/sh\nwhile [ $# -gt 0 ]; do case "$1" in -o|-p|-l|-O) shift 2;; -*) shift;; *) break;; '
                 'esac; done\n[ $# -gt 0 ] || exit 0\nshift\nexec sh -c "$*"\n')
    p.chmod(p.stat().st_mode | stat.S_IXUSR)
    return str(p)


def _tree(root: Path) -> dict:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.mark.parametrize("use_rsync", METHODS)
@pytest.mark.parametrize("remote", [False, True], ids=["local", "ssh"])
def test_fetch_twice_then_resume(harness_run, tmp_path, use_rsync, remote):
    robot = _robot_dir(harness_run, tmp_path / "robot")
    logs = tmp_path / "logs"
    src = f"snake@robot:{robot}" if remote else str(robot)
    kw = {"rsh": _fake_ssh(tmp_path) if remote else None, "use_rsync": use_rsync, "say": lambda m: None}

    first = fl.fetch(src, logs, **kw)
    assert sorted(first.new_runs) == [RUN_A, RUN_B]
    want = {k: v for k, v in _tree(robot).items() if k.split("/")[0] in (RUN_A, RUN_B) and "/." not in k}
    assert _tree(logs) == want  # the runs only: no clutter, no temporaries
    assert os.readlink(logs / "latest") == RUN_B

    second = fl.fetch(src, logs, **kw)
    assert second.files == [] and second.new_runs == [] and second.bytes == 0

    # run B grew (the writer went on, then finished) and run C appeared
    full = (Path(harness_run.run_dir) / "telemetry.mcap").read_bytes()
    local_tel = logs / RUN_B / "telemetry.mcap"
    have, inode = local_tel.stat().st_size, local_tel.stat().st_ino
    (robot / RUN_B / "telemetry.mcap").write_bytes(full)
    shutil.copy(Path(harness_run.run_dir) / "summary.json", robot / RUN_B / "summary.json")
    shutil.copytree(Path(harness_run.run_dir), robot / RUN_C)
    third = fl.fetch(src, logs, **kw)
    assert third.new_runs == [RUN_C]
    assert local_tel.read_bytes() == full
    assert local_tel.stat().st_ino == inode, "the grown file was copied again instead of appended to"
    sent = {name: b for name, _, b in third.files}
    assert sent[f"{RUN_B}/telemetry.mcap"] < (len(full) - have) + len(full) // 10  # only the new part
    assert (logs / RUN_B / "summary.json").read_bytes() == (robot / RUN_B / "summary.json").read_bytes()

    # an interrupted copy (local file cut short) is resumed; a local copy that differs is sent again
    with open(logs / RUN_C / "telemetry.mcap", "r+b") as fh:
        fh.truncate(len(full) // 3)
    with open(logs / RUN_A / "events.jsonl", "r+b") as fh:
        fh.write(b"#")
        fh.truncate(10)
    fl.fetch(src, logs, **kw)
    assert (logs / RUN_C / "telemetry.mcap").read_bytes() == full
    assert (logs / RUN_A / "events.jsonl").read_bytes() == (robot / RUN_A / "events.jsonl").read_bytes()

    # retention on the robot deletes run A: the local copy stays
    shutil.rmtree(robot / RUN_A)
    fl.fetch(src, logs, **kw)
    assert (logs / RUN_A / "telemetry.mcap").stat().st_size == len(full)

    # and what was fetched analyses
    res = an.analyze(logs, tmp_path / "out", plots=False)
    assert res["run"] == RUN_B and res["cross_track_mean_m"] == pytest.approx(
        harness_run.summary["cross_track_mean_m"], abs=1e-6)


def test_fetch_cli_and_sources(tmp_path, capsys):
    with pytest.raises(SystemExit) as e:
        fl.main(["--help"])
    assert e.value.code == 0 and "append-verify" in capsys.readouterr().out
    assert fl.parse_source("pi@snake") == fl.Source("pi@snake", fl.DEFAULT_REMOTE_DIR)
    assert fl.parse_source("pi@snake:/data/runs") == fl.Source("pi@snake", "/data/runs")
    assert fl.parse_source(str(tmp_path)) == fl.Source(None, str(tmp_path))
    assert fl.main([str(tmp_path / "missing"), "--dest", str(tmp_path / "logs")]) == 1
    assert "no such directory" in capsys.readouterr().err
    empty = tmp_path / "empty"
    empty.mkdir()
    assert fl.main([str(empty), "--dest", str(tmp_path / "logs"), "--no-rsync"]) == 0
    assert "0 new run(s)" in capsys.readouterr().out


def test_fetch_without_rsync_says_so(tmp_path, monkeypatch):
    (tmp_path / "src" / RUN_A).mkdir(parents=True)
    (tmp_path / "src" / RUN_A / "events.jsonl").write_text("{}\n")
    monkeypatch.setattr(fl.shutil, "which", lambda name: None)
    said = []
    res = fl.fetch(str(tmp_path / "src"), tmp_path / "logs", say=said.append)
    assert res.method == "python" and res.new_runs == [RUN_A]
    assert any("apt-get install rsync" in m for m in said)
    assert math.isclose((tmp_path / "logs" / RUN_A / "events.jsonl").stat().st_mtime,
                        (tmp_path / "src" / RUN_A / "events.jsonl").stat().st_mtime, abs_tol=1e-3)


@pytest.mark.skipif(not HAS_RSYNC, reason="rsync not installed")
def test_fetch_falls_back_when_the_robot_has_no_rsync(harness_run, tmp_path):
    robot = _robot_dir(harness_run, tmp_path / "robot")
    ssh = Path(_fake_ssh(tmp_path))
    text = ssh.read_text().replace('shift\nexec', 'shift\ncase "$1" in rsync*) echo "sh: 1: rsync: not found" >&2; '
                                                  'exit 127;; esac\nexec')
    ssh.write_text(text)
    said = []
    res = fl.fetch(f"snake@robot:{robot}", tmp_path / "logs", rsh=str(ssh), say=said.append)
    assert res.method == "python" and sorted(res.new_runs) == [RUN_A, RUN_B]
    assert any("not installed on snake@robot" in m for m in said), said
    assert (tmp_path / "logs" / RUN_A / "telemetry.mcap").read_bytes() == \
        (robot / RUN_A / "telemetry.mcap").read_bytes()

"""Telemetry: MCAP round trip, Foxglove-compatible schemas, degrade on a full disk, run dirs, retention, logs."""

import errno
import io
import json
import math
import os
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pytest
import structlog

from firmware_py.telemetry import (
    EVENT_SCHEMA,
    TICK_SCHEMA,
    RunDirectory,
    TelemetryWriter,
    configure_logging,
    iter_telemetry,
    latest_run,
    list_runs,
    log_event,
    prune_runs,
    read_telemetry,
    resolve_runs_root,
)


def tick_msg(i: int, t: float) -> dict:
    return {
        "t_s": t, "tick": i, "state": "RUNNING", "policy_step": i % 5 == 0, "new_fix": i % 2 == 0, "frame_id": i // 2,
        "detections": {"count": 1, "ids": [3], "used_id": 3, "decision_margin": 41.5, "reproj_err_px": 0.3,
                       "fix_age_s": 0.01},
        "head_pose": {"valid": True, "source": "marker", "x_m": 0.01 * i, "y_m": -0.2, "yaw_rad": 0.1},
        "pan": {"cmd_rad": 0.2, "meas_rad": None},
        "controller": {"kind": "policy", "d_p_m": 0.2, "d_e_m": 4.0, "phi_o_rad": -0.1, "obs": [0.5] * 10},
        "joints": {"cmd_rad": [0.1 * k for k in range(8)], "meas_rad": None},
        "timing": {"compute_ms": 1.2, "period_ms": 20.0, "late": False, "deadline_miss": False},
    }


@pytest.fixture(autouse=True)
def _quiet_logs():
    configure_logging(None, stream=None)
    yield
    configure_logging(None, stream=None)


def test_round_trip_all_topics(tmp_path):
    p = tmp_path / "t.mcap"
    msgs = [tick_msg(i, 1.0 + 0.02 * i) for i in range(300)]
    with TelemetryWriter(p, flush_period_s=0.05) as w:
        for i, m in enumerate(msgs):
            assert w.write("/tick", m["t_s"], m)
            if i == 100:
                w.write("/event", m["t_s"], {"t_s": m["t_s"], "event": "state_transition", "from_state": "A",
                                             "to_state": "B", "reason": "test"})
                w.write("/custom/x", m["t_s"], {"v": 1})
    assert read_telemetry(p, "/tick") == msgs
    assert [m["reason"] for m in read_telemetry(p, "/event")] == ["test"]
    everything = list(iter_telemetry(p))
    assert len(everything) == 302 and everything[101][0] == "/event" and everything[102][0] == "/custom/x"
    assert everything[0][1] == pytest.approx(1.0)


def test_complete_file_is_indexed_for_foxglove(tmp_path):
    from mcap.reader import make_reader

    p = tmp_path / "t.mcap"
    with TelemetryWriter(p) as w:
        for i in range(10):
            w.write("/tick", i * 0.02, tick_msg(i, i * 0.02))
    with open(p, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count == 10
        assert {s.encoding for s in summary.schemas.values()} == {"jsonschema"}
        assert {c.topic: c.message_encoding for c in summary.channels.values()} == {"/tick": "json",
                                                                                   "/event": "json"}
        assert len(list(reader.iter_messages(topics=["/tick"]))) == 10


def _types(field: dict) -> tuple[str, bool]:
    """(the one non-null type, nullable?): a field is T or [T, "null"], never a wider union."""
    t = field["type"]
    if isinstance(t, list):
        rest = [x for x in t if x != "null"]
        assert len(rest) == 1 and len(t) == 2, t
        return rest[0], True
    return t, False


def _check_foxglove(schema: dict, where: str = "root") -> None:
    """Objects with properties, one type per field (nullable allowed), arrays of scalars or objects."""
    assert _types(schema)[0] == "object" and isinstance(schema["properties"], dict), where
    for name, field in schema["properties"].items():
        t, _ = _types(field)
        assert t in ("boolean", "string", "number", "integer", "object", "array"), f"{where}.{name}: {t}"
        if t == "object":
            _check_foxglove(field, f"{where}.{name}")
        if t == "array":
            it, _ = _types(field["items"])
            assert it in ("boolean", "string", "number", "integer", "object"), f"{where}.{name}[]"
            if it == "object":
                _check_foxglove(field["items"], f"{where}.{name}[]")


def test_schemas_fit_foxglove_and_cover_the_message():
    _check_foxglove(TICK_SCHEMA)
    _check_foxglove(EVENT_SCHEMA)
    assert set(tick_msg(0, 0.0)) == set(TICK_SCHEMA["properties"])


def test_nan_numpy_and_odd_values_never_raise(tmp_path):
    p = tmp_path / "t.mcap"
    with TelemetryWriter(p) as w:
        assert w.write("/tick", 0.1, {"t_s": 0.1, "tick": 0, "state": "X",
                                      "controller": {"phi_o_rad": float("nan"), "obs": np.array([1.0, np.inf])},
                                      "f32": np.float32(0.5), "i": np.int64(3)})
        assert w.write("/tick", float("nan"), {"t_s": None})  # a bad time still logs (at t=0)
        assert not w.write("/tick", None, {"x": 1})  # dropped with a warning, no exception
    got = read_telemetry(p, "/tick")
    assert got[0]["controller"] == {"phi_o_rad": None, "obs": [1.0, None]}
    assert got[0]["f32"] == 0.5 and got[0]["i"] == 3 and len(got) == 2


class _FullDisk(io.RawIOBase):
    """The lowest seam: a raw file that accepts `budget` bytes, then fails like a full disk."""

    def __init__(self, path: str, budget: int):
        self.f = open(path, "wb", buffering=0)  # noqa: SIM115 - closed by close()
        self.budget = budget

    def writable(self):
        return True

    def write(self, b):
        if self.budget <= 0:
            raise OSError(errno.ENOSPC, "No space left on device")
        n = self.f.write(bytes(b[: self.budget]))  # a short write, then ENOSPC on the next call
        self.budget -= n
        return n

    def fileno(self):
        return self.f.fileno()

    def close(self):
        self.f.close()


def _warnings(cap):
    return [e for e in cap if e["log_level"] == "warning"]


def test_full_disk_degrades_once_and_keeps_data(tmp_path):
    p = tmp_path / "t.mcap"
    with structlog.testing.capture_logs() as cap:
        w = TelemetryWriter(p, flush_period_s=3600, opener=lambda path: _FullDisk(path, 40_000))
        for i in range(200):  # ~1 kB each: several flushes fit, then the disk fills
            assert w.write("/tick", i * 0.02, tick_msg(i, i * 0.02)) in (True, False)
            if i % 10 == 9:
                w.flush()
        assert w.degraded
        assert not w.write("/tick", 9.0, tick_msg(999, 9.0))
        w.close()
        w.close()
    assert len(_warnings(cap)) == 1 and _warnings(cap)[0]["errno"] == errno.ENOSPC
    got = read_telemetry(p, "/tick")
    assert 20 <= len(got) < 200
    assert [m["tick"] for m in got] == list(range(len(got)))  # a clean prefix: nothing garbled


def test_real_enospc_from_dev_full():
    if not os.path.exists("/dev/full"):
        pytest.skip("no /dev/full")
    with structlog.testing.capture_logs() as cap:
        w = TelemetryWriter("/dev/full")  # the header flush already hits the kernel's ENOSPC
        assert w.degraded and not w.write("/tick", 0.0, {"t_s": 0.0})
        w.close()
    assert len(_warnings(cap)) == 1 and _warnings(cap)[0]["errno"] == errno.ENOSPC


def test_unwritable_path_degrades_without_raising(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    with structlog.testing.capture_logs() as cap:
        w = TelemetryWriter(blocker / "t.mcap")  # parent is a file: NotADirectoryError
        for i in range(5):
            assert not w.write("/tick", i, {"tick": i})
        w.close()
    assert len(_warnings(cap)) == 1


def test_run_directory_layout_and_latest(tmp_path):
    cfg = tmp_path / "robot.yaml"
    cfg.write_text("a: 1\n")
    t = datetime(2026, 5, 1, 12, 30, 5, tzinfo=UTC)
    run = RunDirectory.create(tmp_path / "runs", now=t, config_path=cfg, policy_card={"rates": {"tick_hz": 50}})
    assert run.name.startswith("20260501T123005Z-") and (run.path / "config.yaml").read_text() == "a: 1\n"
    assert json.loads((run.path / "policy_card.json").read_text())["rates"]["tick_hz"] == 50
    assert latest_run(tmp_path / "runs") == run.path
    assert os.readlink(tmp_path / "runs" / "latest") == run.name  # relative: survives moving the tree
    assert run.write_summary({"final_state": "SAFE_STOP", "x": math.nan})
    assert run.write_summary({"final_state": "DONE"})
    assert json.loads(run.summary_path.read_text()) == {"final_state": "DONE"}
    run2 = RunDirectory.create(tmp_path / "runs", now=lambda: t)  # same second: distinct directory
    assert run2.path != run.path and latest_run(tmp_path / "runs") == run2.path
    assert list_runs(tmp_path / "runs") == sorted([run.path, run2.path])
    assert resolve_runs_root(None, {"STATE_DIRECTORY": "/var/lib/snake-controller"}) == Path(
        "/var/lib/snake-controller/runs")
    assert resolve_runs_root("/x", {}) == Path("/x")


def _make_runs(root: Path, n: int, kb: int) -> list[Path]:
    runs = []
    for i in range(n):
        r = RunDirectory.create(root, now=datetime(2026, 1, 1, 0, 0, i, tzinfo=UTC), update_latest=False)
        (r.path / "telemetry.mcap").write_bytes(b"x" * kb * 1000)
        runs.append(r.path)
    return runs


def test_retention_by_count_and_size_never_deletes_current(tmp_path):
    runs = _make_runs(tmp_path, 6, 100)
    (tmp_path / "notes").mkdir()  # not a run name: never touched
    current = runs[0]  # the oldest is the current one: an odd clock, but it must survive
    deleted = prune_runs(tmp_path, keep_count=3, current=current)
    assert deleted == runs[1:4] and current.exists() and (tmp_path / "notes").exists()
    deleted = prune_runs(tmp_path, max_total_mb=0.25, current=current)
    assert deleted == [runs[4]] and list_runs(tmp_path) == [runs[0], runs[5]]
    assert prune_runs(tmp_path, keep_count=0, current=current) == [runs[5]]
    assert list_runs(tmp_path) == [current]


def test_retention_keeps_latest_when_no_current_given(tmp_path):
    runs = _make_runs(tmp_path, 3, 1)
    from firmware_py.telemetry import set_latest

    set_latest(tmp_path, runs[0])
    prune_runs(tmp_path, keep_count=0)
    assert list_runs(tmp_path) == [runs[0]]


def test_logging_to_stdout_and_events_file(tmp_path):
    out = io.StringIO()
    run = RunDirectory.create(tmp_path)
    assert configure_logging(run, stream=out) == run.events_path
    with TelemetryWriter(run.telemetry_path) as w:
        log_event(w, 1.5, "state_transition", tick=75, from_state="ACQUIRE", to_state="RUN", reason="marker fix",
                  marker=3)
    structlog.get_logger("x").info("hello", v=np.float32(2.0))
    lines = [json.loads(x) for x in out.getvalue().splitlines()]
    assert lines == [json.loads(x) for x in run.events_path.read_text().splitlines()]
    assert lines[0]["event"] == "state_transition" and lines[0]["reason"] == "marker fix" and "ts" in lines[0]
    assert lines[1]["v"] == 2.0
    ev = read_telemetry(run.telemetry_path, "/event")
    assert ev == [{"t_s": 1.5, "event": "state_transition", "tick": 75, "from_state": "ACQUIRE",
                   "to_state": "RUN", "reason": "marker fix", "detail": {"marker": 3}}]


def test_broken_log_sink_is_dropped_not_raised(tmp_path):
    class Broken(io.StringIO):
        def write(self, s):
            raise OSError(errno.ENOSPC, "full")

    good = io.StringIO()
    configure_logging(None, stream=Broken())
    structlog.get_logger().info("a")  # no exception
    configure_logging(tmp_path, stream=good)
    structlog.get_logger().info("b")
    assert json.loads(good.getvalue())["event"] == "b"

"""The live view (issue 27): a plain WebSocket client, speaking the Foxglove protocol by hand, connects to a
harness run's `--live` server, subscribes and receives /tick and /tf (and the rest) with the MCAP file's own
topics and schemas; the shipped layout's topics are all served; bad or impossible settings are one line.

The real foxglove-sdk server, the real daemon in the lock-step harness, the `websockets` client of
sim_harness/live_probe.py. Nothing here times anything: the rates and deadline misses of a real-time run are
measured by `python -m sim_harness.live_probe` (docs/operations.md)."""
from __future__ import annotations

import asyncio
import json
import os
import socket
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from mcap.reader import make_reader

from firmware_py.config import load_config
from firmware_py.telemetry import read_telemetry
from sim_harness.harness import DEFAULT_CONFIG, Harness, with_overrides
from sim_harness.live_probe import reading_client
from tests.test_foxglove import validate

REPO = Path(__file__).resolve().parents[1]
TOPICS = ["/tick", "/tf", "/head_pose", "/path", "/event", "/camera", "/camera/annotations"]


@pytest.fixture(scope="module")
def live_run(tmp_path_factory):
    cfg = with_overrides(load_config(DEFAULT_CONFIG), controller="los", path="line:y=0.3", duration=3.0,
                         camera_frames=3)
    h = Harness(cfg, DEFAULT_CONFIG, str(tmp_path_factory.mktemp("runs")), True, open(os.devnull, "w"),  # noqa: SIM115
                live="127.0.0.1:0")
    got: dict = {}
    client = threading.Thread(target=lambda: got.update(r=asyncio.run(reading_client(h.live.url, TOPICS,
                                                                                    keep_payloads=True))))
    client.start()
    for _ in range(400):  # until the client has subscribed (it waits for the advertisements first)
        if h.live.stats.subscriptions >= len(TOPICS):
            break
        threading.Event().wait(0.05)
    run = h.run()
    client.join(timeout=60)
    assert not client.is_alive()
    return run, got["r"], Path(run.run_dir) / "telemetry.mcap"


def mcap_schemas(path: Path) -> dict[str, tuple[str, dict]]:
    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    return {c.topic: (summary.schemas[c.schema_id].name, json.loads(summary.schemas[c.schema_id].data))
            for c in summary.channels.values()}


def test_a_plain_client_receives_tick_and_tf_as_the_run_logs_them(live_run):
    run, got, mcap = live_run
    for topic in ("/tick", "/tf"):
        live = [json.loads(p) for p in got.messages[topic]]
        assert live, topic
        assert live == read_telemetry(mcap, topic)  # every message, in order, as the file has it
    ticks = [json.loads(p) for p in got.messages["/tick"]]
    assert [m["tick"] for m in ticks] == list(range(1, len(ticks) + 1))
    assert len(ticks) == run.summary["daemon"]["ticks"]


def test_live_channels_carry_the_mcap_files_topics_and_schemas(live_run):
    _, got, mcap = live_run
    in_file = mcap_schemas(mcap)
    for topic in TOPICS:
        ad = got.advertised[topic]
        assert ad["encoding"] == "json" and ad["schemaEncoding"] == "jsonschema"
        assert (ad["schemaName"], json.loads(ad["schema"])) == in_file[topic], topic
        for payload in got.messages.get(topic, []):
            validate(json.loads(payload), in_file[topic][1], topic)


def test_the_path_reaches_a_client_that_subscribed_after_it_was_written(live_run):
    _, got, mcap = live_run
    (written,) = read_telemetry(mcap, "/path")  # once, when the session opened: before the client connected
    assert [json.loads(p) for p in got.messages["/path"]][:1] == [written]


def test_camera_frames_and_annotations_are_served_live(live_run):
    run, got, _ = live_run
    assert len(got.messages["/camera"]) == run.summary["recording"]["camera_frames_written"] > 0
    assert len(got.messages["/camera/annotations"]) == len(got.messages["/camera"])


def layout_topics(node) -> set[str]:
    """Every topic a layout names: keys and values that start with "/", a message path cut at its first "."."""
    if isinstance(node, dict):
        return set().union(*(layout_topics(k) | layout_topics(v) for k, v in node.items()))
    if isinstance(node, list):
        return set().union(*(layout_topics(v) for v in node))
    return {node.split(".")[0]} if isinstance(node, str) and node.startswith("/") else set()


def test_the_shipped_layout_works_against_the_live_connection(live_run):
    """Every topic the layout's panels name is one the live server advertises, the camera's included."""
    _, got, _ = live_run
    named = layout_topics(json.loads((REPO / "tools" / "foxglove_layout.json").read_text()))
    assert {"/tick", "/tf", "/path", "/event", "/camera", "/camera/annotations"} <= named
    assert named <= set(got.advertised)


def test_the_old_subprotocol_is_refused():
    from foxglove import Context, start_server
    from websockets.asyncio.client import connect
    from websockets.exceptions import InvalidStatus

    server = start_server(host="127.0.0.1", port=0, context=Context())

    async def old_client():
        async with connect(f"ws://127.0.0.1:{server.port}", subprotocols=["foxglove.websocket.v1"]):
            pass

    try:
        with pytest.raises(InvalidStatus) as refused:
            asyncio.run(old_client())
        assert refused.value.response.status_code == 400
    finally:
        server.stop()


def _run(args: list[str], env: dict | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True, timeout=120, check=False,
                          env={**os.environ, "PYTHONPATH": str(REPO), **(env or {})}, cwd=REPO)


def test_a_bad_live_address_is_one_line():
    for args in (["firmware_py", "run", "--config", "firmware_py/configs/robot.yaml", "--live", "robot:port"],
                 ["sim_harness", "run", "--live", "127.0.0.1:70000", "--duration", "0.1"]):
        out = _run(args)
        assert out.returncode == 2, out.stderr
        assert len(out.stderr.strip().splitlines()) == 1 and "HOST:PORT" in out.stderr


def test_a_live_address_already_taken_is_one_line(tmp_path):
    with socket.socket() as held:
        held.bind(("127.0.0.1", 0))
        held.listen()
        port = held.getsockname()[1]
        out = _run(["sim_harness", "run", "--live", f"127.0.0.1:{port}", "--duration", "0.1", "--out",
                    str(tmp_path)])
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == [out.stderr.strip()] and f"cannot serve on 127.0.0.1:{port}" in out.stderr


def test_without_foxglove_sdk_the_daemon_refuses_live_in_one_line(tmp_path):
    shadow = tmp_path / "shadow" / "foxglove"
    shadow.mkdir(parents=True)
    (shadow / "__init__.py").write_text("raise ImportError('foxglove-sdk is not installed here')\n")
    out = _run(["firmware_py", "run", "--config", "firmware_py/configs/robot.yaml", "--live", ":8765",
                "--run-root", str(tmp_path / "runs")],
               env={"PYTHONPATH": f"{shadow.parent}{os.pathsep}{REPO}"})
    assert out.returncode == 2, out.stderr
    assert out.stderr.strip().splitlines() == [out.stderr.strip()]
    assert "foxglove-sdk" in out.stderr and "--live" in out.stderr
    assert not (tmp_path / "runs").exists()  # refused before anything was opened or written


def test_the_address_forms_and_a_bad_config_value():
    from firmware_py.config import ConfigError, load_config_dict
    from firmware_py.telemetry.live import parse_live_address

    assert parse_live_address(":8765") == parse_live_address("8765") == parse_live_address("127.0.0.1:8765")
    assert parse_live_address(":8765").is_loopback and parse_live_address("[::1]:9000").is_loopback
    assert not parse_live_address("0.0.0.0:8765").is_loopback and not parse_live_address("snake.local:1").is_loopback
    assert str(parse_live_address("[::]:8765")) == "[::]:8765"
    for bad in ("", "host:", "host:port", "1.2.3.4:65536", "a b:80"):
        with pytest.raises(ValueError, match="HOST:PORT"):
            parse_live_address(bad)
    import yaml

    data = yaml.safe_load((REPO / "firmware_py" / "configs" / "robot.yaml").read_text())
    data["logging"]["live"] = "robot:port"
    with pytest.raises(ConfigError) as exc:
        load_config_dict(data, "robot.yaml", require_files=False)
    assert str(exc.value).startswith("robot.yaml: logging.live: expected HOST:PORT") and "\n" not in str(exc.value)

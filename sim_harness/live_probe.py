"""The live view measured as an operator meets it: a real-time harness run with `--live`, and plain WebSocket
clients (the Foxglove protocol by hand: subscribe, then binary Message Data frames) on the same machine.

    python -m sim_harness.live_probe --duration 60 --json build/live_probe.json

Three runs: the same run without the live view (the baseline: what this machine gives), one client that
reads /tick and /tf, then one client that stops reading after its first messages (a stuck laptop, subscribed
to everything) beside a reading one. Each run's figures: the daemon's deadline misses, tick p99 and
tick-start lateness (from the harness summary), and per reading client the messages of /tick and /tf and their
lowest rate over any whole second of the run. Target (docs/operations.md): ≥ 20 Hz of /tick and /tf for the
whole run, no deadline miss, in both runs.
"""
from __future__ import annotations

import asyncio
import json
import os
import socket
import struct
import subprocess
import sys
import tempfile
import time
from collections import Counter
from dataclasses import dataclass, field

from websockets.asyncio.client import connect

from firmware_py import strict_json
from firmware_py.cli_args import OneLineParser, non_negative_int, positive_float, positive_int
from firmware_py.telemetry import read_telemetry
from firmware_py.telemetry.live import SUBPROTOCOL

MESSAGE_DATA = 0x01  # server → client binary opcode: subscription id (u32), receive time (u64 ns), payload
RATE_TOPICS = ("/tick", "/tf")
TARGET_HZ = 20.0


@dataclass
class Received:
    """What one client got: per topic the messages, and per topic and whole wall-clock second the count."""

    advertised: dict[str, dict] = field(default_factory=dict)  # topic → the advertise entry
    messages: dict[str, list[bytes]] = field(default_factory=dict)
    per_second: dict[str, Counter] = field(default_factory=dict)
    keep_payloads: bool = False

    def add(self, topic: str, payload: bytes) -> None:
        self.per_second.setdefault(topic, Counter())[int(time.monotonic())] += 1
        if self.keep_payloads:
            self.messages.setdefault(topic, []).append(payload)
        else:
            self.messages.setdefault(topic, []).append(b"")

    def count(self, topic: str) -> int:
        return len(self.messages.get(topic, []))

    def min_rate_hz(self, topic: str) -> float | None:
        """The lowest count over the whole seconds between the first and the last second with a message."""
        seconds = self.per_second.get(topic)
        if not seconds or len(seconds) < 3:
            return None
        first, last = min(seconds), max(seconds)
        return float(min(seconds.get(s, 0) for s in range(first + 1, last)))  # the partial ends left out


async def open_client(url: str, timeout_s: float = 20.0, max_queue: int | None = 16):
    """Connect (retrying while the server starts) with the SDK's subprotocol; the first frame is serverInfo."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            return await connect(url, subprotocols=[SUBPROTOCOL], max_queue=max_queue, open_timeout=5)
        except OSError:
            if time.monotonic() > deadline:
                raise
            await asyncio.sleep(0.1)


async def subscribe(ws, topics: list[str] | None, got: Received, wait_s: float = 5.0) -> dict[int, str]:
    """Read advertisements until every topic asked for is advertised (or wait_s), subscribe to those (all when
    `topics` is None); returns subscription id → topic."""
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline and (topics is None or not set(topics) <= set(got.advertised)):
        try:
            frame = await asyncio.wait_for(ws.recv(), timeout=max(0.01, deadline - time.monotonic()))
        except TimeoutError:
            break
        if isinstance(frame, str):
            msg = json.loads(frame)
            if msg.get("op") == "advertise":
                got.advertised.update({c["topic"]: c for c in msg["channels"]})
    wanted = [t for t in (topics or list(got.advertised)) if t in got.advertised]
    subs = {i + 1: t for i, t in enumerate(wanted)}
    await ws.send(json.dumps({"op": "subscribe", "subscriptions": [
        {"id": sid, "channelId": got.advertised[t]["id"]} for sid, t in subs.items()]}))
    return subs


async def read_until_closed(ws, subs: dict[int, str], got: Received) -> None:
    """Every Message Data frame into `got`, until the server goes away."""
    try:
        async for frame in ws:
            if isinstance(frame, bytes) and frame[:1] == bytes([MESSAGE_DATA]):
                (sid,) = struct.unpack_from("<I", frame, 1)
                if sid in subs:
                    got.add(subs[sid], frame[13:])
            elif isinstance(frame, str):
                msg = json.loads(frame)
                if msg.get("op") == "advertise":
                    got.advertised.update({c["topic"]: c for c in msg["channels"]})
    except Exception:  # noqa: BLE001, S110 - the run ended: the server closing is how a session ends
        pass


async def reading_client(url: str, topics: list[str] | None, keep_payloads: bool = False) -> Received:
    got = Received(keep_payloads=keep_payloads)
    ws = await open_client(url)
    subs = await subscribe(ws, topics, got)
    await read_until_closed(ws, subs, got)
    return got


async def stalled_client(url: str, stop: asyncio.Event) -> int:
    """Subscribes to everything, reads its first 10 messages, then never reads again (max_queue=1: the
    library stops reading the socket too); returns how many it read."""
    got = Received()
    ws = await open_client(url, max_queue=1)
    await subscribe(ws, None, got)
    n = 0
    while n < 10:
        await ws.recv()
        n += 1
    await stop.wait()
    ws.transport.abort()
    return n


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def harness_command(port: int | None, duration_s: float, out_dir: str, camera_frames: int = 0) -> list[str]:
    live = ["--live", f"127.0.0.1:{port}"] if port is not None else []
    return [sys.executable, "-m", "sim_harness", "run", "--realtime", *live, "--controller", "los",
            "--path", "circle:r=2", "--start=-0.25,2.0,3.1416", "--target-distance", "1000",
            "--duration", str(duration_s), "--camera-frames", str(camera_frames), "--out", out_dir, "--json"]


CLIENTS = ("none", "reading", "reading + stalled", "stalled")  # "none": the same run without --live, the baseline


async def probe_run(duration_s: float, clients: str, out_dir: str, camera_frames: int = 0) -> dict:
    """One real-time run: without the live view, with a reading client, or with a stalled one beside it."""
    port = free_port() if clients != "none" else None
    command = harness_command(port, duration_s, out_dir, camera_frames)
    proc = await asyncio.create_subprocess_exec(*command, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL)
    url = f"ws://127.0.0.1:{port}"
    stop = asyncio.Event()
    reader = asyncio.create_task(reading_client(url, list(RATE_TOPICS))) if clients.startswith("reading") else None
    stuck = asyncio.create_task(stalled_client(url, stop)) if clients.endswith("stalled") else None
    out, _ = await proc.communicate()
    stop.set()
    got = await reader if reader is not None else Received()
    if stuck is not None:
        await stuck
    summary = json.loads(out)
    return {"clients": clients, "deadline_misses": summary["deadline_misses"],
            "deadline_miss_t_s": deadline_miss_times(summary["run_dir"]), "tick_p99_ms": summary["tick_p99_ms"],
            "tick_start_late_p99_ms": summary.get("tick_start_late_p99_ms"),
            "live_messages_dropped": summary.get("recording", {}).get("live_messages_dropped"),
            "live_cpu_s": summary.get("recording", {}).get("live_cpu_s"),
            "camera_cpu_s": summary.get("recording", {}).get("camera_cpu_s"),
            **{f"{t.strip('/')}_messages": got.count(t) for t in RATE_TOPICS},
            **{f"{t.strip('/')}_min_hz": got.min_rate_hz(t) for t in RATE_TOPICS}}


def deadline_miss_times(run_dir: str) -> list[float]:
    """Run times of the ticks whose compute overran the period (from the run's /tick log)."""
    ticks = read_telemetry(os.path.join(run_dir, "telemetry.mcap"), "/tick")
    return [round(m["t_s"], 2) for m in ticks if (m.get("timing") or {}).get("deadline_miss")]


def meets_target(row: dict) -> bool:
    if row["clients"] in ("none", "stalled"):
        return row["clients"] == "none" or row["deadline_misses"] == 0  # the baseline: what the machine gives
    rates = [row[f"{t.strip('/')}_min_hz"] for t in RATE_TOPICS]
    return row["deadline_misses"] == 0 and all(r is not None and r >= TARGET_HZ for r in rates)


def main(argv=None) -> int:
    p = OneLineParser(prog="python -m sim_harness.live_probe", description=__doc__.split("\n")[0])
    p.add_argument("--duration", type=positive_float, default=60.0, help="real seconds per run (default 60)")
    p.add_argument("--camera-frames", type=non_negative_int, default=0, metavar="N",
                   help="record (and serve) every N-th camera frame in every run, the baseline included")
    p.add_argument("--clients", default=",".join(CLIENTS[:3]),
                   help=f"comma-separated runs, in order, from {', '.join(CLIENTS)} (default: the first three)")
    p.add_argument("--repeat", type=positive_int, default=1, help="run the list this many times, interleaved")
    p.add_argument("--json", default="build/live_probe.json", help="where to write the figures")
    args = p.parse_args(argv)
    runs = [c.strip() for c in args.clients.split(",")]
    if not set(runs) <= set(CLIENTS):
        p.error(f"argument --clients: expected some of {', '.join(CLIENTS)}, got {args.clients!r}")
    rows = []
    with tempfile.TemporaryDirectory(prefix="live-probe-") as out_dir:
        for clients in runs * args.repeat:
            print(f"real-time run of {args.duration:g} s, live clients: {clients} …", file=sys.stderr, flush=True)
            rows.append(asyncio.run(probe_run(args.duration, clients, out_dir, args.camera_frames)))
    os.makedirs(os.path.dirname(args.json) or ".", exist_ok=True)
    with open(args.json, "w") as fh:
        strict_json.dump({"duration_s": args.duration, "camera_frames": args.camera_frames, "runs": rows,
                          "load_avg_1m": os.getloadavg()[0]}, fh, indent=2)
    for row in rows:
        print("  " + "  ".join(f"{k}={v}" for k, v in row.items()))
    ok = all(meets_target(r) for r in rows)
    print("live targets met" if ok else f"live targets NOT met (≥ {TARGET_HZ:g} Hz of /tick and /tf, no deadline miss)")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())

"""One directory per run, a `latest` pointer, and retention.

<root>/<YYYYmmddTHHMMSSZ>-<6 hex>/  telemetry.mcap  events.jsonl  config.yaml  policy_card.json  summary.json
<root>/latest -> <that name>   (a symlink; on filesystems without symlinks, a file holding the name)

Names sort chronologically, so retention and `latest_run` need no metadata. The wall clock is read here
only to name the directory; the control loop never sees it.
"""

from __future__ import annotations

import os
import re
import secrets
import shutil
from collections.abc import Callable
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import structlog

from firmware_py import strict_json
from firmware_py.atomic_file import replace_symlink, write_text_atomic

from .mcap_log import TelemetryWriter

RUN_NAME = re.compile(r"^\d{8}T\d{6}Z-[0-9a-f]{6}$")
LATEST = "latest"
_log = structlog.get_logger("telemetry")


class RunDirectory:
    TELEMETRY = "telemetry.mcap"
    EVENTS = "events.jsonl"
    CONFIG = "config.yaml"
    POLICY_CARD = "policy_card.json"
    SUMMARY = "summary.json"

    def __init__(self, path: str | os.PathLike) -> None:
        self.path = Path(path)

    @classmethod
    def create(cls, root_dir: str | os.PathLike, now: datetime | Callable[[], datetime] | None = None, *,
               config_path: str | os.PathLike | None = None, policy_card: dict | str | os.PathLike | None = None,
               update_latest: bool = True) -> RunDirectory:
        """Make a new run directory (raises OSError if root_dir is unusable: this runs before the loop,
        and the daemon decides whether to run without logs)."""
        stamp = now() if callable(now) else now or datetime.now(UTC)
        if stamp.tzinfo is not None:
            stamp = stamp.astimezone(UTC)
        root = Path(root_dir)
        root.mkdir(parents=True, exist_ok=True)
        for _ in range(16):  # same second, same random id: vanishingly rare, but retry rather than share
            p = root / f"{stamp:%Y%m%dT%H%M%SZ}-{secrets.token_hex(3)}"
            try:
                p.mkdir()
                break
            except FileExistsError:
                continue
        else:
            raise FileExistsError(f"could not create a unique run directory under {root}")
        run = cls(p)
        if config_path is not None:
            run.copy_config(config_path)
        if policy_card is not None:
            run.write_policy_card(policy_card)
        if update_latest:
            set_latest(root, p)
        return run

    @property
    def name(self) -> str:
        return self.path.name

    @property
    def telemetry_path(self) -> Path:
        return self.path / self.TELEMETRY

    @property
    def events_path(self) -> Path:
        return self.path / self.EVENTS

    @property
    def summary_path(self) -> Path:
        return self.path / self.SUMMARY

    def open_telemetry(self, **kw: Any) -> TelemetryWriter:
        return TelemetryWriter(self.telemetry_path, **kw)

    def copy_config(self, src: str | os.PathLike) -> Path:
        dst = self.path / self.CONFIG
        shutil.copyfile(src, dst)
        return dst

    def write_policy_card(self, card: dict | str | os.PathLike) -> Path:
        dst = self.path / self.POLICY_CARD
        if isinstance(card, dict):
            write_text_atomic(dst, strict_json.dumps(card, indent=2, default=str) + "\n")
        else:
            shutil.copyfile(card, dst)
        return dst

    def write_summary(self, summary: dict) -> bool:
        """Written at the end and again on every safe stop (atomic replace). False on failure, never raises:
        this runs on the shutdown path."""
        try:
            write_text_atomic(self.summary_path, strict_json.dumps(summary, indent=2, default=str) + "\n")
            return True
        except OSError as exc:
            _log.warning("summary.json not written", path=str(self.summary_path), error=repr(exc))
            return False


def set_latest(root: Path, run: Path) -> None:
    """Point <root>/latest at run, atomically (tmp + rename), as a relative symlink or a pointer file."""
    try:
        try:
            replace_symlink(root / LATEST, run.name)
        except OSError:  # e.g. FAT/exFAT USB stick: fall back to a plain file holding the name
            write_text_atomic(root / LATEST, run.name + "\n")
    except OSError as exc:
        _log.warning("could not update latest pointer", root=str(root), error=repr(exc))


def latest_run(root_dir: str | os.PathLike) -> Path | None:
    """The run `latest` names (symlink or pointer file), else the newest run directory, else None."""
    named = _latest_pointer(Path(root_dir))
    if named is not None:
        return named
    runs = list_runs(root_dir)
    return runs[-1] if runs else None


def _latest_pointer(root: Path) -> Path | None:
    link = root / LATEST
    try:
        name = os.readlink(link) if link.is_symlink() else link.read_text().strip() if link.is_file() else ""
    except OSError:
        return None
    name = Path(name).name
    return root / name if RUN_NAME.match(name) and (root / name).is_dir() else None


def list_runs(root_dir: str | os.PathLike) -> list[Path]:
    """Run directories, oldest first. Only names of our pattern: nothing else under root is ever touched."""
    root = Path(root_dir)
    if not root.is_dir():
        return []
    return sorted(p for p in root.iterdir() if RUN_NAME.match(p.name) and p.is_dir() and not p.is_symlink())


def _size(p: Path) -> int:
    total = 0
    for dirpath, _dirs, files in os.walk(p):
        for f in files:
            try:
                total += os.lstat(os.path.join(dirpath, f)).st_size
            except OSError:
                pass
    return total


def runs_size_bytes(root_dir: str | os.PathLike, exclude: str | os.PathLike | None = None) -> int:
    """Bytes the run directories under root hold, `exclude` (the current run) left out."""
    skip = Path(exclude).resolve() if exclude is not None else None
    return sum(_size(p) for p in list_runs(root_dir) if p.resolve() != skip)


def prune_runs(root_dir: str | os.PathLike, keep_count: int | None = None, max_total_mb: float | None = None,
               current: str | os.PathLike | RunDirectory | None = None) -> list[Path]:
    """Delete the oldest runs until at most keep_count remain and all runs total ≤ max_total_mb.
    Never deletes `current` nor the run `latest` points to (even if that breaks a limit). Returns the
    deleted paths."""
    runs = list_runs(root_dir)
    protected = set()
    if current is not None:
        protected.add(Path(current.path if isinstance(current, RunDirectory) else current).resolve())
    lat = _latest_pointer(Path(root_dir))
    if lat is not None:
        protected.add(lat.resolve())
    sizes = {p: _size(p) for p in runs} if max_total_mb is not None else {}
    total = sum(sizes.values())
    remaining = len(runs)
    deleted = []
    for p in runs:  # oldest first
        over_count = keep_count is not None and remaining > keep_count
        over_size = max_total_mb is not None and total > max_total_mb * 1e6
        if not (over_count or over_size):
            break
        if p.resolve() in protected:
            continue
        try:
            shutil.rmtree(p)
        except OSError as exc:
            _log.warning("could not delete old run", path=str(p), error=repr(exc))
            continue
        deleted.append(p)
        remaining -= 1
        total -= sizes.get(p, 0)
    if deleted:
        _log.info("pruned old runs", count=len(deleted), kept=remaining)
    return deleted


def resolve_runs_root(configured: str | os.PathLike | None = None, environ: dict | None = None) -> Path:
    """Where runs go: the config's logging.run_root_dir, else $STATE_DIRECTORY/runs (systemd sets it from
    StateDirectory=), else ./runs."""
    env = os.environ if environ is None else environ
    if configured:
        return Path(configured)
    state = env.get("STATE_DIRECTORY")
    if state:
        return Path(state.split(":")[0]) / "runs"
    return Path("runs")

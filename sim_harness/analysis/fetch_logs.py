"""Copy runs from the robot into logs/: new runs and runs that grew since the last copy, resumably.

    python -m sim_harness.analysis.fetch_logs SRC [--dest logs] [--rsh CMD] [--no-rsync] [--dry-run]

SRC says where the runs are:
  user@host            the robot's user@host:/var/lib/snake-controller/runs/ (the service's StateDirectory)
  user@host:/some/dir  that directory on the robot
  /some/dir, ./dir     a local directory (tests, a USB stick, a harness run root)

What is copied: run directories named <YYYYmmddTHHMMSSZ>-<6 hex>/ and the `latest` pointer, nothing else.
- telemetry.mcap and events.jsonl only ever grow (append-only writers), so they go with rsync
  --append-verify: a file that grew since the last fetch, or whose copy was interrupted, is resumed where
  the local copy ends, and the whole file is checksummed afterwards (sent again if the local part differs).
- config.yaml, policy_card.json and summary.json are small and replaced atomically on the robot
  (summary.json on every safe stop), so they are copied whole whenever size or mtime differ.
- Nothing local is ever deleted (no --delete): runs pruned on the robot stay in logs/.

Without rsync (here or on the robot) the same rules run in Python over plain ssh (find, head, tail and
sha256sum on the robot): slower, same result. --no-rsync forces that path.
"""
from __future__ import annotations

import argparse
import hashlib
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from firmware_py.atomic_file import atomic_path, replace_symlink
from firmware_py.cli_args import EXIT_BAD_INPUT, OneLineParser
from firmware_py.telemetry.rundir import LATEST, RUN_NAME

DEFAULT_REMOTE_DIR = "/var/lib/snake-controller/runs"
APPEND_ONLY = ("telemetry.mcap", "events.jsonl")
# RUN_NAME (^\d{8}T\d{6}Z-[0-9a-f]{6}$) as an rsync glob
RUN_GLOB = "[0-9]" * 8 + "T" + "[0-9]" * 6 + "Z-" + "[0-9a-f]" * 6
RSYNC_REMOTE_MISSING = 127  # "rsync error: remote command not found"
RSYNC_VANISHED = 24  # a source file vanished during the transfer (retention on the robot): not an error
_CHUNK = 1 << 20


class FetchError(RuntimeError):
    pass


@dataclass(frozen=True)
class Source:
    host: str | None  # None: a local directory
    path: str

    def __str__(self) -> str:
        return f"{self.host}:{self.path}" if self.host else self.path


def parse_source(text: str) -> Source:
    text = text.strip()
    if not text:
        raise ValueError("empty source: give user@host, user@host:/dir or a local directory")
    if text.startswith(("/", "./", "../", "~")) or text in (".", "..") or Path(text).is_dir():
        return Source(None, os.path.expanduser(text))
    if ":" in text:
        host, path = text.split(":", 1)
        return Source(host, path or DEFAULT_REMOTE_DIR)
    return Source(text, DEFAULT_REMOTE_DIR)


@dataclass
class FetchResult:
    method: str  # "rsync" | "python"
    new_runs: list[str] = field(default_factory=list)
    files: list[tuple[str, int, int]] = field(default_factory=list)  # (relative path, size, bytes sent)
    notes: list[str] = field(default_factory=list)

    @property
    def bytes(self) -> int:
        return sum(b for _, _, b in self.files)

    def text(self, dest: Path) -> str:
        runs = sorted({f.split("/", 1)[0] for f, _, _ in self.files if "/" in f})
        head = (f"{dest}/: {len(self.new_runs)} new run(s), {len(runs)} run(s) with new data, "
                f"{len(self.files)} file(s), {self.bytes / 1e6:.2f} MB transferred [{self.method}]")
        lines = [head]
        lines += [f"  {r}{'  (new)' if r in self.new_runs else ''}" for r in runs]
        lines += [f"  note: {n}" for n in self.notes]
        return "\n".join(lines)


def _is_run_file(rel: str) -> bool:
    parts = rel.split("/")
    return len(parts) == 2 and bool(RUN_NAME.match(parts[0])) and not parts[1].startswith(".")


# ------------------------------------------------------------------------------------------------ rsync
def rsync_commands(src: Source, dest: Path, rsh: str = "ssh", dry_run: bool = False) -> list[list[str]]:
    """Two passes: the append-only files resumable with --append-verify, then the small files whole."""
    base = ["rsync", "-rlt", "--partial", "--prune-empty-dirs", "--out-format=%i|%n|%l|%b"]
    if dry_run:
        base.append("--dry-run")
    if src.host:
        base += ["-e", rsh]
        spec = f"{src.host}:{src.path.rstrip('/')}/"
    else:
        spec = f"{str(Path(src.path)).rstrip('/')}/"
    target = f"{dest}/"
    grow = base + ["--append-verify", f"--include=/{RUN_GLOB}/",
                   *[f"--include=/{RUN_GLOB}/{n}" for n in APPEND_ONLY], "--exclude=*", spec, target]
    whole = base + [f"--include=/{LATEST}", f"--include=/{RUN_GLOB}/",
                    *[f"--exclude=/{RUN_GLOB}/{n}" for n in APPEND_ONLY], "--exclude=.*",
                    f"--include=/{RUN_GLOB}/*", "--exclude=*", spec, target]
    return [grow, whole]


def _parse_rsync_output(out: str, result: FetchResult) -> None:
    for line in out.splitlines():
        parts = line.split("|")
        if len(parts) != 4:
            continue
        item, name, length, sent = parts
        if item.startswith("cd+") and RUN_NAME.match(name.rstrip("/")):
            if name.rstrip("/") not in result.new_runs:
                result.new_runs.append(name.rstrip("/"))
        elif item[:2] in (">f", "cL"):
            result.files.append((name, int(length or 0), int(sent or 0)))


def fetch_rsync(src: Source, dest: Path, rsh: str = "ssh", dry_run: bool = False) -> FetchResult:
    result = FetchResult("rsync")
    for cmd in rsync_commands(src, dest, rsh, dry_run):
        proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
        _parse_rsync_output(proc.stdout, result)
        if proc.returncode == RSYNC_VANISHED:
            result.notes.append("some files vanished on the source during the copy (retention); run again")
        elif proc.returncode != 0:
            err = FetchError(f"rsync failed (exit {proc.returncode}): {proc.stderr.strip()}")
            err.returncode = proc.returncode
            raise err
    return result


# ------------------------------------------------------------------------------ without rsync (python)
@dataclass(frozen=True)
class Entry:
    rel: str
    kind: str  # "f" file | "l" symlink
    size: int
    mtime: float
    link: str = ""


class _LocalSide:
    def __init__(self, root: str):
        self.root = Path(root)

    def list(self) -> list[Entry]:
        if not self.root.is_dir():
            raise FetchError(f"{self.root}: no such directory")
        out = []
        for p in sorted(self.root.iterdir()):
            if p.name == LATEST:
                st = p.lstat()
                out.append(Entry(LATEST, "l", 0, st.st_mtime, os.readlink(p)) if p.is_symlink()
                           else Entry(LATEST, "f", st.st_size, st.st_mtime))
            elif RUN_NAME.match(p.name) and p.is_dir() and not p.is_symlink():
                for f in sorted(p.iterdir()):
                    if f.is_file() and not f.is_symlink() and _is_run_file(f"{p.name}/{f.name}"):
                        st = f.stat()
                        out.append(Entry(f"{p.name}/{f.name}", "f", st.st_size, st.st_mtime))
        return out

    def read(self, rel: str, offset: int, count: int):
        with open(self.root / rel, "rb") as fh:
            fh.seek(offset)
            while count > 0:
                block = fh.read(min(_CHUNK, count))
                if not block:
                    break
                count -= len(block)
                yield block

    def sha256(self, rel: str, count: int) -> str:
        h = hashlib.sha256()
        for block in self.read(rel, 0, count):
            h.update(block)
        return h.hexdigest()


class _RemoteSide:
    """The robot over ssh: one connection shared by all commands (OpenSSH ControlMaster)."""

    def __init__(self, host: str, root: str, rsh: str):
        self.host, self.root = host, root.rstrip("/") or "/"
        self.rsh = shlex.split(rsh)
        self._ctl = None
        if os.path.basename(self.rsh[0]) == "ssh":
            self._ctl = tempfile.mkdtemp(prefix="fetch-logs-ssh-")
            self.rsh += ["-o", "ControlMaster=auto", "-o", f"ControlPath={self._ctl}/%C", "-o", "ControlPersist=30"]

    def close(self) -> None:
        if self._ctl:
            subprocess.run([*self.rsh, "-O", "exit", self.host], capture_output=True, check=False)
            shutil.rmtree(self._ctl, ignore_errors=True)
            self._ctl = None

    def _cmd(self, script: str) -> list[str]:
        return [*self.rsh, self.host, script]

    def _path(self, rel: str) -> str:
        return shlex.quote(f"{self.root}/{rel}")

    def list(self) -> list[Entry]:
        script = (f"cd {shlex.quote(self.root)} && find . -mindepth 1 -maxdepth 2 \\( -type f -o -type l \\) "
                  "-printf '%y\\t%s\\t%T@\\t%P\\t%l\\n'")
        proc = subprocess.run(self._cmd(script), capture_output=True, text=True, check=False)
        if proc.returncode != 0:
            raise FetchError(f"listing {self.host}:{self.root} failed (exit {proc.returncode}): "
                             f"{proc.stderr.strip()}")
        out = []
        for line in proc.stdout.splitlines():
            parts = line.split("\t")
            if len(parts) != 5:
                continue
            kind, size, mtime, rel, link = parts
            if rel == LATEST:
                out.append(Entry(LATEST, kind, int(size), float(mtime), link))
            elif kind == "f" and _is_run_file(rel):
                out.append(Entry(rel, "f", int(size), float(mtime)))
        return sorted(out, key=lambda e: e.rel)

    def read(self, rel: str, offset: int, count: int):
        script = f"tail -c +{offset + 1} {self._path(rel)} | head -c {count}"
        with subprocess.Popen(self._cmd(script), stdout=subprocess.PIPE, stderr=subprocess.PIPE) as proc:
            while block := proc.stdout.read(_CHUNK):
                yield block
            err = proc.stderr.read().decode(errors="replace")
        if proc.returncode != 0:
            raise FetchError(f"reading {self.host}:{self.root}/{rel} failed: {err.strip()}")

    def sha256(self, rel: str, count: int) -> str:
        proc = subprocess.run(self._cmd(f"head -c {count} {self._path(rel)} | sha256sum"),
                              capture_output=True, text=True, check=False)
        if proc.returncode != 0 or not proc.stdout.split():
            raise FetchError(f"checksum of {self.host}:{self.root}/{rel} failed: {proc.stderr.strip()}")
        return proc.stdout.split()[0]


def _write_new(side, e: Entry, dst: Path) -> int:
    """Whole file into a temporary beside dst, then rename: an interrupted copy leaves dst as it was."""
    n = 0
    with atomic_path(dst, suffix=".fetch-tmp") as tmp:
        with open(tmp, "wb") as fh:
            for block in side.read(e.rel, 0, e.size):
                fh.write(block)
                n += len(block)
        os.utime(tmp, (e.mtime, e.mtime))
    return n


def _append(side, e: Entry, dst: Path, have: int) -> int:
    """Resume in place (like rsync --append-verify): keep the local prefix if it matches, else send again."""
    h = hashlib.sha256()
    with open(dst, "rb") as fh:
        while block := fh.read(_CHUNK):
            h.update(block)
    if h.hexdigest() != side.sha256(e.rel, have):
        return _write_new(side, e, dst)
    n = 0
    with open(dst, "ab") as fh:  # written as it arrives: an interrupted copy is resumed next time
        for block in side.read(e.rel, have, e.size - have):
            fh.write(block)
            n += len(block)
    os.utime(dst, (e.mtime, e.mtime))
    return n


def fetch_python(src: Source, dest: Path, rsh: str = "ssh", dry_run: bool = False) -> FetchResult:
    result = FetchResult("python")
    side = _RemoteSide(src.host, src.path, rsh) if src.host else _LocalSide(src.path)
    try:
        entries = side.list()
        runs_before = {p.name for p in dest.iterdir()} if dest.is_dir() else set()
        for e in entries:
            if e.kind == "l":  # the latest pointer as a symlink
                _fetch_link(e, dest, result, dry_run)
            elif not _up_to_date(e, dest / e.rel, result):
                _fetch_file(side, e, dest, runs_before, result, dry_run)
    finally:
        if isinstance(side, _RemoteSide):
            side.close()
    return result


def _fetch_link(e: Entry, dest: Path, result: FetchResult, dry_run: bool) -> None:
    dst = dest / e.rel
    if dst.is_symlink() and os.readlink(dst) == e.link:
        return
    result.files.append((e.rel, len(e.link), 0))
    if not dry_run:
        dest.mkdir(parents=True, exist_ok=True)
        replace_symlink(dst, e.link)


def _up_to_date(e: Entry, dst: Path, result: FetchResult) -> bool:
    """Nothing to copy: an append-only file as long as the source's (or longer: noted, left alone), any other
    file of the source's size and modification time."""
    have = dst.stat().st_size if dst.is_file() else None
    if dst.name in APPEND_ONLY and have is not None:
        if have > e.size:
            result.notes.append(f"{e.rel}: local copy is longer than the source; left alone")
        return have >= e.size
    return have == e.size and int(dst.stat().st_mtime) == int(e.mtime)


def _fetch_file(side, e: Entry, dest: Path, runs_before: set[str], result: FetchResult, dry_run: bool) -> None:
    dst = dest / e.rel
    run = e.rel.split("/", 1)[0]
    if RUN_NAME.match(run) and run not in runs_before and run not in result.new_runs:
        result.new_runs.append(run)
    if dry_run:
        result.files.append((e.rel, e.size, 0))
        return
    dst.parent.mkdir(parents=True, exist_ok=True)
    have = dst.stat().st_size if dst.is_file() else None
    sent = _append(side, e, dst, have) if dst.name in APPEND_ONLY and have else _write_new(side, e, dst)
    result.files.append((e.rel, e.size, sent))


# ----------------------------------------------------------------------------------------------- entry
def fetch(src: str | Source, dest: str | os.PathLike = "logs", rsh: str | None = None, use_rsync: bool = True,
          dry_run: bool = False, say=print) -> FetchResult:
    source = parse_source(src) if isinstance(src, str) else src
    dest = Path(dest)
    rsh = rsh or os.environ.get("RSYNC_RSH") or "ssh"
    if not source.host and not Path(source.path).is_dir():
        raise FetchError(f"{source.path}: no such directory")
    if not dry_run:
        dest.mkdir(parents=True, exist_ok=True)
    if use_rsync and shutil.which("rsync") is None:
        say("fetch_logs: rsync not found (Debian/Ubuntu: apt-get install rsync; `make install` does it); "
            "copying without it (slower, same result)")
        use_rsync = False
    if use_rsync:
        try:
            return fetch_rsync(source, dest, rsh, dry_run)
        except FetchError as exc:
            # 127 when the remote shell reports it; 12 ("connection unexpectedly closed") when the remote side
            # dies before rsync notices why: the message names the missing command either way
            missing = getattr(exc, "returncode", None) == RSYNC_REMOTE_MISSING or "rsync: not found" in str(exc) \
                or "rsync: command not found" in str(exc)
            if not missing:
                raise
            say(f"fetch_logs: rsync is not installed on {source.host} (apt-get install rsync there); "
                "copying over plain ssh instead")
    return fetch_python(source, dest, rsh, dry_run)


def main(argv=None) -> int:
    p = OneLineParser(prog="python -m sim_harness.analysis.fetch_logs", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("src", metavar="SRC", help="user@host | user@host:/dir | /local/dir")
    p.add_argument("--dest", default="logs", help="local directory that collects the runs (default: logs)")
    p.add_argument("--rsh", help="remote shell command (default: $RSYNC_RSH or ssh), e.g. 'ssh -p 2222'")
    p.add_argument("--no-rsync", action="store_true", help="copy in Python over ssh even if rsync is there")
    p.add_argument("--dry-run", action="store_true", help="show what would be copied; change nothing")
    args = p.parse_args(argv)
    try:
        res = fetch(args.src, args.dest, rsh=args.rsh, use_rsync=not args.no_rsync, dry_run=args.dry_run,
                    say=lambda m: print(m, file=sys.stderr))
    except ValueError as exc:  # SRC not in any accepted form: bad input
        print(f"fetch_logs: error: SRC: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except (FetchError, OSError) as exc:
        print(f"fetch_logs: error: {exc}", file=sys.stderr)
        return 1
    print(res.text(Path(args.dest)))
    return 0


if __name__ == "__main__":
    sys.exit(main())

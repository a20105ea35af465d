"""Which code a run ran: the checkout's HEAD commit id, read from .git itself (the robot has no git binary).

The one reader of it: the daemon stamps each run's MCAP `run` record with it (firmware_py.daemon.session), and
training and export stamp run.json and the model card with the same (policies.train, policies.export).
"""
from __future__ import annotations

from pathlib import Path

REPO_DIR = Path(__file__).resolve().parents[1]
UNKNOWN = "unknown"


def git_commit(repo: Path = REPO_DIR) -> str:
    """HEAD's commit id in the checkout at `repo` (a worktree and packed refs followed); "unknown" outside one."""
    try:
        git_dir = _git_dir(repo)
        head = (git_dir / "HEAD").read_text().strip()
        if not head.startswith("ref:"):
            return head  # a detached HEAD holds the id itself
        return _resolve_ref(git_dir, head.split(":", 1)[1].strip())
    except (OSError, IndexError, LookupError):
        return UNKNOWN


def _git_dir(repo: Path) -> Path:
    git = repo / ".git"
    if git.is_file():  # a worktree: "gitdir: PATH", PATH absolute or relative to the checkout
        git = repo / git.read_text().split(":", 1)[1].strip()
    return git


def _resolve_ref(git_dir: Path, ref: str) -> str:
    """The id a ref names: a loose ref (the worktree's own, or the shared one), else the packed refs."""
    common = git_dir
    if (git_dir / "commondir").is_file():  # a worktree's refs live in the main repository's .git
        common = git_dir / (git_dir / "commondir").read_text().strip()
    for base in (git_dir, common):
        if (base / ref).is_file():
            return (base / ref).read_text().strip()
    for line in (common / "packed-refs").read_text().splitlines():
        if line.endswith(" " + ref) and not line.startswith(("#", "^")):
            return line.split()[0]
    raise LookupError(ref)

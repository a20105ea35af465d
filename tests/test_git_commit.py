"""firmware_py.git_commit: the commit id a run is stamped with, read from .git without the git binary."""
from __future__ import annotations

import shutil
import subprocess

import pytest

from firmware_py.git_commit import REPO_DIR, UNKNOWN, git_commit

ID_A, ID_B = "a" * 40, "b" * 40


@pytest.mark.skipif(shutil.which("git") is None, reason="needs the git binary to compare with")
def test_the_checkout_the_tests_run_in_gives_what_git_says():
    """This checkout may be a worktree (.git a file) with its branch a loose or a packed ref: git agrees."""
    said = subprocess.run(["git", "-C", str(REPO_DIR), "rev-parse", "HEAD"], capture_output=True, text=True,
                          check=True).stdout.strip()
    assert git_commit() == said


def test_a_worktree_with_a_packed_branch_and_a_detached_head(tmp_path):
    main_git = tmp_path / "repo" / ".git"
    (main_git / "worktrees" / "wt").mkdir(parents=True)
    (main_git / "packed-refs").write_text(f"# pack-refs with: peeled\n{ID_A} refs/heads/main\n^{ID_B}\n")
    (main_git / "HEAD").write_text("ref: refs/heads/main\n")
    wt_git = main_git / "worktrees" / "wt"
    (wt_git / "commondir").write_text("../..\n")
    (wt_git / "HEAD").write_text("ref: refs/heads/main\n")
    worktree = tmp_path / "wt"
    worktree.mkdir()
    (worktree / ".git").write_text(f"gitdir: {wt_git}\n")
    assert git_commit(tmp_path / "repo") == ID_A and git_commit(worktree) == ID_A
    (wt_git / "HEAD").write_text(ID_B + "\n")  # detached
    assert git_commit(worktree) == ID_B


def test_outside_a_checkout_or_with_a_dangling_ref_it_is_unknown(tmp_path):
    assert git_commit(tmp_path) == UNKNOWN
    (tmp_path / ".git").mkdir()
    (tmp_path / ".git" / "HEAD").write_text("ref: refs/heads/gone\n")
    assert git_commit(tmp_path) == UNKNOWN

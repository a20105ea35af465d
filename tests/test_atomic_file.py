"""firmware_py.atomic_file: the one way a file is replaced (summaries, intrinsics, an edited config, fetched logs)."""
from __future__ import annotations

import os
import stat

import pytest

from firmware_py.atomic_file import atomic_path, replace_symlink, write_text_atomic


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


def test_a_new_file_has_the_usual_permissions_and_a_replaced_one_keeps_its_own(tmp_path):
    new = tmp_path / "sub" / "summary.json"  # the folder is made too
    write_text_atomic(new, "{}\n")
    assert new.read_text() == "{}\n" and _mode(new) == 0o666 & ~_umask()  # readable by whoever copies the run
    old = tmp_path / "robot.yaml"
    old.write_text("a: 1\n")
    os.chmod(old, 0o640)
    write_text_atomic(old, "a: 2\n")
    assert old.read_text() == "a: 2\n" and _mode(old) == 0o640
    assert sorted(p.name for p in tmp_path.iterdir()) == ["robot.yaml", "sub"]  # no temporary left


def test_an_error_while_writing_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "intrinsics.yaml"
    target.write_text("old\n")
    with pytest.raises(ValueError, match="does not validate"), atomic_path(target, suffix=".tmp.yaml") as tmp:
        assert tmp.endswith(".tmp.yaml") and os.path.basename(tmp).startswith(".intrinsics.yaml.")
        with open(tmp, "w") as fh:
            fh.write("half a fi")
        raise ValueError("does not validate")
    assert target.read_text() == "old\n" and [p.name for p in tmp_path.iterdir()] == ["intrinsics.yaml"]


def test_a_symlink_is_swapped_in_one_step(tmp_path):
    link = tmp_path / "latest"
    replace_symlink(link, "run-a")
    replace_symlink(link, "run-b")
    assert os.readlink(link) == "run-b" and [p.name for p in tmp_path.iterdir()] == ["latest"]

"""Replacing a file so that a reader, a crash or a power cut sees the old file or the new one, never half of one.

The one way the project writes a file in place (run summaries, intrinsics, camera_info, an edited config, a
fetched log): the new content goes to a temporary file beside the target (same filesystem, so the rename is
atomic), is fsynced, then renamed over the target; on any error the temporary is removed and the target is
untouched. The new file has the permissions of the one it replaces, or a new file's usual ones (0666 less the
umask; not mkstemp's 0600, which would hide a run's files from the user who copies them off the robot).
`atomic_path` hands out the temporary's name, for writers that open the file themselves (OpenCV's FileStorage,
a validation that reads it back before it replaces anything).
"""
from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Iterator


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, *, suffix: str = ".tmp") -> Iterator[str]:
    """Yield a temporary path beside `path` (hidden, ending in `suffix`: for a writer that picks its format
    from the name); when the block ends without an exception, fsync it and rename it over `path`, else remove
    it. The folder is made if missing."""
    target = os.fspath(path)
    directory, name = os.path.split(os.path.abspath(target))
    os.makedirs(directory, exist_ok=True)
    tmp = _new_file(directory, f".{name}.", suffix)
    try:
        yield tmp
        with open(tmp, "rb") as fh:  # on disk before the rename: a power cut leaves the old file or the new
            os.fsync(fh.fileno())
        if os.path.exists(target):
            os.chmod(tmp, os.stat(target).st_mode & 0o7777)
        os.replace(tmp, target)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _new_file(directory: str, prefix: str, suffix: str) -> str:
    """An empty file of a name nobody else holds, created with the usual permissions (0666 less the umask)."""
    while True:
        path = os.path.join(directory, f"{prefix}{secrets.token_hex(4)}{suffix}")
        try:
            os.close(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
            return path
        except FileExistsError:
            continue  # 1 in 4 billion: another name


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    """`path` replaced by `text` (UTF-8), atomically and durably."""
    with atomic_path(path) as tmp, open(tmp, "w", encoding="utf-8") as fh:
        fh.write(text)


def replace_symlink(link: str | os.PathLike, target: str) -> None:
    """Point the symlink `link` at `target` atomically (a new link beside it, renamed over it): a reader sees
    the old target or the new one, never no link. Raises OSError where the filesystem has no symlinks."""
    link = os.fspath(link)
    directory, name = os.path.split(link)
    tmp = os.path.join(directory, f".{name}.tmp-{os.getpid()}")
    if os.path.lexists(tmp):
        os.unlink(tmp)
    os.symlink(target, tmp)
    try:
        os.replace(tmp, link)
    except OSError:
        os.unlink(tmp)
        raise

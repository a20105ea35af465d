"""The one error for a file the user gave us that cannot be used (intrinsics, a marker map, …).

Its message is the one line the user sees: the file, the key at fault (when one is) and the problem. The
kinds subclass it (localization.intrinsics.IntrinsicsError, localization.marker_map.MarkerMapError), so a CLI
catches InputFileError once and exits 2; a caller that cares which file kind failed catches the subclass.
"""
from __future__ import annotations


class InputFileError(ValueError):
    def __init__(self, path: str, key: str | None, problem: str) -> None:
        self.path, self.key, self.problem = path, key, problem
        where = f"{path}: key '{key}'" if key else path
        super().__init__(f"{where}: {problem}")

"""`make lint`: no function longer than the team's limit (50 lines, from its `def` to its last line).

    python tools/check_function_length.py [PATH ...]

Reads `[tool.function-length]` in pyproject.toml: `max-lines`, the `paths` checked when none is given, and
`allow`, a table "path::Qualified.name" = "why it may be longer" (phase 2 of issue 25 empties it). ruff's PLR0915
counts statements, not lines, so a long function of few statements (a table, a long call) passes it; this
counts what a reader scrolls through: decorators left out, the docstring, comments and blank lines counted. A
nested function counts in its own right and within the function around it.

Exit 0 when every function is within the limit and every allow-list entry is still needed; 1 with one line per
offender (`path:line: name is N lines (limit M)`) or stale entry; 2 on a bad pyproject.toml or path.
"""
from __future__ import annotations

import argparse
import ast
import sys
import tomllib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PYPROJECT = REPO / "pyproject.toml"
SECTION = "function-length"


@dataclass(frozen=True)
class Limits:
    max_lines: int
    paths: tuple[str, ...]
    allow: dict[str, str]  # "path::Qualified.name" → why


@dataclass(frozen=True)
class Function:
    path: str  # relative to the repository
    qualname: str
    line: int
    lines: int

    @property
    def key(self) -> str:
        return f"{self.path}::{self.qualname}"


class BadInput(Exception):
    """A bad pyproject.toml section or path: the one line the user sees."""


def read_limits(pyproject: Path = PYPROJECT) -> Limits:
    try:
        section = tomllib.loads(pyproject.read_text(encoding="utf-8"))["tool"][SECTION]
    except (OSError, tomllib.TOMLDecodeError, KeyError) as exc:
        raise BadInput(f"{pyproject}: [tool.{SECTION}]: cannot read it ({exc!r})") from None
    max_lines, paths, allow = section.get("max-lines"), section.get("paths"), section.get("allow", {})
    if isinstance(max_lines, bool) or not isinstance(max_lines, int) or max_lines < 1:
        raise BadInput(f"{pyproject}: tool.{SECTION}.max-lines: expected a whole number ≥ 1, got {max_lines!r}")
    if not isinstance(paths, list) or not all(isinstance(p, str) for p in paths):
        raise BadInput(f"{pyproject}: tool.{SECTION}.paths: expected a list of folders, got {paths!r}")
    if not isinstance(allow, dict) or not all(isinstance(v, str) and v.strip() for v in allow.values()):
        raise BadInput(f'{pyproject}: tool.{SECTION}.allow: expected "path::name" = "reason" entries, got {allow!r}')
    return Limits(max_lines, tuple(paths), dict(allow))


def functions(path: Path) -> Iterator[Function]:
    """Every function and method in the file, with its qualified name and its length in lines."""
    rel = path.resolve().relative_to(REPO).as_posix() if path.resolve().is_relative_to(REPO) else str(path)
    try:
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    except (OSError, SyntaxError, UnicodeDecodeError) as exc:
        raise BadInput(f"{path}: cannot parse it ({exc})") from None
    yield from _walk(tree, rel, "")


def _walk(node: ast.AST, rel: str, prefix: str) -> Iterator[Function]:
    for child in ast.iter_child_nodes(node):
        if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
            name = f"{prefix}{child.name}"
            yield Function(rel, name, child.lineno, (child.end_lineno or child.lineno) - child.lineno + 1)
            yield from _walk(child, rel, f"{name}.")
        elif isinstance(child, ast.ClassDef):
            yield from _walk(child, rel, f"{prefix}{child.name}.")
        else:
            yield from _walk(child, rel, prefix)


def python_files(paths: list[str]) -> list[Path]:
    out: list[Path] = []
    for p in paths:
        path = Path(p) if Path(p).is_absolute() else REPO / p
        if path.is_file():
            out.append(path)
        elif path.is_dir():
            out.extend(sorted(f for f in path.rglob("*.py") if "__pycache__" not in f.parts))
        else:
            raise BadInput(f"{p}: no such file or folder")
    return out


def problems(limits: Limits, files: list[Path]) -> list[str]:
    """One line per function over the limit that the allow-list does not name, and per stale allow-list entry
    (its function gone or within the limit again) among the files checked."""
    out, checked, long_ones = [], set(), set()
    for path in files:
        for fn in functions(path):
            checked.add(fn.path)
            if fn.lines > limits.max_lines:
                long_ones.add(fn.key)
                if fn.key not in limits.allow:
                    out.append(f"{fn.path}:{fn.line}: {fn.qualname} is {fn.lines} lines (limit {limits.max_lines})")
    for key in sorted(limits.allow):
        if key.split("::")[0] in checked and key not in long_ones:
            out.append(f"{PYPROJECT.name}: tool.{SECTION}.allow: {key} is within the limit or gone: drop the entry")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python tools/check_function_length.py", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("paths", nargs="*", metavar="PATH", help="files or folders (default: the configured paths)")
    args = ap.parse_args(argv)
    try:
        limits = read_limits()
        found = problems(limits, python_files(args.paths or list(limits.paths)))
    except BadInput as exc:
        print(f"check_function_length: error: {exc}", file=sys.stderr)
        return 2
    for line in found:
        print(line)
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main())

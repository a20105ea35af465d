"""How much of a package is type-annotated: the fraction of its functions that are fully annotated.

    python tools/annotation_coverage.py [PACKAGE ...] [--min FRACTION] [--list]

Fully annotated: every parameter but a method's `self`/`cls` has an annotation, and so does the return (an
`__init__` may leave its return out, as mypy allows). Lambdas are not functions here. Default package:
firmware_py. `--min 0.9` exits 1 below 90 % (how `make lint` keeps it); `--list` names the functions that are not.
"""
from __future__ import annotations

import argparse
import ast
import sys
from collections.abc import Iterator
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def _is_method(node: ast.FunctionDef | ast.AsyncFunctionDef, parents: list[ast.AST]) -> bool:
    return bool(parents) and isinstance(parents[-1], ast.ClassDef) and not any(
        isinstance(d, ast.Name) and d.id == "staticmethod" for d in node.decorator_list)


def fully_annotated(node: ast.FunctionDef | ast.AsyncFunctionDef, method: bool) -> bool:
    a = node.args
    params = [*a.posonlyargs, *a.args, *a.kwonlyargs, *([a.vararg] if a.vararg else []),
              *([a.kwarg] if a.kwarg else [])]
    if method and (a.posonlyargs or a.args):
        params = params[1:]  # self / cls
    returns_ok = node.returns is not None or node.name == "__init__"
    return returns_ok and all(p.annotation is not None for p in params)


def functions(path: Path) -> Iterator[tuple[str, int, bool]]:
    """(qualified name, line, fully annotated) for every function of a file."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))

    def walk(node: ast.AST, parents: list[ast.AST], prefix: str) -> Iterator[tuple[str, int, bool]]:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                yield f"{prefix}{child.name}", child.lineno, fully_annotated(child, _is_method(child, parents))
                yield from walk(child, [*parents, child], f"{prefix}{child.name}.")
            elif isinstance(child, ast.ClassDef):
                yield from walk(child, [*parents, child], f"{prefix}{child.name}.")
            else:
                yield from walk(child, parents, prefix)

    yield from walk(tree, [], "")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python tools/annotation_coverage.py", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("packages", nargs="*", default=["firmware_py"], metavar="PACKAGE")
    ap.add_argument("--min", type=float, default=0.0, metavar="FRACTION", help="exit 1 below this (0..1)")
    ap.add_argument("--list", action="store_true", help="name the functions that are not fully annotated")
    args = ap.parse_args(argv)
    if not 0.0 <= args.min <= 1.0:
        ap.error(f"argument --min: expected a fraction in [0, 1], got {args.min}")
    rows = []
    for package in args.packages:
        folder = REPO / package
        if not folder.is_dir():
            ap.error(f"{package}: no such package folder")
        for path in sorted(folder.rglob("*.py")):
            rows += [(path.relative_to(REPO).as_posix(), *fn) for fn in functions(path)]
    done = sum(ok for *_, ok in rows)
    fraction = done / len(rows) if rows else 1.0
    if args.list:
        for rel, name, line, ok in rows:
            if not ok:
                print(f"{rel}:{line}: {name}")
    print(f"{' '.join(args.packages)}: {done} of {len(rows)} functions fully annotated ({100 * fraction:.1f} %)")
    return 1 if fraction < args.min else 0


if __name__ == "__main__":
    sys.exit(main())

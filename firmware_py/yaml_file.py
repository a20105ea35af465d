"""Reading a YAML file the user gave us, where every way it can be wrong becomes one typed, one-line error.

Shared by the config, the marker map and the camera_info intrinsics: the loaders used to catch only
yaml.YAMLError, so a file of random bytes ended in a UnicodeDecodeError traceback.
"""
from __future__ import annotations

from collections.abc import Callable
from typing import Any

import yaml


def read_yaml_file(path: str, error: Callable[[str], Exception], expected: str) -> Any:
    """The YAML document in `path`; otherwise raises `error(problem)`, the problem naming what was expected.

    Caught: the file unreadable (OSError), not UTF-8 text, not YAML, and values YAML itself fails to build
    (a date such as 2026-13-45 raises ValueError inside the loader; very deep nesting, RecursionError)."""
    try:
        with open(path, encoding="utf-8") as fh:
            return yaml.safe_load(fh)
    except OSError as exc:
        raise error(f"cannot read ({exc.strerror}; expected {expected})") from None
    except UnicodeDecodeError as exc:
        raise error(f"not UTF-8 text (byte {exc.start}; expected {expected})") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}" if mark else ""
        raise error(f"not valid YAML{where} (expected {expected})") from None
    except (ValueError, TypeError, OverflowError, RecursionError) as exc:
        raise error(f"a value YAML cannot build ({str(exc).splitlines()[0] if str(exc) else type(exc).__name__}; "
                    f"expected {expected})") from None

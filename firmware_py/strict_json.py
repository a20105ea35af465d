"""JSON as the standard has it: NaN and ±inf become null, and writing refuses anything else non-standard.

Python's json writes NaN by default, which is not JSON: jq, JavaScript's JSON.parse (Foxglove) and most
readers reject the whole file. Every JSON file and line this project writes goes through here.
"""
from __future__ import annotations

import json
import math
import typing
from typing import Any


def finite_tree(value: Any) -> Any:
    """`value` with every non-finite float replaced by None; numpy scalars and arrays become plain Python."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite_tree(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite_tree(v) for v in value]
    tolist = getattr(value, "tolist", None)  # numpy: arrays to lists, scalars to Python numbers
    if tolist is not None and not isinstance(value, (str, bytes)):
        return finite_tree(tolist())
    return value


def dumps(value: Any, **kw: Any) -> str:
    """json.dumps of finite_tree(value) with allow_nan=False (so a NaN that slipped through raises)."""
    return json.dumps(finite_tree(value), allow_nan=False, **kw)


def dump(value: Any, fh: typing.TextIO, **kw: Any) -> None:
    fh.write(dumps(value, **kw))
